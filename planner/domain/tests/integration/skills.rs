//! Skills inside the planner: a bundle's operator joins the domain at load, malformed
//! bundles are refused with the file named, Θ and σ as the planner calls them against the
//! models and a brute-force k-NN, and the Retrieve scenario planned through the skill.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use orl_domain::plan::Motion;
use orl_domain::problem::ManipulationProblem;
use orl_domain::skill_actions::{
    PlanningSkill, SkillLoadError, SkillSettings, add_skills, open_skills, skill_target_facts,
};
use orl_domain::solve::{PlanningError, PlanningOptions, plan_scene};
use orl_grasps::HandGeometry;
use orl_robot_model::Panda;
use orl_scenario::Scenario;
use orl_skills::{SkillBundle, SubGoalDataset};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn bundle_dir(name: &str) -> PathBuf {
    orl_test_support::workspace_root().join("models").join(name)
}

/// The committed Retrieve bundle, or `None` when the ONNX Runtime cannot be had (and the
/// test may skip).
fn retrieve() -> Option<Arc<PlanningSkill>> {
    if !orl_test_support::onnxruntime() {
        return None;
    }
    Some(Arc::new(
        PlanningSkill::open(&bundle_dir("retrieve")).unwrap_or_else(|e| panic!("{e}")),
    ))
}

/// A copy of the Retrieve bundle in a scratch folder, its manifest passed through `edit`.
fn edited_copy(test: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let dir = orl_test_support::scratch(Path::new(env!("CARGO_TARGET_TMPDIR")), test);
    let from = bundle_dir("retrieve");
    for entry in ["skill.toml", "policy.onnx", "discriminator.onnx"] {
        std::fs::copy(from.join(entry), dir.join(entry)).unwrap();
    }
    std::fs::create_dir_all(dir.join("dataset")).unwrap();
    for entry in std::fs::read_dir(from.join("dataset")).unwrap().flatten() {
        std::fs::copy(entry.path(), dir.join("dataset").join(entry.file_name())).unwrap();
    }
    let manifest = dir.join("skill.toml");
    let text = std::fs::read_to_string(&manifest).unwrap();
    std::fs::write(&manifest, edit(text)).unwrap();
    dir
}

fn problem(scenario: &str) -> ManipulationProblem {
    let scene = Scenario::load(orl_test_support::scenario(scenario))
        .unwrap()
        .nominal();
    ManipulationProblem::from_scene(&scene, &HandGeometry::default()).unwrap()
}

#[test]
fn a_bundles_operator_and_its_stream_join_the_domain_at_load() {
    let Some(skill) = retrieve() else { return };
    let mut p = problem("retrieve");
    let actions = p.problem.domain.actions.len();
    assert!(
        !p.problem
            .domain
            .actions
            .iter()
            .any(|a| a.name == "retrieve")
    );
    add_skills(&mut p.problem, std::slice::from_ref(&skill)).unwrap();
    assert_eq!(p.problem.domain.actions.len(), actions + 1);
    let action = p.problem.domain.actions.last().unwrap();
    assert_eq!(action.name, "retrieve");
    assert_eq!(action.params.len(), 6);
    for predicate in ["retrievestate", "canretrievefrom", "canretrieveto"] {
        assert!(
            p.problem
                .domain
                .predicates
                .iter()
                .any(|d| d.name == predicate),
            "{predicate} not declared"
        );
    }
    let stream = p
        .problem
        .streams
        .streams
        .iter()
        .find(|s| s.name == "retrieve-sub-goal")
        .expect("the skill's stream is declared");
    assert_eq!(stream.inputs.len(), 4);
    assert_eq!(stream.outputs.len(), 4);
    // Twice is refused: the action already exists.
    let err = add_skills(&mut p.problem, &[skill]).unwrap_err();
    assert!(err.to_string().contains("already"), "{err}");
}

