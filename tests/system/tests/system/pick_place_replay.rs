//! Issue 3's acceptance: the pick-place scenario planned for 50 seeds, 50 of 50 solved, and
//! every plan replayed in the simulator reaches the goal without colliding.

use orl_domain::solve::{PlanningOptions, plan_scene};
use orl_robot_model::Panda;
use orl_scenario::Scenario;
use orl_sim_world::{SimConfig, SimWorld};

#[test]
fn fifty_pick_place_plans_reach_the_goal_in_simulation() {
    // CPU-bound: beside a whole run it would starve that run's 1 kHz loops.
    let _lane = crate::support::lane();
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/pick-place.toml"
    );
    let scenario = Scenario::load(path).unwrap();
    let panda = Panda::new();
    let mut failures = Vec::new();
    for seed in 0..50 {
        let scene = scenario.instantiate(seed).unwrap();
        let options = PlanningOptions {
            seed,
            ..PlanningOptions::default()
        };
        let plan = match plan_scene(&scene, &panda, &options) {
            Ok(plan) => plan,
            Err(e) => {
                failures.push(format!("seed {seed}: not planned: {e}"));
                continue;
            }
        };
        let mut world = SimWorld::new(&scene, SimConfig::default()).unwrap();
        let report = orl_system_tests::replay(&plan, &mut world);
        let cup = world.body_pose("cup").unwrap().translation.vector;
        let high = scene.table("high_table").unwrap();
        let on_high =
            high.covers_xy(cup.x, cup.y, 0.0) && (cup.z - (high.top_z() + 0.03)).abs() < 0.01;
        if !report.failures.is_empty() || !report.collisions.is_empty() || !on_high {
            failures.push(format!(
                "seed {seed}: failures {:?}, collisions {:?}, cup at {cup:?}",
                report.failures, report.collisions
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of 50 failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}
