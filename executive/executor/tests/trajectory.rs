//! Ruckig time parameterisation: limits, rest at the ends, waypoints, deviation.

mod common;

use common::{HOME, first_break, polyline_deviation};
use orl_executive::trajectory::{REST_CYCLES, TrajectoryConfig, TrajectoryError, parameterise};
use orl_robot_model::limits::DOF;

fn offset(d: [f64; DOF]) -> [f64; DOF] {
    std::array::from_fn(|i| HOME[i] + d[i])
}

fn speed(t: &orl_executive::trajectory::JointTrajectory, cycle: usize) -> f64 {
    let a = t.at_cycle(cycle);
    let b = t.at_cycle(cycle + 1);
    (0..DOF)
        .map(|i| ((b[i] - a[i]) / 1e-3).powi(2))
        .sum::<f64>()
        .sqrt()
}

#[test]
fn corners_stay_within_limits_and_stop_exactly_at_each_waypoint() {
    let config = TrajectoryConfig::default();
    let a = offset([0.6, 0.3, -0.4, 0.4, 0.5, 0.3, 0.8]);
    let b = offset([-0.4, -0.3, 0.5, -0.2, -0.6, -0.4, -0.8]);
    let path = [HOME, a, b, HOME];
    let t = parameterise(&HOME, &path, &config).unwrap();
    assert_eq!(first_break(&HOME, &t.samples, config.speed_scale), None);
    assert_eq!(t.stops, 2, "real corners are passed at rest");
    // The arm comes to rest at each corner between two 1 ms samples, a few microradians
    // from it at most (jerk-limited approach: J T^3 / 6).
    for w in [a, b] {
        let closest = t
            .samples
            .iter()
            .map(|q| (0..DOF).map(|i| (q[i] - w[i]).abs()).fold(0.0, f64::max))
            .fold(f64::INFINITY, f64::min);
        assert!(
            closest < 1e-5,
            "the path passes {closest} rad from waypoint {w:?}"
        );
    }
    // Ends at rest, on the last waypoint.
    let n = t.samples.len();
    assert!(t.samples[n - REST_CYCLES..].iter().all(|q| *q == HOME));
    assert!(
        t.max_deviation < 1e-9,
        "rest-to-rest segments are straight: {}",
        t.max_deviation
    );
    assert!(polyline_deviation(&t.samples, &path) < 1e-9);
}

#[test]
fn dense_nearly_collinear_waypoints_are_passed_in_motion_within_the_deviation_bound() {
    let config = TrajectoryConfig::default();
    let end = offset([0.5, 0.4, -0.3, 0.5, 0.2, -0.3, 0.6]);
    // A gently curved dense path (1 mm-ish steps), like a Cartesian approach.
    let path: Vec<[f64; DOF]> = (0..=300)
        .map(|k| {
            let s = k as f64 / 300.0;
            let bow = 0.02 * (std::f64::consts::PI * s).sin();
            std::array::from_fn(|i| {
                HOME[i] + s * (end[i] - HOME[i]) + if i == 2 { bow } else { 0.0 }
            })
        })
        .collect();
    let t = parameterise(&HOME, &path, &config).unwrap();
    assert_eq!(first_break(&HOME, &t.samples, config.speed_scale), None);
    assert!(
        t.pass_throughs > 250,
        "passed {} of 299 without stopping",
        t.pass_throughs
    );
    let dev = polyline_deviation(&t.samples, &path);
    assert!(dev <= config.max_deviation, "deviation {dev}");
    assert!(t.max_deviation <= config.max_deviation);
    // Never slows to a stop in the middle: the speed stays up over the middle half.
    let n = t.samples.len();
    let slowest = (n / 4..3 * n / 4)
        .map(|c| speed(&t, c))
        .fold(f64::INFINITY, f64::min);
    assert!(slowest > 0.1, "slowest mid-path speed {slowest} rad/s");
    // The rest-to-rest time of 300 stops would be far longer than one sweep.
    assert!(t.duration_s() < 5.0, "took {} s", t.duration_s());
}