#[test]
fn malformed_bundles_are_refused_naming_the_file_and_the_reason() {
    if !orl_test_support::onnxruntime() {
        return;
    }
    // An operator that uses a predicate the cell does not have.
    let dir = edited_copy("bad-operator", |t| t.replace("(Tool ?b)", "(Toool ?b)"));
    let skill = Arc::new(PlanningSkill::open(&dir).unwrap());
    let mut p = problem("retrieve");
    let err = add_skills(&mut p.problem, &[skill])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains(&dir.join("skill.toml").display().to_string())
            && err.contains("operator")
            && err.contains("toool"),
        "{err}"
    );
    // A [planning] predicate the operator does not use.
    let dir = edited_copy("bad-planning", |t| {
        t.replace("from = \"CanRetrieveFrom\"", "from = \"CanFetchFrom\"")
    });
    let err = PlanningSkill::open(&dir).unwrap_err().to_string();
    assert!(
        err.contains("skill.toml") && err.contains("planning.from") && err.contains("CanFetchFrom"),
        "{err}"
    );
    // No [planning] table: the planner cannot ground it.
    let dir = edited_copy("no-planning", |t| {
        t[..t.find("[planning]").unwrap()].to_string()
    });
    match PlanningSkill::open(&dir) {
        Err(SkillLoadError::Unusable { file, reason }) => {
            assert_eq!(file, dir.join("skill.toml"));
            assert!(reason.contains("[planning]"), "{reason}");
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    // A missing model.
    let dir = edited_copy("no-model", |t| t);
    std::fs::remove_file(dir.join("discriminator.onnx")).unwrap();
    let err = open_skills(std::slice::from_ref(&dir))
        .unwrap_err()
        .to_string();
    assert!(err.contains("discriminator.onnx"), "{err}");
}

#[test]
fn edge_push_theta_reads_the_view_rendered_where_the_planner_believes_the_plate_is() {
    if !orl_test_support::onnxruntime() {
        return;
    }
    let skill = PlanningSkill::open(&bundle_dir("edge-push")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        skill.spec.observation,
        Some(orl_skills::ObservationKind::TopDownDepth)
    );
    let scenario = Scenario::load(orl_test_support::scenario("edge-push")).unwrap();
    let objects = ["plate".to_string()];
    let mut accepted = 0;
    for seed in 1..=10 {
        let scene = scenario.instantiate(seed).unwrap();
        let plate = scene.object("plate").unwrap().pose;
        accepted += usize::from(skill.accepts_in(&scene, &objects, &[plate]).unwrap());
        // The same state asked again gives the same answer (the view's noise is seeded).
        assert_eq!(
            skill.accepts_in(&scene, &objects, &[plate]).unwrap(),
            skill.accepts_in(&scene, &objects, &[plate]).unwrap()
        );
        // Outside the state space Θ was trained on, the state is refused without asking.
        let far = nalgebra::Translation3::new(1.3, 0.0, 0.0) * plate;
        assert!(!skill.accepts_in(&scene, &objects, &[far]).unwrap());
    }
    // EdgePush succeeds from nearly every start of its scenario (the bundle's report).
    assert!(accepted >= 8, "Θ accepted {accepted} of 10 starts");
    // A Θ on states is asked with the state, not a view: Retrieve's bundle has none.
    let Some(retrieve) = retrieve() else { return };
    assert_eq!(retrieve.spec.observation, None);
}

#[test]
fn theta_is_the_discriminator_and_sigma_is_the_k_nearest_neighbours_ranked_by_optimism() {
    let Some(skill) = retrieve() else { return };
    let mut bundle = SkillBundle::open(&bundle_dir("retrieve")).unwrap();
    let data = SubGoalDataset::read(&skill.manifest.dataset).unwrap();
    let space = &skill.manifest.spaces.state;
    let (low, high) = (space.low().to_vec(), space.high().to_vec());
    let k = skill.manifest.k;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut accepted = 0;
    for case in 0..40 {
        let state: Vec<f64> = low
            .iter()
            .zip(&high)
            .map(|(l, h)| rng.random_range(*l..*h))
            .collect();
        // Θ: the model's probability against the bundle's threshold.
        let input: Vec<f32> = state.iter().map(|&x| x as f32).collect();
        let p = bundle.discriminator.success_probability(&input).unwrap();
        let want = f64::from(p) >= bundle.discriminator.threshold();
        assert_eq!(skill.accepts(&state).unwrap(), want, "case {case}: p = {p}");
        accepted += usize::from(want);

        // σ, brute force: the k nearest distinct initial states in bounds-normalised units,
        // their pairs with a success, η = satisfied / successes under the predicate.
        let predicate = |x: &[f64]| x[3].hypot(x[4]) < 0.6;
        let norm = |x: &[f64]| -> Vec<f64> {
            x.iter()
                .zip(low.iter().zip(&high))
                .map(|(v, (l, h))| (v - l) / (h - l))
                .collect()
        };
        let q = norm(&state);
        let mut starts: Vec<(f64, Vec<f64>)> = Vec::new();
        for pair in 0..data.pairs() {
            let x0 = data.initial_state(pair).to_vec();
            if !starts.iter().any(|(_, s)| *s == x0) {
                let d = norm(&x0)
                    .iter()
                    .zip(&q)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
                    .sqrt();
                starts.push((d, x0));
            }
        }
        starts.sort_by(|a, b| a.0.total_cmp(&b.0));
        starts.truncate(k);
        let n = data.shape().effects_per_pair;
        let mut brute: Vec<f64> = Vec::new();
        for pair in 0..data.pairs() {
            if !starts.iter().any(|(_, s)| s == data.initial_state(pair)) {
                continue;
            }
            let successes = (0..n).filter(|&e| data.success(pair, e)).count();
            if successes == 0 {
                continue;
            }
            let satisfied = (0..n)
                .filter(|&e| data.success(pair, e) && predicate(data.effect_state(pair, e)))
                .count();
            if satisfied > 0 {
                brute.push(satisfied as f64 / successes as f64);
            }
        }
        brute.sort_by(|a, b| b.total_cmp(a));
        let ranked = skill
            .rank_sub_goals(&state, 1e-9, usize::MAX, predicate)
            .unwrap();
        let got: Vec<f64> = ranked.iter().map(|r| r.optimism).collect();
        assert_eq!(got, brute, "case {case}");
        for r in &ranked {
            assert!(
                predicate(&r.effect),
                "case {case}: the assumed effect must satisfy p"
            );
        }
        // The threshold keeps only what reaches it, best first.
        let kept = skill.rank_sub_goals(&state, 0.75, 2, predicate).unwrap();
        assert!(kept.len() <= 2 && kept.iter().all(|r| r.optimism >= 0.75));
        assert_eq!(
            kept.first().map(|r| r.optimism),
            brute.first().copied().filter(|&b| b >= 0.75)
        );
    }
    assert!(
        (5..35).contains(&accepted),
        "Θ accepted {accepted} of 40 random states: the sample says nothing"
    );
    // Outside the state space Θ never saw a state: refused.
    let mut outside = low.clone();
    outside[3] = high[3] + 0.5;
    assert!(!skill.accepts(&outside).unwrap());
}

#[test]
fn an_unsteered_skills_sub_goal_assumes_the_medoid_of_the_neighbourhoods_useful_outcomes() {
    if !orl_test_support::onnxruntime() {
        return;
    }
    // EdgePush's π ignores x_g: every episode of the k nearest initial states says what it
    // does near x, so η is their share of useful outcomes and the effect assumed is the one
    // nearest the other useful ones, whichever neighbour it came from.
    let skill = PlanningSkill::open(&bundle_dir("edge-push")).unwrap_or_else(|e| panic!("{e}"));
    assert!(!skill.spec.steered);
    let data = SubGoalDataset::read(&skill.manifest.dataset).unwrap();
    let space = &skill.manifest.spaces.state;
    let (low, high) = (space.low().to_vec(), space.high().to_vec());
    let k = skill.manifest.k;
    let n = data.shape().effects_per_pair;
    let norm = |x: &[f64]| -> Vec<f64> {
        x.iter()
            .zip(low.iter().zip(&high))
            .map(|(v, (l, h))| (v - l) / (h - l))
            .collect()
    };
    let distance = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y) * (x - y))
            .sum::<f64>()
            .sqrt()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (mut some, mut none) = (0, 0);
    for case in 0..30 {
        // Starts where the training scenario draws the plate, the push's outcome judged by
        // how far towards the table's far edge it went.
        let state = [
            rng.random_range(0.5..0.7),
            rng.random_range(-0.05..0.1),
            rng.random_range(-3.1..3.1),
        ];
        let reach = rng.random_range(0.9..1.3);
        let predicate = |x: &[f64]| x[0] > reach;
        let q = norm(&state);
        let mut starts: Vec<(f64, Vec<f64>)> = Vec::new();
        for pair in 0..data.pairs() {
            let x0 = data.initial_state(pair).to_vec();
            if !starts.iter().any(|(_, s)| *s == x0) {
                starts.push((distance(&norm(&x0), &q), x0));
            }
        }
        starts.sort_by(|a, b| a.0.total_cmp(&b.0));
        starts.truncate(k);
        let (mut episodes, mut good) = (0, Vec::new());
        for pair in 0..data.pairs() {
            if !starts.iter().any(|(_, s)| s == data.initial_state(pair)) {
                continue;
            }
            episodes += n;
            good.extend(
                (0..n)
                    .filter(|&e| data.success(pair, e) && predicate(data.effect_state(pair, e)))
                    .map(|e| data.effect_state(pair, e).to_vec()),
            );
        }
        let ranked = skill.rank_sub_goals(&state, 0.0, 3, predicate).unwrap();
        if good.is_empty() {
            assert!(
                ranked.is_empty(),
                "case {case}: no useful outcome, no sub-goal"
            );
            none += 1;
            continue;
        }
        some += 1;
        assert_eq!(ranked.len(), 1, "case {case}");
        let r = &ranked[0];
        assert!(
            (r.optimism - good.len() as f64 / episodes as f64).abs() < 1e-12,
            "case {case}"
        );
        assert!(
            good.contains(&r.effect),
            "case {case}: the effect is a useful outcome"
        );
        let spread = |x: &[f64]| good.iter().map(|o| distance(x, o)).sum::<f64>();
        let best = good.iter().map(|g| spread(g)).fold(f64::INFINITY, f64::min);
        assert!(
            (spread(&r.effect) - best).abs() < 1e-9,
            "case {case}: not the medoid"
        );
        // A threshold above η leaves none.
        assert!(
            skill
                .rank_sub_goals(&state, r.optimism + 1e-6, 3, predicate)
                .unwrap()
                .is_empty()
        );
    }
    assert!(
        some > 0 && none > 0,
        "{some} with a sub-goal, {none} without: the sample says nothing"
    );
}

