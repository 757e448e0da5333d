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
