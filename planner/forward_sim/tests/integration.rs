//! SB's effect model against the committed bundles: what it simulates is what the planner
//! assumes and what execution carries out.

use std::path::PathBuf;
use std::sync::Arc;

use orl_domain::method::Method;
use orl_domain::plan::{Motion, SkillCall};
use orl_domain::sampled::ActionSimulator;
use orl_domain::skill_actions::{PlanningSkill, SkillSettings};
use orl_domain::skill_step::{SkillStep, SkillStepError, plan_sampled_action};
use orl_domain::solve::{PlanningOptions, plan_scene};
use orl_forward_sim::{CellSimulator, ForwardSimError};
use orl_robot_model::Panda;
use orl_scenario::Scenario;

fn bundle_dir(name: &str) -> PathBuf {
    orl_test_support::workspace_root().join("models").join(name)
}

fn open(name: &str) -> Arc<PlanningSkill> {
    Arc::new(PlanningSkill::open(&bundle_dir(name)).unwrap_or_else(|e| panic!("{e}")))
}

fn scenario(name: &str) -> Scenario {
    Scenario::load(orl_test_support::scenario(name)).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn sb_plans_a_sampled_push_assumes_its_simulated_effect_and_carries_the_action_out() {
    if !orl_test_support::onnxruntime() {
        return;
    }
    let skill = open("edge-push");
    let scenario = scenario("edge-push");
    // 10 cm from the low table's +y side: one push can bring the rim over it.
    let scene = orl_test_support::scene_at("edge-push", 1, &[("plate", [0.45, 0.15, 0.0, 0.3])]);
    let simulator = CellSimulator::open(&scenario, std::slice::from_ref(&skill)).unwrap();
    let shared = orl_domain::sampled::SharedSimulator(Arc::new(
        CellSimulator::open(&scenario, std::slice::from_ref(&skill)).unwrap(),
    ));
    let panda = Panda::new();
    let options = PlanningOptions {
        seed: 1,
        skills: vec![skill.clone()],
        skill_settings: SkillSettings {
            method: Method::Sb,
            simulator: Some(shared),
            ..SkillSettings::default()
        },
        ..PlanningOptions::default()
    };
    let plan = plan_scene(&scene, &panda, &options).unwrap_or_else(|e| panic!("{e}"));
    let at = plan
        .steps
        .iter()
        .position(|s| s.action == "edgepush")
        .unwrap_or_else(|| panic!("SB pushes the plate: {plan}"));
    let Motion::Skill(call) = &plan.steps[at].motion else {
        panic!("{} is a skill step", plan.steps[at].action)
    };
    let call: SkillCall = call.clone();
    assert_eq!(call.optimism, 1.0, "SB takes its effect as certain");
    // x_g is the sampled action itself, in the skill's action space ([0, 1]^3).
    assert_eq!(call.sub_goal.len(), 3, "{:?}", call.sub_goal);
    assert!(call.sub_goal.iter().all(|a| (0.0..=1.0).contains(a)));

    // The plan assumes what the cell gives that action from where the plate stands.
    let action: Vec<f32> = call.sub_goal.iter().map(|&a| a as f32).collect();
    let objects = ["plate".to_string()];
    let simulated = simulator
        .simulate(&skill, &scene, &objects, None, &action)
        .unwrap_or_else(|e| panic!("{e}"));
    let assumed = plan.steps[at + 1].object_isometry().unwrap();
    let d = simulated[0].translation.vector - assumed.translation.vector;
    assert!(
        d.xy().norm() < 1e-9,
        "simulated {simulated:?}, assumed {assumed:?}"
    );
    let before = scene.object("plate").unwrap().pose;
    assert!(
        (simulated[0].translation.vector - before.translation.vector).norm() > 0.01,
        "the push moved the plate"
    );

    // Carried out: the sampled action once, from where the plate is seen, then done.
    let home = scene.robot.home;
    let step = |x_g: &[f64], n| {
        plan_sampled_action(&scene, &panda, &skill, &objects, x_g, &home, &home, n, 1)
    };
    let m = match &skill.manifest.motion {
        Some(orl_skills::MotionSpec::EdgePush(m)) => *m,
        other => panic!("{other:?}"),
    };
    let c = before.translation.vector;
    let line = m.push_line(
        &action,
        [c.x, c.y],
        scene.object("plate").unwrap().shape.footprint_radius(),
    );
    match step(&call.sub_goal, 0) {
        Ok(SkillStep::Motion { push, motions, .. }) => {
            assert_eq!(push, line);
            let names: Vec<&str> = motions.iter().map(|m| m.name).collect();
            assert!(names.contains(&"skill_push"), "{names:?}");
        }
        other => panic!("the sampled push is made: {other:?}"),
    }
    assert_eq!(step(&call.sub_goal, 1).unwrap(), SkillStep::Done);
    assert!(matches!(
        step(&call.sub_goal[..2], 0),
        Err(SkillStepError::SampledAction {
            expected: 3,
            given: 2,
            ..
        })
    ));
}

#[test]
fn a_sweep_is_simulated_with_the_bar_and_the_cup_and_an_unreachable_one_is_refused() {
    if !orl_test_support::onnxruntime() {
        return;
    }
    let skill = open("retrieve-sweep");
    let scenario = scenario("retrieve");
    let scene = scenario.instantiate(1).unwrap();
    let simulator = CellSimulator::open(&scenario, std::slice::from_ref(&skill)).unwrap();
    let mut objects = vec![String::new(); 2];
    objects[skill.spec.target_index] = "cup".into();
    objects[1 - skill.spec.target_index] = "bar".into();
    let cup = scene.object("cup").unwrap().pose;
    // The goal of the pull frame: towards the robot, within reach.
    let goal = Some([0.5, 0.0]);
    let mut moved = 0;
    let mut refused = 0;
    for action in [
        [0.0f32, 0.0, 0.0],
        [0.5, -0.5, 0.5],
        [-0.5, 0.5, -0.5],
        [1.0, 1.0, 1.0],
    ] {
        match simulator.simulate(&skill, &scene, &objects, goal, &action) {
            Ok(poses) => {
                assert_eq!(poses.len(), 2);
                let t = skill.spec.target_index;
                if (poses[t].translation.vector - cup.translation.vector)
                    .xy()
                    .norm()
                    > 0.005
                {
                    moved += 1;
                }
            }
            Err(why) => {
                assert!(!why.is_empty());
                refused += 1;
            }
        }
    }
    assert!(moved > 0, "some sweep moves the cup ({refused} refused)");
    // Without its goal a steered skill's action means nothing.
    assert!(
        simulator
            .simulate(&skill, &scene, &objects, None, &[0.0, 0.0, 0.0])
            .is_err()
    );
}

#[test]
fn a_bundle_without_its_recipe_is_refused_naming_the_file() {
    if !orl_test_support::onnxruntime() {
        return;
    }
    let scratch = orl_test_support::scratch(
        std::path::Path::new(env!("CARGO_TARGET_TMPDIR")),
        "a_bundle_without_its_recipe_is_refused",
    );
    let dir = scratch.join("edge-push");
    copy_dir(&bundle_dir("edge-push"), &dir);
    std::fs::remove_file(dir.join("recipe.json")).unwrap();
    let skill = Arc::new(PlanningSkill::open(&dir).unwrap_or_else(|e| panic!("{e}")));
    let e = CellSimulator::open(&scenario("edge-push"), &[skill]).unwrap_err();
    assert!(matches!(e, ForwardSimError::Recipe { .. }), "{e}");
    assert!(e.to_string().contains("recipe.json"), "{e}");
    std::fs::remove_dir_all(&scratch).unwrap();
}

fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).unwrap();
        }
    }
}

