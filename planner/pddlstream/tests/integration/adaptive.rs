//! PDDLStream on the one-dimensional continuous pick-and-place world.

use crate::line_world;

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use line_world::{Scene, conf_of, pose_of};
use orl_pddlstream::stream::{
    AdaptiveOptions, Fact, IncrementalOptions, OptimisticObjects, PlanOutcome, PlanStatus,
    SetupError, StreamInfo, StreamMap, TimeAccounting, Value, solve_adaptive, solve_incremental,
};

fn options() -> AdaptiveOptions {
    AdaptiveOptions {
        max_time: Duration::from_secs(20),
        initial_complexity: 0,
        ..AdaptiveOptions::default()
    }
}

fn adaptive(scene: &Scene, opts: &AdaptiveOptions) -> (PlanOutcome, HashMap<String, usize>) {
    let calls = Arc::new(Mutex::new(HashMap::new()));
    let mut map = scene.streams(calls.clone());
    let out = solve_adaptive(&scene.problem(), &mut map, opts).unwrap();
    let c = calls.lock().unwrap().clone();
    (out, c)
}

/// Replays a bound plan geometrically: picks and places at the robot's position, moves
/// never crossing the wall, final poses inside the goal regions and pairwise disjoint.
fn check_geometry(scene: &Scene, out: &PlanOutcome) {
    let sol = out.solution.as_ref().expect("solved");
    let mut robot = scene.robot;
    let mut poses: HashMap<String, f64> = scene
        .blocks
        .iter()
        .chain(&scene.obstacles)
        .map(|b| (b.0.to_string(), b.2))
        .collect();
    let mut held: Option<String> = None;
    let mut cost = 0.0;
    for a in &sol.actions {
        match a.name.as_str() {
            "move" => {
                assert!(
                    (conf_of(&a.args[0]) - robot).abs() < 1e-12,
                    "move starts where the robot is"
                );
                let to = conf_of(&a.args[1]);
                if let Some(w) = scene.wall {
                    assert!((robot - w) * (to - w) >= 0.0, "crossed the wall");
                }
                cost += (to - robot).abs();
                robot = to;
            }
            "pick" => {
                let b = a.args[0].as_name().unwrap().to_string();
                assert!(held.is_none());
                assert!(
                    (poses[&b] - pose_of(&a.args[1])).abs() < 1e-12
                        && (conf_of(&a.args[2]) - robot).abs() < 1e-12
                );
                poses.remove(&b);
                held = Some(b);
                cost += 1.0;
            }
            "place" => {
                let b = a.args[0].as_name().unwrap().to_string();
                assert_eq!(held.take().as_deref(), Some(b.as_str()));
                let p = pose_of(&a.args[1]);
                assert!((conf_of(&a.args[2]) - robot).abs() < 1e-12 && (p - robot).abs() < 1e-12);
                for (o, &q) in &poses {
                    assert!(
                        (p - q).abs() >= (scene.width(&b) + scene.width(o)) / 2.0 - 1e-9,
                        "{b} at {p} overlaps {o} at {q}"
                    );
                }
                poses.insert(b, p);
                cost += 1.0;
            }
            other => panic!("unknown action {other}"),
        }
    }
    assert!(
        (cost - sol.cost).abs() < 1e-9,
        "cost {} vs replayed {cost}",
        sol.cost
    );
    for &(b, r) in &scene.goal {
        let &(_, lo, hi) = scene.regions.iter().find(|x| x.0 == r).unwrap();
        let w = scene.width(b);
        assert!(
            poses[b] - w / 2.0 >= lo - 1e-9 && poses[b] + w / 2.0 <= hi + 1e-9,
            "{b} at {} not in {r}",
            poses[b]
        );
    }
}

#[test]
fn adaptive_solves_transfer_and_needs_complexity_above_zero() {
    let scene = line_world::transfer();
    let (out, calls) = adaptive(&scene, &options());
    assert_eq!(out.status, PlanStatus::Solved, "{out}");
    check_geometry(&scene, &out);
    let sol = out.solution.as_ref().unwrap();
    assert_eq!(sol.actions.len(), 4, "move, pick, move, place: {out}");
    // The placement's kinematics chain on a sampled pose: not reachable at complexity 0.
    assert!(out.stats.final_complexity >= 1, "{out}");
    assert_eq!(
        out.stats.streams["sample-pose"].calls as usize,
        calls["sample-pose"]
    );
    let summary = serde_json::to_string(&out.summary()).unwrap();
    assert!(
        summary.contains("\"Solved\"") && summary.contains("sample-pose"),
        "{summary}"
    );
}