#[test]
fn a_tighter_deviation_bound_is_kept_too() {
    let config = TrajectoryConfig {
        max_deviation: 1e-5,
        ..TrajectoryConfig::default()
    };
    let end = offset([0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3]);
    let path: Vec<[f64; DOF]> = (0..=40)
        .map(|k| {
            let s = k as f64 / 40.0;
            let bend = 0.05 * s * s;
            std::array::from_fn(|i| {
                HOME[i] + s * (end[i] - HOME[i]) + if i == 0 { bend } else { 0.0 }
            })
        })
        .collect();
    let t = parameterise(&HOME, &path, &config).unwrap();
    assert_eq!(first_break(&HOME, &t.samples, config.speed_scale), None);
    let dev = polyline_deviation(&t.samples, &path);
    assert!(dev <= 1e-5, "deviation {dev}");
}

#[test]
fn full_speed_scale_stays_inside_the_datasheet_limits() {
    let config = TrajectoryConfig {
        speed_scale: 1.0,
        ..TrajectoryConfig::default()
    };
    let far = offset([2.5, 1.5, -2.5, 1.3, 2.5, 2.0, 2.5]);
    let t = parameterise(&HOME, &[far, HOME], &config).unwrap();
    assert_eq!(first_break(&HOME, &t.samples, 1.0), None);
}

#[test]
fn bad_waypoints_are_named() {
    let config = TrajectoryConfig::default();
    let mut bad = HOME;
    bad[3] = f64::NAN;
    let e = parameterise(&HOME, &[HOME, bad], &config).unwrap_err();
    assert!(
        matches!(
            e,
            TrajectoryError::NotFinite {
                waypoint: 1,
                joint: 3,
                ..
            }
        ),
        "{e}"
    );
    bad[3] = 0.5;
    let e = parameterise(&HOME, &[bad], &config).unwrap_err();
    assert!(e.to_string().contains("waypoint 0 joint 4 = 0.5"), "{e}");
    assert_eq!(
        parameterise(&HOME, &[], &config),
        Err(TrajectoryError::Empty)
    );
}

#[test]
fn repeated_waypoints_and_a_path_at_the_start_need_no_motion() {
    let config = TrajectoryConfig::default();
    let t = parameterise(&HOME, &[HOME, HOME, HOME], &config).unwrap();
    assert!(t.samples.is_empty());
    assert_eq!(t.end(), HOME);
}

#[test]
fn a_stretched_motion_keeps_its_path_and_ends_and_only_slows() {
    // A skill's push runs at the speed it was trained at: the same line, three times longer.
    let end = offset([0.2, -0.1, 0.0, 0.15, 0.0, -0.1, 0.3]);
    let t = parameterise(&HOME, &[HOME, end], &TrajectoryConfig::default()).unwrap();
    let slow = t.stretched(3.0 * t.duration_s());
    assert!((slow.duration_s() - 3.0 * t.duration_s()).abs() < 2e-3);
    assert_eq!(slow.start, t.start);
    assert_eq!(slow.samples.last(), t.samples.last());
    let fastest = |t: &orl_executive::trajectory::JointTrajectory| {
        (0..t.samples.len())
            .map(|c| speed(t, c))
            .fold(0.0, f64::max)
    };
    assert!(
        fastest(&slow) <= fastest(&t) / 2.9,
        "{} vs {}",
        fastest(&slow),
        fastest(&t)
    );
    // Still on the straight joint-space segment.
    assert!(polyline_deviation(&slow.samples, &[HOME, end]) < 1e-9);
    assert_eq!(first_break(&HOME, &slow.samples, 0.5), None);
    // A duration it already reaches changes nothing.
    assert_eq!(t.stretched(0.5 * t.duration_s()), t);
}