#[test]
fn the_retrieve_scenario_is_planned_through_the_skill_then_observed_then_picked() {
    let Some(skill) = retrieve() else { return };
    let scenario = Scenario::load(orl_test_support::scenario("retrieve")).unwrap();
    let panda = Panda::new();
    for seed in [1, 2, 3] {
        let (scene, plan, at) = plan_through_skill(&scenario, &skill, &panda, seed, "retrieve");
        let actions: Vec<&str> = plan.steps.iter().map(|s| s.action.as_str()).collect();
        let call = skill_call(&plan, at);
        assert_eq!(call.objects, ["bar", "cup"]);
        assert!(call.optimism >= 0.5, "seed {seed}: η {}", call.optimism);
        // The cup starts out of reach and the sub-goal is within it.
        assert!(call.initial_state[3].hypot(call.initial_state[4]) > 0.7);
        assert!(call.sub_goal[0].hypot(call.sub_goal[1]) < 0.7);
        // Both objects are observed before anything moves, then the cup is picked where the
        // observe put it.
        let observed: Vec<&str> = plan.steps[at + 1..at + 3]
            .iter()
            .map(|s| {
                assert!(
                    matches!(s.motion, Motion::Observe),
                    "seed {seed}: {actions:?}"
                );
                s.object.as_deref().unwrap()
            })
            .collect();
        assert!(
            observed.contains(&"cup") && observed.contains(&"bar"),
            "{observed:?}"
        );
        let observe_cup = plan.steps[at + 1..at + 3]
            .iter()
            .find(|s| s.object.as_deref() == Some("cup"))
            .unwrap();
        let pick = plan.steps[at + 3..]
            .iter()
            .find(|s| s.action == "pick")
            .unwrap_or_else(|| panic!("seed {seed}: no pick after the observe: {actions:?}"));
        assert_eq!(pick.object.as_deref(), Some("cup"));
        assert_eq!(pick.object_pose, observe_cup.object_pose);
        let (p, _) = pick.object_pose.unwrap();
        assert!((p[0] - call.expected_effect[3]).abs() < 1e-9);
        assert!((p[1] - call.expected_effect[4]).abs() < 1e-9);
        assert_eq!(actions.last(), Some(&"place"), "seed {seed}: {actions:?}");
        motions_clear_of_the_objects(&scene, &panda, &plan);
    }
}

#[test]
fn the_edge_push_scenario_is_planned_push_observe_pick_by_the_rim_and_place_it_over_a_side() {
    if !orl_test_support::onnxruntime() {
        return;
    }
    let skill =
        Arc::new(PlanningSkill::open(&bundle_dir("edge-push")).unwrap_or_else(|e| panic!("{e}")));
    let scenario = Scenario::load(orl_test_support::scenario("edge-push")).unwrap();
    let panda = Panda::new();
    // Two seeds `orl plan --seeds 10` plans in well under a second on this machine.
    for seed in [2, 6] {
        let (scene, plan, at) = plan_through_skill(&scenario, &skill, &panda, seed, "edgepush");
        let actions: Vec<&str> = plan.steps.iter().map(|s| s.action.as_str()).collect();
        let call = skill_call(&plan, at);
        assert_eq!(call.objects, ["plate"]);
        assert!(call.optimism > 0.0, "seed {seed}: η {}", call.optimism);
        assert!(
            matches!(plan.steps[at + 1].motion, Motion::Observe),
            "seed {seed}: {actions:?}"
        );
        let observed = plan.steps[at + 1].object_pose;
        let pick = plan.steps[at + 2..]
            .iter()
            .find(|s| s.action == "pick")
            .unwrap_or_else(|| panic!("seed {seed}: no pick after the observe: {actions:?}"));
        assert_eq!(pick.object_pose, observed, "seed {seed}");
        let grasp = pick.grasp.expect("a pick carries its grasp");
        assert_eq!(grasp.kind, orl_grasps::GraspKind::Edge);
        let place = plan.steps.last().unwrap();
        assert_eq!(place.action, "place", "seed {seed}: {actions:?}");
        assert_eq!(
            place.grasp,
            Some(grasp),
            "seed {seed}: placed with the grasp it holds"
        );
        // On the high table, the held rim straight out across the side it overhangs.
        let pose = place.object_isometry().unwrap();
        let table = scene.table("high_table").unwrap();
        let local = table.pose.inverse() * pose;
        let (x, y) = (local.translation.x, local.translation.y);
        let (hx, hy) = (table.half_extents.x, table.half_extents.y);
        assert!(
            x.abs() <= hx && y.abs() <= hy,
            "seed {seed}: centre off the top: {pose}"
        );
        assert!(
            (pose.translation.z - (table.top_z() + 0.015)).abs() < 1e-6,
            "seed {seed}: {pose}"
        );
        let normal = if hx - x.abs() < hy - y.abs() {
            nalgebra::Vector3::new(x.signum(), 0.0, 0.0)
        } else {
            nalgebra::Vector3::new(0.0, y.signum(), 0.0)
        };
        let approach = local.rotation * (grasp.object_to_tcp.rotation * nalgebra::Vector3::z());
        assert!(
            (approach + normal).norm() < 1e-6,
            "seed {seed}: the hand approaches along {approach}, the side faces {normal}"
        );
        motions_clear_of_the_objects(&scene, &panda, &plan);
    }
}

/// `scenario` drawn with `seed` and planned with `skill` alone: the scene, the plan and the
/// index of its `action` step, which must be there.
fn plan_through_skill(
    scenario: &Scenario,
    skill: &Arc<PlanningSkill>,
    panda: &Panda,
    seed: u64,
    action: &str,
) -> (orl_scenario::SceneInstance, orl_domain::plan::Plan, usize) {
    let scene = scenario.instantiate(seed).unwrap();
    let options = PlanningOptions {
        seed,
        skills: vec![skill.clone()],
        ..PlanningOptions::default()
    };
    let plan = plan_scene(&scene, panda, &options).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
    let at = plan
        .steps
        .iter()
        .position(|s| s.action == action)
        .unwrap_or_else(|| {
            let actions: Vec<&str> = plan.steps.iter().map(|s| s.action.as_str()).collect();
            panic!("seed {seed}: no {action} in {actions:?}")
        });
    (scene, plan, at)
}

/// The skill call of step `at`, which must be a skill step.
fn skill_call(plan: &orl_domain::plan::Plan, at: usize) -> &orl_domain::plan::SkillCall {
    let Motion::Skill(call) = &plan.steps[at].motion else {
        panic!("{} is a skill step", plan.steps[at].action)
    };
    call
}

/// Replays `plan`'s object poses (initial, observed, placed) and checks every free and
/// holding motion against the objects where they stand then, the held one carried: what
/// planning each motion among the objects of its state (a fluent stream) must give.
fn motions_clear_of_the_objects(
    scene: &orl_scenario::SceneInstance,
    panda: &Panda,
    plan: &orl_domain::plan::Plan,
) {
    use orl_motion::{CollisionOptions, CollisionShape, CollisionWorld, HeldObject};
    let shape =
        |name: &str| CollisionShape::from_scene(&scene.object(name).unwrap().shape).unwrap();
    let mut standing: std::collections::BTreeMap<String, nalgebra::Isometry3<f64>> = scene
        .objects
        .iter()
        .map(|o| (o.name.clone(), o.pose))
        .collect();
    let mut held: Option<(String, orl_grasps::Grasp)> = None;
    let mut moves = 0;
    for step in &plan.steps {
        let object = step.object.clone();
        match step.action.as_str() {
            "retrieve" => standing.retain(|o, _| o != "bar" && o != "cup"),
            "observe" => {
                standing.insert(object.unwrap(), step.object_isometry().unwrap());
            }
            "pick" => {
                let o = object.unwrap();
                standing.remove(&o);
                held = Some((o, step.grasp.unwrap()));
            }
            "place" => {
                standing.insert(object.unwrap(), step.object_isometry().unwrap());
                held = None;
            }
            "move_free" | "move_holding" => {
                let finger = match &held {
                    Some((_, g)) => 0.5 * g.width,
                    None => panda.limits().gripper.finger_max,
                };
                let options = CollisionOptions {
                    margin: 0.0,
                    finger: Some(finger),
                    floor_z: None,
                    excluded: Vec::new(),
                };
                let mut world =
                    CollisionWorld::new(panda.clone(), scene.robot.base, &options).unwrap();
                for (name, pose) in &standing {
                    world.add_obstacle(name, shape(name), *pose).unwrap();
                }
                if let Some((name, grasp)) = &held {
                    world
                        .attach(HeldObject::new(
                            name,
                            shape(name),
                            grasp.object_to_tcp.inverse(),
                        ))
                        .unwrap();
                }
                for path in step.motion.paths() {
                    assert!(
                        path.iter().all(|q| world.is_free(q))
                            && path
                                .windows(2)
                                .all(|w| world.segment_free(&w[0], &w[1], 0.01)),
                        "{} meets an object standing at {:?} (held: {:?})",
                        step.action,
                        standing.keys().collect::<Vec<_>>(),
                        held.as_ref().map(|h| &h.0)
                    );
                }
                moves += 1;
            }
            _ => {}
        }
    }
    assert!(moves >= 2, "{plan}");
}