#[test]
fn collision_test_rejects_overlapping_placements() {
    let scene = line_world::cluttered();
    for seed in 0..5 {
        let (out, calls) = adaptive(&scene, &AdaptiveOptions { seed, ..options() });
        assert_eq!(out.status, PlanStatus::Solved, "seed {seed}: {out}");
        check_geometry(&scene, &out);
        assert!(
            calls["test-cfree"] >= 1,
            "the collision test must have been consulted"
        );
    }
}

#[test]
fn two_blocks_are_placed_apart() {
    let scene = line_world::two_blocks();
    let (out, _) = adaptive(&scene, &options());
    assert_eq!(out.status, PlanStatus::Solved, "{out}");
    check_geometry(&scene, &out);
    assert_eq!(out.solution.unwrap().actions.len(), 8);
}

#[test]
fn shared_optimistic_objects_also_solve() {
    for scene in [line_world::transfer(), line_world::two_blocks()] {
        let (out, _) = adaptive(
            &scene,
            &AdaptiveOptions {
                optimistic_objects: OptimisticObjects::Shared,
                ..options()
            },
        );
        assert_eq!(out.status, PlanStatus::Solved, "{out}");
        check_geometry(&scene, &out);
    }
}

#[test]
fn exhausted_slot_stream_proves_infeasibility() {
    let scene = line_world::blocked_shelf();
    let t0 = Instant::now();
    let (out, calls) = adaptive(&scene, &options());
    assert_eq!(out.status, PlanStatus::Infeasible, "{out}");
    assert!(t0.elapsed() < Duration::from_secs(10));
    assert!(
        calls["sample-pose"] >= 1 && calls["test-cfree"] >= 1,
        "{calls:?}"
    );
}

#[test]
fn unsolvable_problem_times_out_without_panicking() {
    let scene = line_world::behind_wall();
    let t0 = Instant::now();
    let (out, _) = adaptive(
        &scene,
        &AdaptiveOptions {
            max_time: Duration::from_millis(1500),
            ..options()
        },
    );
    let elapsed = t0.elapsed();
    assert_eq!(out.status, PlanStatus::Timeout, "{out}");
    assert!(out.solution.is_none());
    assert!(
        elapsed >= Duration::from_millis(1500) && elapsed < Duration::from_secs(6),
        "{elapsed:?}"
    );
    assert!(out.stats.streams["plan-motion"].calls > 0);
}

#[test]
fn fixed_seed_gives_the_same_plan() {
    let scene = line_world::cluttered();
    let opts = AdaptiveOptions {
        seed: 7,
        time_accounting: TimeAccounting::Work,
        ..options()
    };
    let plan = |o: &PlanOutcome| {
        o.solution
            .as_ref()
            .unwrap()
            .actions
            .iter()
            .map(|a| a.to_string())
            .collect::<Vec<_>>()
    };
    let (a, _) = adaptive(&scene, &opts);
    let (b, _) = adaptive(&scene, &opts);
    assert_eq!(plan(&a), plan(&b));
    assert_eq!(
        a.stats.streams,
        b.stats
            .streams
            .iter()
            .map(|(k, v)| (
                k.clone(),
                orl_pddlstream::stream::StreamStats {
                    seconds: a.stats.streams[k].seconds,
                    ..v.clone()
                }
            ))
            .collect()
    );
    let (c, _) = adaptive(
        &scene,
        &AdaptiveOptions {
            seed: 8,
            ..opts.clone()
        },
    );
    let (d, _) = adaptive(&scene, &AdaptiveOptions { seed: 9, ..opts });
    assert!(
        plan(&a) != plan(&c) || plan(&a) != plan(&d),
        "other seeds sample other poses"
    );
}