/// Multi-retrieve seed 1 as the stack saw it at the sweep's first step: the two cups 0.13 m
/// apart, so that π's sweep for cup1 sets the bar down on cup2 and cannot be made. Its
/// replacement, chosen by the simulated effects of the nearest sweeps the arm can make, keeps
/// cup1 on its table and at least as near the sweep's goal as the nearest sweep alone does
/// (here the two are the same sweep; the choice among several is the unit test's).
#[test]
fn a_sweep_the_arm_cannot_make_is_replaced_by_the_one_whose_simulated_effect_is_best() {
    use orl_domain::skill_step::plan_skill_step;
    if !orl_test_support::onnxruntime() {
        return;
    }
    let skill = open("retrieve-sweep");
    let scenario = scenario("multi-retrieve");
    let scene = orl_test_support::scene_at(
        "multi-retrieve",
        1,
        &[
            ("bar", [0.6660, 0.0, 0.17, -0.005]),
            ("cup1", [0.9404, -0.0250, 0.18, 0.478]),
            ("cup2", [0.8840, -0.1438, 0.18, 0.082]),
        ],
    );
    let panda = Panda::new();
    let options = PlanningOptions {
        seed: 1,
        skills: vec![skill.clone()],
        ..PlanningOptions::default()
    };
    let plan = plan_scene(&scene, &panda, &options).unwrap_or_else(|e| panic!("{e}"));
    let call = plan
        .steps
        .iter()
        .find_map(|s| match &s.motion {
            Motion::Skill(call) => Some(call.clone()),
            _ => None,
        })
        .unwrap_or_else(|| panic!("the plan sweeps a cup first: {plan}"));
    let t = skill.spec.target_index;
    assert_eq!(call.objects[t], "cup1", "{plan}");
    let simulator = CellSimulator::open(&scenario, std::slice::from_ref(&skill)).unwrap();
    let home = scene.robot.home;
    let step = |model: Option<&dyn ActionSimulator>| match plan_skill_step(
        &scene,
        &panda,
        &skill,
        &call.objects,
        &call.sub_goal,
        &home,
        &home,
        0,
        1,
        model,
    ) {
        Ok(SkillStep::Motion { action, .. }) => action,
        other => panic!("a sweep is made: {other:?}"),
    };
    let wanted = skill.act_in(&scene, &call.objects, &call.sub_goal).unwrap();
    let (chosen, nearest) = (step(Some(&simulator)), step(None));
    assert_ne!(
        chosen, wanted,
        "π's own sweep can be made: the test shows nothing"
    );
    let goal = [call.sub_goal[0], call.sub_goal[1]];
    let off_goal = |action: &[f32]| {
        simulator
            .simulate(&skill, &scene, &call.objects, Some(goal), action)
            .map(|poses| (poses[t].translation.vector.xy() - nalgebra::Vector2::from(goal)).norm())
    };
    let by_model = off_goal(&chosen)
        .unwrap_or_else(|e| panic!("the chosen sweep {chosen:?} loses the cup: {e}"));
    eprintln!(
        "π's {wanted:?} refused; by the model {chosen:?} ({by_model:.3} m from the goal), the \
         nearest {nearest:?} ({:?})",
        off_goal(&nearest)
    );
    if let Ok(by_nearest) = off_goal(&nearest) {
        assert!(
            by_model <= by_nearest + 1e-6,
            "{chosen:?} leaves the cup {by_model:.3} m from its goal, the nearest sweep \
             {nearest:?} {by_nearest:.3} m"
        );
    }
}