#[test]
fn without_the_skill_an_out_of_reach_cup_is_refused_quickly_not_timed_out() {
    let scenario = Scenario::load(orl_test_support::scenario("retrieve")).unwrap();
    let scene = scenario.instantiate(1).unwrap();
    let options = PlanningOptions {
        seed: 1,
        max_time: std::time::Duration::from_secs(30),
        ..PlanningOptions::default()
    };
    match plan_scene(&scene, &Panda::new(), &options) {
        Err(
            e @ PlanningError::NotSolved {
                status, seconds, ..
            },
        ) => {
            assert_eq!(status, orl_pddlstream::stream::PlanStatus::Infeasible);
            assert!(seconds < 30.0);
            // The reason names the goal no action reaches and the stream that said no.
            let why = e.to_string();
            assert!(
                why.contains("no action reaches (on cup goal_region)")
                    && why.contains("inverse-kinematics"),
                "{why}"
            );
        }
        other => panic!("expected no plan, got {:?}", other.map(|p| p.steps.len())),
    }
}

/// The retrieve plan of seed 1 and where its observes put cup and bar.
fn retrieve_plan(
    skill: &Arc<PlanningSkill>,
) -> (
    orl_scenario::SceneInstance,
    PlanningOptions,
    orl_domain::plan::Plan,
    usize,
) {
    let scenario = Scenario::load(orl_test_support::scenario("retrieve")).unwrap();
    let scene = scenario.instantiate(1).unwrap();
    let options = PlanningOptions {
        seed: 1,
        skills: vec![skill.clone()],
        ..PlanningOptions::default()
    };
    let plan = plan_scene(&scene, &Panda::new(), &options).unwrap();
    let observe = plan
        .steps
        .iter()
        .position(|s| matches!(s.motion, Motion::Observe))
        .expect("an observe follows the skill");
    (scene, options, plan, observe)
}

fn planned_pose(plan: &orl_domain::plan::Plan, object: &str) -> nalgebra::Isometry3<f64> {
    let step = plan
        .steps
        .iter()
        .find(|s| matches!(s.motion, Motion::Observe) && s.object.as_deref() == Some(object))
        .unwrap();
    step.object_isometry().unwrap()
}

#[test]
fn after_a_displaced_observe_the_motions_are_refined_and_the_pick_is_where_the_cup_is_seen() {
    use orl_domain::refine::{Observation, Refinement, after_observes, refine};
    let Some(skill) = retrieve() else { return };
    let (scene, options, plan, observe) = retrieve_plan(&skill);
    let panda = Panda::new();
    // The cup came to rest 4 cm nearer the robot and 2 cm aside of where the plan assumed
    // (the bar lies beyond it), turned a little.
    let mut cup = planned_pose(&plan, "cup");
    cup.translation.vector += nalgebra::Vector3::new(-0.04, 0.02, 0.0);
    cup.rotation = nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, 0.1) * cup.rotation;
    let observation = Observation {
        poses: vec![
            ("cup".into(), cup),
            ("bar".into(), planned_pose(&plan, "bar")),
        ],
        configuration: scene.robot.home,
    };
    let following = after_observes(&plan, observe);
    let refined = refine(&scene, &panda, following, &observation, &options, 2).unwrap();
    assert_eq!(refined.how, Refinement::Motions, "{:?}", refined.failures);
    let actions = |steps: &[orl_domain::plan::PlanStep]| -> Vec<String> {
        steps.iter().map(|s| s.action.clone()).collect()
    };
    assert_eq!(actions(&refined.steps), actions(following));
    // The first motion leaves from where the arm is and ends where the new approach starts.
    let Motion::Path { path } = &refined.steps[0].motion else {
        panic!("a move first")
    };
    let Motion::Approach { path: approach, .. } = &refined.steps[1].motion else {
        panic!("then the pick")
    };
    assert_eq!(path.first(), Some(&scene.robot.home));
    assert_eq!(path.last(), approach.first());
    let (p, _) = refined.steps[1].object_pose.unwrap();
    assert!((p[0] - cup.translation.x).abs() < 1e-9 && (p[1] - cup.translation.y).abs() < 1e-9);
    // The grasp's TCP at the end of the approach is where the seen cup puts it.
    let grasp = refined.steps[1].grasp.unwrap();
    let tcp = scene.robot.base * panda.tcp_pose(approach.last().unwrap());
    let want = grasp.tcp_pose(&cup);
    assert!((tcp.translation.vector - want.translation.vector).norm() < 1e-3);
    // The placement is the plan's.
    let place = |steps: &[orl_domain::plan::PlanStep]| {
        steps
            .iter()
            .find(|s| s.action == "place")
            .unwrap()
            .object_pose
    };
    assert_eq!(place(&refined.steps), place(following));
}

#[test]
fn where_the_motions_cannot_be_refined_the_task_is_planned_again_from_what_was_seen() {
    use orl_domain::refine::{Observation, Refinement, after_observes, refine};
    let Some(skill) = retrieve() else { return };
    let (scene, options, plan, observe) = retrieve_plan(&skill);
    // The pull barely moved the cup: it is still out of reach, where no pick of the plan
    // can take it, so the task is planned again, and it needs Retrieve again.
    let mut cup = planned_pose(&plan, "cup");
    cup.translation.vector.x = 0.95;
    cup.translation.vector.y = 0.0;
    let observation = Observation {
        poses: vec![
            ("cup".into(), cup),
            ("bar".into(), planned_pose(&plan, "bar")),
        ],
        configuration: scene.robot.home,
    };
    let following = after_observes(&plan, observe);
    let refined = refine(&scene, &Panda::new(), following, &observation, &options, 2).unwrap();
    assert!(
        matches!(refined.how, Refinement::Task { attempt: 1 }),
        "{:?}",
        refined.how
    );
    assert_eq!(refined.failures.len(), 1);
    assert!(refined.failures[0].contains("IK"), "{:?}", refined.failures);
    assert!(
        refined.steps.iter().any(|s| s.action == "retrieve"),
        "{:?}",
        refined.steps.iter().map(|s| &s.action).collect::<Vec<_>>()
    );
}