#[test]
fn incremental_solves_the_same_problems() {
    for scene in [
        line_world::transfer(),
        line_world::cluttered(),
        line_world::two_blocks(),
    ] {
        let calls = Arc::new(Mutex::new(HashMap::new()));
        let mut map = scene.streams(calls);
        let out = solve_incremental(
            &scene.problem(),
            &mut map,
            &IncrementalOptions {
                max_time: Duration::from_secs(20),
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(out.status, PlanStatus::Solved, "{out}");
        check_geometry(&scene, &out);
    }
    let scene = line_world::blocked_shelf();
    let mut map = scene.streams(Arc::default());
    let out = solve_incremental(
        &scene.problem(),
        &mut map,
        &IncrementalOptions {
            max_time: Duration::from_secs(10),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(out.status, PlanStatus::Infeasible, "{out}");
}

#[test]
fn missing_stream_implementation_is_a_setup_error() {
    let scene = line_world::transfer();
    let mut map =
        StreamMap::new().function("dist", |_: &[orl_pddlstream::stream::Value]| Some(1.0));
    let err = solve_adaptive(&scene.problem(), &mut map, &options()).unwrap_err();
    assert!(
        matches!(err, SetupError::MissingImplementation(ref n) if n == "sample-pose"),
        "{err}"
    );
}

#[test]
fn stream_failing_once_is_disabled_then_retried() {
    let scene = Scene {
        flaky_ik: true,
        ..line_world::transfer()
    };
    let (out, calls) = adaptive(&scene, &options());
    assert_eq!(out.status, PlanStatus::Solved, "{out}");
    check_geometry(&scene, &out);
    let ik = &out.stats.streams["inverse-kinematics"];
    assert!(ik.calls > ik.successes, "{ik:?}");
    assert_eq!(calls["inverse-kinematics"] as u64, ik.calls);
}

/// Six placements on the shelf are known from the start and only the nearest is in reach.
/// Lazily, each one's inverse kinematics is assumed to succeed and the search tries them one
/// after another, a search each; called eagerly, the unreachable ones never reach the search.
#[test]
fn an_eager_stream_keeps_its_failures_out_of_the_search() {
    let scene = Scene {
        regions: vec![("start", -1.0, 1.0), ("shelf", 4.0, 10.0)],
        // Nothing more is sampled on the shelf than the placements below.
        finite_slots: HashMap::from([("shelf", vec![])]),
        reach: Some(5.0),
        goal: vec![("b1", "shelf")],
        ..line_world::transfer()
    };
    let placements = [4.5, 5.5, 6.5, 7.5, 8.5, 9.5].into_iter().flat_map(|x| {
        let p = Value::custom(line_world::Pose(x));
        [
            Fact::new("Pose", ["b1".into(), p.clone()]),
            Fact::new("Contained", ["b1".into(), p, "shelf".into()]),
        ]
    });
    let problem = scene.problem().with_init(placements);
    let run = |eager: bool| {
        let calls = Arc::new(Mutex::new(HashMap::new()));
        let mut map = scene.streams(calls.clone()).info(
            "inverse-kinematics",
            StreamInfo {
                eager,
                ..Default::default()
            },
        );
        let out = solve_adaptive(&problem, &mut map, &options()).unwrap();
        assert_eq!(out.status, PlanStatus::Solved, "eager {eager}: {out}");
        let placed = out
            .solution
            .as_ref()
            .unwrap()
            .actions
            .iter()
            .find(|a| a.name == "place");
        assert_eq!(pose_of(&placed.expect("a place").args[1]), 4.5, "{out}");
        out.stats.searches
    };
    let (lazy, eager) = (run(false), run(true));
    assert!(lazy >= eager + 4, "searches: lazy {lazy}, eager {eager}");
}

#[test]
fn statistics_driven_efforts_and_a_single_skeleton_still_solve() {
    let scene = line_world::cluttered();
    for seed in 0..3 {
        let opts = AdaptiveOptions {
            seed,
            unit_efforts: false,
            max_skeletons: 1,
            ..options()
        };
        let (out, _) = adaptive(&scene, &opts);
        assert_eq!(out.status, PlanStatus::Solved, "{out}");
        assert_eq!(out.stats.skeletons, 1);
        check_geometry(&scene, &out);
    }
}

#[test]
fn collision_failures_happen_and_are_avoided_across_seeds() {
    let scene = line_world::cluttered();
    let mut failures = 0;
    for seed in 0..12 {
        let (out, _) = adaptive(&scene, &AdaptiveOptions { seed, ..options() });
        assert_eq!(out.status, PlanStatus::Solved, "seed {seed}: {out}");
        check_geometry(&scene, &out);
        let t = &out.stats.streams["test-cfree"];
        failures += t.calls - t.successes;
    }
    // About two thirds of the goal region collides with the rock.
    assert!(failures > 0, "no sampled placement ever collided");
}

#[test]
fn undeclared_certified_predicate_names_the_stream_file_line() {
    let scene = line_world::transfer();
    let mut problem = scene.problem();
    problem.streams.streams[1].certified[0].predicate = "reachable".into();
    let mut map = scene.streams(Arc::default());
    let err = solve_adaptive(&problem, &mut map, &options()).unwrap_err();
    match err {
        SetupError::UndeclaredPredicate { file, line, atom } => {
            assert_eq!(file, "line/stream.pddl");
            assert_eq!(line, 5);
            assert!(atom.contains("reachable"));
        }
        other => panic!("unexpected {other}"),
    }
}

#[test]
fn three_blocks_with_the_authors_settings() {
    // REFERENCE §2: initial complexity 5, ratio 1, ff-wastar3, unit efforts.
    let scene = line_world::three_blocks();
    for seed in 0..3 {
        let opts = AdaptiveOptions {
            seed,
            max_time: Duration::from_secs(30),
            ..AdaptiveOptions::default()
        };
        let (out, _) = adaptive(&scene, &opts);
        assert_eq!(out.status, PlanStatus::Solved, "{out}");
        assert_eq!(out.solution.as_ref().unwrap().actions.len(), 12);
        check_geometry(&scene, &out);
    }
}
