//! The pick-place scenario plans for many seeds, and every plan is geometrically sound.

use orl_domain::plan::Motion;
use orl_domain::solve::{PlanningOptions, plan_scene};
use orl_robot_model::Panda;
use orl_scenario::Scenario;

#[test]
fn pick_place_plans_for_ten_seeds() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/pick-place.toml"
    );
    let scenario = Scenario::load(path).unwrap();
    let panda = Panda::new();
    for seed in 0..10 {
        let scene = scenario.instantiate(seed).unwrap();
        let options = PlanningOptions {
            seed,
            ..PlanningOptions::default()
        };
        let plan =
            plan_scene(&scene, &panda, &options).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        let actions: Vec<&str> = plan.steps.iter().map(|s| s.action.as_str()).collect();
        assert_eq!(
            actions,
            ["move_free", "pick", "move_holding", "place"],
            "seed {seed}: {plan}"
        );
        // Paths join up: each motion starts where the previous one left the arm.
        let mut at = scene.robot.home;
        for step in &plan.steps {
            let paths = step.motion.paths();
            let first = paths[0][0];
            let gap = (0..7).map(|i| (first[i] - at[i]).abs()).fold(0.0, f64::max);
            assert!(
                gap < 1e-9,
                "seed {seed}: {} starts {gap} rad away",
                step.action
            );
            at = *paths.last().unwrap().last().unwrap();
            if let Motion::Approach { .. } = step.motion {
                assert_eq!(paths[0][0], *paths[1].last().unwrap());
            }
        }
        // The cup ends on the high table (top at z = 0.4).
        let place = plan.steps.last().unwrap();
        let (p, _) = place.object_pose.unwrap();
        assert!(
            (p[2] - 0.43).abs() < 1e-9 && (0.25..=0.75).contains(&p[0]),
            "seed {seed}: placed at {p:?}"
        );
    }
}

/// A goal of two facts is planned one fact at a time: the cup's pick-place from the scene,
/// then the mug's from where that plan leaves the arm and the cup, and the parts join into
/// one plan whose motions chain and which leaves both on the high table.
#[test]
fn two_goal_facts_are_planned_one_after_the_other_and_join_into_one_plan() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/pick-place.toml"
    );
    let text = std::fs::read_to_string(path).unwrap().replace(
        r#"goal = ["on cup high_table"]"#,
        r#"goal = ["on cup high_table", "on mug high_table"]"#,
    ) + r#"
[[objects]]
name = "mug"
shape = { type = "box", half_extents = [0.02, 0.02, 0.03] }
mass = 0.1
friction = 0.5
on = "low_table"
xy = [0.45, -0.12]
"#;
    let scene = Scenario::parse(&text, path).unwrap().nominal();
    assert_eq!(scene.goal.len(), 2);
    let panda = Panda::new();
    let plan = plan_scene(&scene, &panda, &PlanningOptions::default()).unwrap();
    let actions: Vec<&str> = plan.steps.iter().map(|s| s.action.as_str()).collect();
    assert_eq!(
        actions,
        [
            "move_free",
            "pick",
            "move_holding",
            "place",
            "move_free",
            "pick",
            "move_holding",
            "place"
        ],
        "{plan}"
    );
    let objects: Vec<_> = plan
        .steps
        .iter()
        .filter_map(|s| s.object.as_deref())
        .collect();
    assert_eq!(
        objects,
        ["cup", "cup", "cup", "mug", "mug", "mug"],
        "{plan}"
    );
    let mut at = scene.robot.home;
    for step in &plan.steps {
        let paths = step.motion.paths();
        let gap = (0..7)
            .map(|i| (paths[0][0][i] - at[i]).abs())
            .fold(0.0, f64::max);
        assert!(gap < 1e-9, "{} starts {gap} rad away", step.action);
        at = *paths.last().unwrap().last().unwrap();
    }
    // Both end on the high table, the mug's placement clear of the cup's.
    let placed: Vec<[f64; 3]> = plan
        .steps
        .iter()
        .filter(|s| s.action == "place")
        .map(|s| s.object_pose.unwrap().0)
        .collect();
    for p in &placed {
        assert!(
            (p[2] - 0.43).abs() < 1e-9 && (0.25..=0.75).contains(&p[0]),
            "{p:?}"
        );
    }
    let apart = (placed[0][0] - placed[1][0]).hypot(placed[0][1] - placed[1][1]);
    assert!(apart > 0.04, "placed {apart} m apart");
    // The scene the joined plan leaves holds the goal.
    let after = plan.scene_after(&scene).unwrap();
    for name in ["cup", "mug"] {
        let o = after.object(name).unwrap();
        assert!((o.pose.translation.z - 0.43).abs() < 1e-9, "{name}");
    }
    assert_eq!(after.robot.home, at);
}

/// Pick-place as a new user varies it (taller tables and a turned one, a cylindrical cup, an
/// oblong cup and a block at drawn yaws): each seed plans the four actions and leaves the cup
/// on the high table, and the symbolic side stays small. Before the planner's grounding and
/// search work of issue 20, the cylinder's searches took 222 ms at the median over 50 seeds
/// (35 seeds past 50 ms); now about 8 ms. The bound is on the median, with room for a
/// loaded machine; docs/figures.md has the per-seed figures.
#[test]
fn pick_place_variants_plan_with_a_small_symbolic_share() {
    let panda = Panda::new();
    for name in [
        "pick-place-tall-tables",
        "pick-place-cylinder",
        "pick-place-turned",
    ] {
        let path = format!("{}/../../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
        let scenario = Scenario::load(&path).unwrap();
        let mut search_ms = Vec::new();
        for seed in 1..=10 {
            let scene = scenario.instantiate(seed).unwrap();
            let options = PlanningOptions {
                seed,
                ..PlanningOptions::default()
            };
            let plan = plan_scene(&scene, &panda, &options)
                .unwrap_or_else(|e| panic!("{name} seed {seed}: {e}"));
            let actions: Vec<&str> = plan.steps.iter().map(|s| s.action.as_str()).collect();
            assert_eq!(
                actions,
                ["move_free", "pick", "move_holding", "place"],
                "{name} seed {seed}: {plan}"
            );
            let after = plan.scene_after(&scene).unwrap();
            let cup = after.object("cup").unwrap();
            let high = after.table("high_table").unwrap();
            let p = cup.pose.translation;
            assert!(
                high.covers_xy(p.x, p.y, 0.0)
                    && (p.z - (high.top_z() + cup.shape.half_height())).abs() < 1e-9,
                "{name} seed {seed}: cup left at {p:?}"
            );
            search_ms.push(plan.stats.search_seconds * 1e3);
        }
        search_ms.sort_by(f64::total_cmp);
        let median = search_ms[search_ms.len() / 2];
        assert!(
            median < 50.0,
            "{name}: symbolic search {median:.1} ms at the median of seeds 1-10 ({search_ms:?})"
        );
    }
}