#[test]
fn a_bar_seen_where_the_plans_grasp_closes_has_the_cup_picked_and_placed_with_another_grasp() {
    use orl_domain::refine::{Observation, Refinement, after_observes, refine};
    let Some(skill) = retrieve() else { return };
    let (scene, options, plan, observe) = retrieve_plan(&skill);
    // The cup where the plan assumed it, the bar seen lying alongside it, 5.5 cm off on the
    // side the planned grasp's fingers close from: that grasp would meet the bar, one turned
    // a quarter turn would not.
    let cup = planned_pose(&plan, "cup");
    let planned_grasp = plan
        .steps
        .iter()
        .find(|s| s.action == "pick")
        .and_then(|s| s.grasp)
        .unwrap();
    let closing = planned_grasp.tcp_pose(&cup).rotation * nalgebra::Vector3::y();
    let closing = nalgebra::Vector3::new(closing.x, closing.y, 0.0).normalize();
    let mut bar = planned_pose(&plan, "bar");
    bar.translation.vector = cup.translation.vector + closing * 0.055;
    bar.translation.vector.z = planned_pose(&plan, "bar").translation.vector.z;
    // The bar's long side (its x) across the closing direction.
    let along = closing.y.atan2(closing.x) + std::f64::consts::FRAC_PI_2;
    bar.rotation = nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, along);
    let observation = Observation {
        poses: vec![("cup".into(), cup), ("bar".into(), bar)],
        configuration: scene.robot.home,
    };
    let following = after_observes(&plan, observe);
    let refined = refine(&scene, &Panda::new(), following, &observation, &options, 1).unwrap();
    assert_eq!(refined.how, Refinement::Motions, "{:?}", refined.failures);
    let grasp_of = |steps: &[orl_domain::plan::PlanStep], action: &str| {
        steps
            .iter()
            .find(|s| s.action == action)
            .and_then(|s| s.grasp)
            .unwrap()
    };
    let (planned, picked) = (
        grasp_of(following, "pick"),
        grasp_of(&refined.steps, "pick"),
    );
    assert_ne!(
        picked, planned,
        "the plan's grasp was expected to be blocked"
    );
    assert_eq!(grasp_of(&refined.steps, "place"), picked);
    // The place was solved again for the new grasp: its approach ends where that grasp puts
    // the TCP over the planned placement.
    let place = refined.steps.iter().find(|s| s.action == "place").unwrap();
    let Motion::Approach { path, .. } = &place.motion else {
        panic!("a place approaches")
    };
    let panda = Panda::new();
    let tcp = scene.robot.base * panda.tcp_pose(path.last().unwrap());
    let want = picked.tcp_pose(&place.object_isometry().unwrap());
    assert!((tcp.translation.vector - want.translation.vector).norm() < 1e-3);
}

/// Serving seed 7 through the stack: after EdgePush the plate was seen turned from where the
/// plan had it, its pick took another rim grasp, and the plan's placement on the high table,
/// chosen for the other grasp, had no IK for this one; the task planned again had no plan.
/// A place whose pick changed grasp is put down at a placement of the held grasp on the same
/// table. Here the plate is seen turned half round: the plan's rim grasp now holds the side
/// over the table.
#[test]
fn a_plate_picked_by_another_rim_than_planned_is_placed_where_that_rim_goes_over_the_side() {
    use orl_domain::refine::{Observation, Refinement, after_observes, refine};
    use orl_domain::streams::{SceneGeometry, StreamSettings, rim_overhang_needed};
    assert!(orl_test_support::onnxruntime(), "the ONNX Runtime");
    let skill =
        Arc::new(PlanningSkill::open(&bundle_dir("edge-push")).unwrap_or_else(|e| panic!("{e}")));
    let scenario = Scenario::load(orl_test_support::scenario("edge-push")).unwrap();
    let panda = Panda::new();
    let seed = 2;
    let (scene, plan, at) = plan_through_skill(&scenario, &skill, &panda, seed, "edgepush");
    let observe = at + 1;
    let mut plate = plan.steps[observe].object_isometry().unwrap();
    plate.rotation = nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::PI)
        * plate.rotation;
    let observation = Observation {
        poses: vec![("plate".into(), plate)],
        configuration: scene.robot.home,
    };
    let options = PlanningOptions {
        seed,
        skills: vec![skill.clone()],
        ..PlanningOptions::default()
    };
    let following = after_observes(&plan, observe);
    let refined = refine(&scene, &panda, following, &observation, &options, 0)
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(refined.how, Refinement::Motions, "{:?}", refined.failures);
    let step_of = |steps: &[orl_domain::plan::PlanStep], action: &str| {
        steps.iter().find(|s| s.action == action).unwrap().clone()
    };
    let (planned_pick, pick) = (step_of(following, "pick"), step_of(&refined.steps, "pick"));
    let (planned_place, place) = (
        step_of(following, "place"),
        step_of(&refined.steps, "place"),
    );
    assert_ne!(
        pick.grasp, planned_pick.grasp,
        "the plan's rim grasp was expected to fail"
    );
    assert_eq!(place.grasp, pick.grasp);
    assert_ne!(place.object_pose, planned_place.object_pose);
    // On the high table, its centre over the top and the held rim far enough past a side.
    let placed = place.object_isometry().unwrap();
    let mut now = scene.clone();
    now.objects
        .iter_mut()
        .find(|o| o.name == "plate")
        .unwrap()
        .pose = plate;
    let geometry = SceneGeometry::new(&now, panda.clone(), StreamSettings::default()).unwrap();
    let high = geometry
        .surfaces
        .iter()
        .find(|s| s.name == "high_table")
        .unwrap();
    let shape = scene.object("plate").unwrap().shape;
    assert!(high.bears(&shape, &placed), "{placed}");
    let past = high.overhang(&shape, &placed, 0.01).unwrap();
    assert!(
        past >= rim_overhang_needed(&HandGeometry::default()),
        "{past} m past the side"
    );
    // Its approach ends where the held grasp puts the TCP over that placement.
    let Motion::Approach { path, .. } = &place.motion else {
        panic!("a place approaches")
    };
    let tcp = scene.robot.base * panda.tcp_pose(path.last().unwrap());
    let want = pick.grasp.unwrap().tcp_pose(&placed);
    assert!((tcp.translation.vector - want.translation.vector).norm() < 1e-3);
}

#[test]
fn an_edge_push_step_is_the_policys_push_carried_out_by_the_arm_and_done_once_the_plate_can_be_picked()
 {
    use orl_domain::skill_step::{SkillStep, plan_skill_step};
    if !orl_test_support::onnxruntime() {
        return;
    }
    let skill = PlanningSkill::open(&bundle_dir("edge-push")).unwrap_or_else(|e| panic!("{e}"));
    let scenario = Scenario::load(orl_test_support::scenario("edge-push")).unwrap();
    let panda = Panda::new();
    let objects = ["plate".to_string()];
    let scene = scenario.instantiate(3).unwrap();
    let home = scene.robot.home;
    let step = plan_skill_step(
        &scene,
        &panda,
        &skill,
        &objects,
        &[],
        &home,
        &home,
        0,
        3,
        None,
    )
    .unwrap();
    let SkillStep::Motion {
        action,
        push,
        motions,
    } = step
    else {
        panic!("a plate in the middle of the table is pushed first")
    };
    assert!(action.iter().all(|a| (0.0..=1.0).contains(a)), "{action:?}");
    let names: Vec<&str> = motions.iter().map(|m| m.name).collect();
    assert_eq!(
        names,
        [
            "close_hand",
            "skill_transit",
            "skill_descent",
            "skill_push",
            "skill_lift",
            "skill_home"
        ]
    );
    // Each motion starts where the one before ended, from the start and back home.
    assert_eq!(motions[0].path, vec![home]);
    assert_eq!(
        motions[0].fingers,
        Some(orl_domain::skill_step::Fingers::Move(0.0))
    );
    for w in motions.windows(2) {
        assert_eq!(
            w[0].path.last(),
            w[1].path.first(),
            "{} -> {}",
            w[0].name,
            w[1].name
        );
    }
    assert_eq!(motions[5].path.last(), Some(&home));
    // The push runs along the policy's line, the TCP at the trained height, at its speed.
    let base = scene.robot.base;
    let tcp = |q| base * panda.tcp_pose(q);
    let push_path = &motions[3].path;
    let (a, b) = (tcp(&push_path[0]), tcp(push_path.last().unwrap()));
    let top = scene.table("low_table").unwrap().top_z();
    for (p, want) in [(a, push.0), (b, push.1)] {
        let t = p.translation.vector;
        assert!(
            (t.x - want[0]).abs() < 1e-3 && (t.y - want[1]).abs() < 1e-3,
            "{t:?} {want:?}"
        );
        assert!((t.z - (top + 0.013)).abs() < 1e-3, "{t:?}");
    }
    let length = (b.translation.vector - a.translation.vector).norm();
    assert!((motions[3].min_duration_s - (length / 0.1 + 0.3)).abs() < 1e-9);

    // The plate where `orl run` of this seed saw it after two pushes, over the side where a
    // rim grasp reaches it: nothing left to do.
    let mut over = scene.clone();
    let plate = over.objects.iter_mut().find(|o| o.name == "plate").unwrap();
    plate.pose = nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(0.6665, 0.2083, plate.pose.translation.z),
        nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, -1.181),
    );
    let done = plan_skill_step(
        &over,
        &panda,
        &skill,
        &objects,
        &[],
        &home,
        &home,
        0,
        3,
        None,
    )
    .unwrap();
    assert_eq!(done, SkillStep::Done);
    // A budget spent is an error naming the skill, never another push.
    let err = plan_skill_step(
        &scene,
        &panda,
        &skill,
        &objects,
        &[],
        &home,
        &home,
        20,
        3,
        None,
    )
    .unwrap_err();
    assert!(err.to_string().contains("20 steps"), "{err}");
}

/// A skill step is done when the task's problem can pick the object where it is: the done
/// check never hands the task a pick its problem does not offer (the problem offers no grasp
/// of a plate whose rim lies short of the fingertips' depth past the side). The plate is
/// drawn back across the side it overhangs, 2 mm at a time, from where `orl run` of this seed
/// saw it done after two pushes (the test above) until its rim is 5 mm short: wherever the
/// step is done, the problem has a grasp of the plate, and at the end another push follows.
#[test]
fn an_edge_push_is_done_only_where_the_tasks_problem_offers_a_grasp_of_the_plate() {
    use orl_domain::placement::rim_overhang_to_pick;
    use orl_domain::skill_step::{SkillStep, plan_skill_step};
    use orl_domain::streams::{SceneGeometry, StreamSettings};
    assert!(orl_test_support::onnxruntime(), "the ONNX Runtime");
    let skill = PlanningSkill::open(&bundle_dir("edge-push")).unwrap_or_else(|e| panic!("{e}"));
    let scenario = Scenario::load(orl_test_support::scenario("edge-push")).unwrap();
    let panda = Panda::new();
    let objects = ["plate".to_string()];
    let mut scene = scenario.instantiate(3).unwrap();
    let home = scene.robot.home;
    let hand = HandGeometry::default();
    let needed = rim_overhang_to_pick(&hand);
    let plate = scene.object("plate").unwrap();
    let (shape, z) = (plate.shape, plate.pose.translation.z);
    let mut pose = nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(0.6665, 0.2083, z),
        nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, -1.181),
    );
    let geometry = SceneGeometry::new(&scene, panda.clone(), StreamSettings::default()).unwrap();
    let table = geometry
        .surfaces
        .iter()
        .find(|s| s.name == "low_table")
        .unwrap()
        .clone();
    let past = |p: &nalgebra::Isometry3<f64>| table.overhang(&shape, p, 0.01).unwrap();
    let local = table.frame.inverse() * pose;
    let (x, y) = (local.translation.x, local.translation.y);
    let inward = if table.half_size[0] - x.abs() < table.half_size[1] - y.abs() {
        nalgebra::Vector3::new(-x.signum(), 0.0, 0.0)
    } else {
        nalgebra::Vector3::new(0.0, -y.signum(), 0.0)
    };
    let inward = table.frame.rotation * inward;
    let mut done = 0;
    let mut step = None;
    while past(&pose) > needed - 0.005 {
        pose.translation.vector += inward * 0.002;
        scene
            .objects
            .iter_mut()
            .find(|o| o.name == "plate")
            .unwrap()
            .pose = pose;
        let problem = ManipulationProblem::from_scene(&scene, &hand).unwrap();
        let offered = problem.problem.init.iter().any(|f| {
            f.predicate.eq_ignore_ascii_case("anygrasp") && f.args[0].as_name() == Some("plate")
        });
        let s = plan_skill_step(
            &scene,
            &panda,
            &skill,
            &objects,
            &[],
            &home,
            &home,
            2,
            3,
            None,
        )
        .unwrap();
        if s == SkillStep::Done {
            done += 1;
            assert!(
                offered,
                "done {} m past the side, no grasp offered",
                past(&pose)
            );
        }
        step = Some(s);
    }
    assert!(done > 0, "done nowhere on the way");
    assert!(
        matches!(step, Some(SkillStep::Motion { .. })),
        "{} m past the side: {step:?}",
        past(&pose)
    );
}

/// Each skill is offered only the objects of the sizes it was trained on: in the serving
/// scene, EdgePush the 8 cm plate (not the 2 cm cup, which it would push towards the edge),
/// Retrieve the cup (not the plate, nor the bar).
#[test]
fn a_skill_is_offered_only_targets_of_the_sizes_it_was_trained_on() {
    assert!(orl_test_support::onnxruntime(), "the ONNX Runtime");
    let skills = open_skills(&[bundle_dir("edge-push"), bundle_dir("retrieve-sweep")]).unwrap();
    let scene = Scenario::load(orl_test_support::scenario("serving"))
        .unwrap()
        .nominal();
    let facts: Vec<String> = skill_target_facts(&scene, &skills, &[])
        .iter()
        .map(|f| format!("{} {}", f.predicate, f.args[0].as_name().unwrap()))
        .collect();
    assert_eq!(facts, ["edgepush-target plate", "retrieve-target cup"]);
    // Planned, the cup is fetched with the bar and the plate pushed over the edge.
    let plan = plan_scene(
        &scene,
        &Panda::new(),
        &PlanningOptions {
            skills,
            ..PlanningOptions::default()
        },
    )
    .unwrap();
    let skill_steps: Vec<(&str, &str)> = plan
        .steps
        .iter()
        .filter(|s| matches!(s.motion, Motion::Skill(_)))
        .map(|s| (s.action.as_str(), s.object.as_deref().unwrap()))
        .collect();
    assert_eq!(
        skill_steps,
        [("edgepush", "plate"), ("retrieve", "cup")],
        "{plan}"
    );
}

/// Serving seed 9 through the stack: the first sweep brought the cup into reach and left the
/// bar against it, so that no grasp of the cup cleared the bar. The skill went on sweeping
/// (seven steps, the cup carried about and at last tipped against the bar) where the plan
/// that follows could move the bar: the effect counts without the skill's own tool.
#[test]
fn a_sweep_is_done_once_the_cup_could_be_picked_but_for_the_bar_beside_it() {
    use orl_domain::skill_step::{SkillStep, plan_skill_step};
    use orl_domain::streams::{SceneGeometry, StreamSettings};
    assert!(orl_test_support::onnxruntime(), "the ONNX Runtime");
    let skill =
        PlanningSkill::open(&bundle_dir("retrieve-sweep")).unwrap_or_else(|e| panic!("{e}"));
    // Where perception saw them after the first sweep (request 11 of that run).
    let scene = serving_at(
        9,
        &[
            ("cup", [0.5383, 0.0426, 0.1797, -1.120]),
            ("bar", [0.6111, 0.0581, 0.1698, 0.856]),
            ("plate", [0.2718, -0.5328, 0.4149, 0.0]),
        ],
    );
    let objects = sweep_objects(&skill);
    let panda = Panda::new();
    let geometry = SceneGeometry::new(&scene, panda.clone(), StreamSettings::default()).unwrap();
    let cup = scene.object("cup").unwrap().pose;
    let others = |skip: &[&str]| -> Vec<(String, nalgebra::Isometry3<f64>)> {
        scene
            .objects
            .iter()
            .filter(|o| o.name != "cup" && !skip.contains(&o.name.as_str()))
            .map(|o| (o.name.clone(), o.pose))
            .collect()
    };
    assert!(
        !geometry.pick_possible("cup", &cup, &others(&[])),
        "the bar blocks every grasp"
    );
    assert!(
        geometry.pick_possible("cup", &cup, &others(&["bar"])),
        "in reach but for the bar"
    );
    let home = scene.robot.home;
    let step = plan_skill_step(
        &scene,
        &panda,
        &skill,
        &objects,
        &[0.55, 0.05],
        &home,
        &home,
        1,
        9,
        None,
    )
    .unwrap();
    if let SkillStep::Motion { push, .. } = step {
        panic!("another sweep, {push:?}, where the cup is in reach but for the bar");
    }
}

/// Serving seed 5 through the stack: the first sweep left the cup at the low table's side by
/// the high table, and π's next sweep set the bar down where the hand holding it would meet
/// the high table (π was trained without it): every grip failed, and the run ended. The step
/// is the nearest sweep the arm can carry out there. (The sweep bundle of 2026-12-25 asks
/// for the grip 0.146 m short of the cup; the nearest the arm can make sets it down 0.25 m
/// short, 0.526 of the action space away.)
#[test]
fn a_sweep_pi_asks_beside_the_high_table_becomes_the_nearest_the_arm_can_make() {
    use orl_domain::skill_step::{SkillStep, plan_skill_step};
    assert!(orl_test_support::onnxruntime(), "the ONNX Runtime");
    let skill =
        PlanningSkill::open(&bundle_dir("retrieve-sweep")).unwrap_or_else(|e| panic!("{e}"));
    // Where that run left them (the simulator's truth at its end).
    let scene = serving_at(
        5,
        &[
            ("cup", [0.8753, -0.1611, 0.18, -1.309]),
            ("bar", [0.5875, -0.0227, 0.17, -2.4]),
            ("plate", [0.2692, -0.5073, 0.4149, 0.785]),
        ],
    );
    let objects = sweep_objects(&skill);
    let goal = [0.55, -0.05];
    let wanted = skill.act_in(&scene, &objects, &goal).unwrap();
    let home = scene.robot.home;
    let step = plan_skill_step(
        &scene,
        &Panda::new(),
        &skill,
        &objects,
        &goal,
        &home,
        &home,
        1,
        5,
        None,
    )
    .unwrap_or_else(|e| panic!("no sweep for π's {wanted:?}: {e}"));
    let SkillStep::Motion {
        action, motions, ..
    } = step
    else {
        panic!("the cup is out of reach")
    };
    assert_ne!(
        action, wanted,
        "π's own sweep can be made here: the test shows nothing"
    );
    let share = |k: usize| {
        let space = &skill.manifest.spaces.action;
        (f64::from(action[k]) - f64::from(wanted[k])) / (space.high()[k] - space.low()[k])
    };
    let moved = (0..action.len())
        .map(|k| share(k).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(
        moved <= 0.6,
        "{action:?} is far from π's {wanted:?} ({moved})"
    );
    assert_eq!(motions.last().unwrap().path.last(), Some(&home));
}

/// Serving seed 5 through the stack: the sweep brought the cup into reach with the bar
/// beside it, so that no grasp of the cup cleared the bar; the task planned again from there
/// chose the sweep once more, which was done at once. With the sweep's effect reached on
/// the cup, the sweep is not offered it again, and the plan moves the bar out of the way.
#[test]
fn after_a_sweep_whose_effect_was_reached_the_plan_moves_the_bar_instead() {
    assert!(orl_test_support::onnxruntime(), "the ONNX Runtime");
    let skills = open_skills(&[bundle_dir("edge-push"), bundle_dir("retrieve-sweep")]).unwrap();
    // Where that run left them; the plate is on the high table already.
    let scene = serving_at(
        5,
        &[
            ("cup", [0.5297, -0.1614, 0.18, -1.306]),
            ("bar", [0.6545, -0.0496, 0.17, -2.203]),
            ("plate", [0.2695, -0.5102, 0.4149, 0.785]),
        ],
    );
    // The sweep is left out for the cup, and for nothing else.
    let facts = |reached: &[(String, String)]| -> Vec<String> {
        skill_target_facts(&scene, &skills, reached)
            .iter()
            .map(|f| format!("{} {}", f.predicate, f.args[0].as_name().unwrap()))
            .collect()
    };
    let reached = [("retrieve".to_string(), "cup".to_string())];
    assert_eq!(facts(&[]), ["edgepush-target plate", "retrieve-target cup"]);
    assert_eq!(facts(&reached), ["edgepush-target plate"]);
    let options = |reached: Vec<(String, String)>| PlanningOptions {
        seed: 5,
        skills: skills.clone(),
        effects_reached: reached,
        ..PlanningOptions::default()
    };
    let skill_steps = |plan: &orl_domain::plan::Plan| -> Vec<String> {
        plan.steps
            .iter()
            .filter(|s| matches!(s.motion, Motion::Skill(_)))
            .map(|s| s.action.clone())
            .collect()
    };
    let plan = plan_scene(
        &scene,
        &Panda::new(),
        &options(vec![("retrieve".into(), "cup".into())]),
    )
    .unwrap();
    assert!(skill_steps(&plan).is_empty(), "{plan}");
    let picked: Vec<&str> = plan
        .steps
        .iter()
        .filter(|s| s.action == "pick")
        .map(|s| s.object.as_deref().unwrap())
        .collect();
    let at = |o: &str| picked.iter().position(|p| *p == o);
    assert!(at("bar") < at("cup") && at("bar").is_some(), "{plan}");
}

/// Whether an object can be picked must not depend on where the arm is: serving seed 9's
/// sweep was judged done from one configuration and its pick refused from another. Over the
/// serving low table on a 2 cm grid, from home and from four random configurations, the cup
/// is pickable at the same places (with the two IK solutions nearest the arm alone, 12 to
/// 17 places of 900 disagreed, and 17 pickable places were missed from home).
#[test]
fn whether_a_cup_can_be_picked_does_not_depend_on_where_the_arm_is() {
    use orl_domain::streams::{SceneGeometry, StreamSettings};
    let base = serving_at(9, &[]);
    let panda = Panda::new();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut arms = vec![base.robot.home];
    arms.extend((0..4).map(|_| {
        let mut q = base.robot.home;
        for joint in q.iter_mut() {
            *joint += rng.random_range(-0.8..0.8);
        }
        q
    }));
    let geometries: Vec<SceneGeometry> = arms
        .iter()
        .map(|q| {
            let mut scene = base.clone();
            scene.robot.home = *q;
            SceneGeometry::new(&scene, panda.clone(), StreamSettings::default()).unwrap()
        })
        .collect();
    let mut cup = base.object("cup").unwrap().pose;
    let mut pickable = 0;
    for i in 0..36 {
        for j in 0..25 {
            cup.translation.vector.x = 0.3 + 0.02 * i as f64;
            cup.translation.vector.y = -0.24 + 0.02 * j as f64;
            let answers: Vec<bool> = geometries
                .iter()
                .map(|g| g.pick_possible("cup", &cup, &[]))
                .collect();
            assert!(
                answers.iter().all(|a| *a == answers[0]),
                "the cup at {:?}: {answers:?} from {arms:?}",
                cup.translation.vector
            );
            pickable += usize::from(answers[0]);
        }
    }
    assert!(pickable > 450, "{pickable} of 900 pickable");
}

/// Serving's scene of `seed` with objects moved to (x, y, z, yaw): where a run left them,
/// each standing on the table under it as the planner server puts what perception sees
/// (its bottom on the top, `scene_from_estimate`).
fn serving_at(seed: u64, poses: &[(&str, [f64; 4])]) -> orl_scenario::SceneInstance {
    orl_test_support::scene_at("serving", seed, poses)
}

/// A sweep's objects in its call's order: the cup its target, the bar the other.
fn sweep_objects(skill: &PlanningSkill) -> Vec<String> {
    let mut objects = vec!["bar".to_string(); skill.spec.objects];
    objects[skill.spec.target_index] = "cup".to_string();
    objects
}

#[test]
fn hb_pushes_the_plate_toward_its_nearest_side_assumes_the_effect_and_carries_the_planned_line_out()
{
    use orl_domain::method::Method;
    use orl_domain::skill_step::{SkillStep, SkillStepError, plan_planned_push};
    if !orl_test_support::onnxruntime() {
        return;
    }
    let skill =
        Arc::new(PlanningSkill::open(&bundle_dir("edge-push")).unwrap_or_else(|e| panic!("{e}")));
    let panda = Panda::new();
    // 10 cm from the low table's +y side, farther from the others.
    let scene = orl_test_support::scene_at("edge-push", 1, &[("plate", [0.45, 0.15, 0.0, 0.3])]);
    let options = PlanningOptions {
        seed: 1,
        skills: vec![skill.clone()],
        skill_settings: SkillSettings {
            method: Method::Hb,
            ..SkillSettings::default()
        },
        ..PlanningOptions::default()
    };
    let plan = plan_scene(&scene, &panda, &options).unwrap_or_else(|e| panic!("{e}"));
    let actions: Vec<&str> = plan.steps.iter().map(|s| s.action.as_str()).collect();
    let pushes = actions.iter().filter(|a| **a == "edgepush").count();
    assert_eq!(pushes, 1, "{plan}");
    let at = actions.iter().position(|a| *a == "edgepush").unwrap();
    let call = skill_call(&plan, at).clone();
    assert_eq!(call.optimism, 1.0, "HB takes its effect as certain");
    let &[fx, fy, tx, ty] = call.sub_goal.as_slice() else {
        panic!("x_g is the push line: {:?}", call.sub_goal)
    };
    // Along the outward normal of the table's +y side (the table is turned by its seed).
    let table = scene.table("low_table").unwrap();
    let normal = table.pose.rotation * nalgebra::Vector3::y();
    let line = nalgebra::Vector3::new(tx - fx, ty - fy, 0.0);
    assert!(
        line.normalize().dot(&normal) > 1.0 - 1e-9,
        "{line} against {normal}"
    );
    // The observe puts the plate where HB assumed it: moved along the normal, yaw kept, the
    // rim past the side by the middle of what a placement by the rim may have (4.5 cm for
    // the fingers, and as far as keeps the centre 1.5 cm in).
    assert!(
        matches!(plan.steps[at + 1].motion, Motion::Observe),
        "{actions:?}"
    );
    let before = scene.object("plate").unwrap().pose;
    let after = plan.steps[at + 1].object_isometry().unwrap();
    let moved = after.translation.vector - before.translation.vector;
    assert!(moved.cross(&normal).norm() < 1e-9, "{moved}");
    assert!((after.rotation.angle_to(&before.rotation)).abs() < 1e-9);
    let local = table.pose.inverse() * after;
    // Half the footprint across the side (the scenario draws a disc or a box).
    let across = match scene.object("plate").unwrap().shape {
        orl_scenario::Shape::Cylinder { radius, .. } => radius,
        orl_scenario::Shape::Cuboid { half_extents: e } => {
            let (sin, cos) = local.rotation.euler_angles().2.sin_cos();
            sin.abs() * e.x + cos.abs() * e.y
        }
    };
    let past = local.translation.y + across - table.half_extents.y;
    let middle = 0.5 * (0.045 + across - 0.015);
    assert!((past - middle).abs() < 1e-6, "{past} against {middle}");
    let pick = plan.steps[at + 2..].iter().find(|s| s.action == "pick");
    assert_eq!(
        pick.map(|p| p.object_pose),
        Some(plan.steps[at + 1].object_pose)
    );

    // Carried out: the planned line once, then done without a look.
    let objects = ["plate".to_string()];
    let home = scene.robot.home;
    let step = |line: &[f64], n| {
        plan_planned_push(&scene, &panda, &skill, &objects, line, &home, &home, n, 1)
    };
    match step(&call.sub_goal, 0) {
        Ok(SkillStep::Motion { push, motions, .. }) => {
            assert_eq!(push, ([fx, fy], [tx, ty]));
            let names: Vec<&str> = motions.iter().map(|m| m.name).collect();
            assert!(names.contains(&"skill_push"), "{names:?}");
        }
        other => panic!("the planned push is made: {other:?}"),
    }
    assert_eq!(step(&call.sub_goal, 1).unwrap(), SkillStep::Done);
    assert!(matches!(
        step(&call.sub_goal[..3], 0),
        Err(SkillStepError::PlannedLine { given: 3, .. })
    ));
}

#[test]
fn hb_runs_what_follows_its_push_from_where_the_arm_is_not_from_where_the_plan_began() {
    use orl_domain::method::Method;
    use orl_domain::refine::{after_observes, from_where_the_arm_is};
    if !orl_test_support::onnxruntime() {
        return;
    }
    let skill =
        Arc::new(PlanningSkill::open(&bundle_dir("edge-push")).unwrap_or_else(|e| panic!("{e}")));
    let panda = Panda::new();
    let mut scene =
        orl_test_support::scene_at("edge-push", 1, &[("plate", [0.45, 0.15, 0.0, 0.3])]);
    // The task planned after a survey: from the survey's viewpoint, not from home. The push
    // ends at home, where the plan's next motion does not start.
    let home = scene.robot.home;
    let mut away = home;
    away[0] = -0.6;
    scene.robot.home = away;
    let options = PlanningOptions {
        seed: 1,
        skills: vec![skill],
        skill_settings: SkillSettings {
            method: Method::Hb,
            ..SkillSettings::default()
        },
        ..PlanningOptions::default()
    };
    let plan = plan_scene(&scene, &panda, &options).unwrap_or_else(|e| panic!("{e}"));
    let at = plan
        .steps
        .iter()
        .position(|s| s.action == "edgepush")
        .unwrap_or_else(|| panic!("{plan}"));
    let following = after_observes(&plan, at + 1);
    let first_start = |steps: &[orl_domain::plan::PlanStep]| match &steps[0].motion {
        Motion::Path { path } => path[0],
        other => panic!("{} first: {other:?}", steps[0].action),
    };
    assert!(
        orl_motion::joint_distance(&first_start(following), &away) < 1e-9,
        "{plan}"
    );
    let done = orl_domain::plan::Plan {
        steps: plan.steps[..plan.steps.len() - following.len()].to_vec(),
        ..plan.clone()
    };
    let assumed = done.scene_after(&scene).unwrap_or_else(|e| panic!("{e}"));
    let steps = from_where_the_arm_is(&assumed, &panda, following, home, &options)
        .unwrap_or_else(|e| panic!("{e}"));
    // The same actions on the same objects, the first motion from home.
    let names = |s: &[orl_domain::plan::PlanStep]| {
        s.iter()
            .map(|s| (s.action.clone(), s.object.clone()))
            .collect::<Vec<_>>()
    };
    assert_eq!(names(&steps), names(following));
    assert!(orl_motion::joint_distance(&first_start(&steps), &home) < 1e-9);
    // The pick where HB assumed the plate, as planned (to the round-off of the pose's
    // passage through the scene).
    let pick = |s: &[orl_domain::plan::PlanStep]| {
        s.iter()
            .find(|s| s.action == "pick")
            .and_then(|p| p.object_isometry())
            .unwrap()
    };
    let (a, b) = (pick(&steps), pick(following));
    assert!((a.translation.vector - b.translation.vector).norm() < 1e-12);
    assert!(a.rotation.angle_to(&b.rotation) < 1e-9);
}
