//! Issue 19's calibration through the real processes (orl-sim with the D435 noise model,
//! the executive, orl-camera; processes/calibrate-sim.toml): `orl calibrate hand-eye`
//! recovers a camera mount the scenario does not say (orl-sim's `--camera-mount-offset`),
//! a few millimetres and about a degree off and a decimetre off, within 1 mm and 0.2°;
//! `orl calibrate table` measures a low table that the simulator has moved, lowered and
//! turned, within the tolerances below; bad input is refused before anything moves. The
//! truth is read here only: the procedures are told the nominal scenario alone.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Point2, Rotation2, Vector2};
use orl_scenario::Scenario;
use orl_sim_world::MountOffset;

use crate::support::workspace_root;
use crate::support::{ArmMonitor, OrlRun, binaries, lane, namespace, wait_gone};

/// What `orl calibrate` starts on the simulation backend.
const CALIBRATE: [(&str, &str); 4] = [
    ("orl", "orl"),
    ("orl-sim-server", "orl-sim"),
    ("orl-executive", "orl-executive"),
    ("orl-capture", "orl-camera"),
];

/// The acceptance of issue 19.
const MAX_TRANSLATION_MM: f64 = 1.0;
const MAX_ROTATION_DEG: f64 = 0.2;

fn scratch(test: &str) -> PathBuf {
    orl_test_support::scratch(Path::new(env!("CARGO_TARGET_TMPDIR")), test)
}

/// Where the calibration cell's file puts the sphere.
const SPHERE_XY: &str = "xy = [0.55, 0.1]";

/// A copy of processes/calibrate-sim.toml in `dir` whose orl-sim builds `truth` instead of
/// the scenario the calibration is given.
fn graph_with_truth(dir: &Path, truth: &Path) -> PathBuf {
    let graph =
        std::fs::read_to_string(workspace_root().join("processes/calibrate-sim.toml")).unwrap();
    let sim_args = r#"args = ["--scenario", "{scenario}", "--seed""#;
    assert!(graph.contains(sim_args), "orl-sim's args changed:\n{graph}");
    let graph = graph.replacen(
        sim_args,
        &format!(r#"args = ["--scenario", "{}", "--seed""#, truth.display()),
        1,
    );
    let path = dir.join("calibrate-truth.toml");
    std::fs::write(&path, graph).unwrap();
    path
}

/// Runs `orl calibrate hand-eye` with the camera mounted off by `offset` in orl-sim (and,
/// with `sphere_xy`, the sphere standing there instead of where the scenario says), checks
/// the file it writes (read as orl-camera reads it) against that truth, and returns the
/// errors (mm, degrees).
fn hand_eye_recovers(test: &str, offset: &str, sphere_xy: Option<[f64; 2]>) -> (f64, f64) {
    let _lane = lane();
    binaries(&CALIBRATE);
    let ns = namespace(test);
    let dir = scratch(test);
    let out = dir.join("hand_eye.toml");
    let report = dir.join("report.json");
    let scenario = workspace_root().join("scenarios/calibrate-hand-eye.toml");
    let mut args = vec![
        scenario.display().to_string(),
        format!("--sim-camera-mount-offset={offset}"),
        "--out".into(),
        out.display().to_string(),
        "--report".into(),
        report.display().to_string(),
    ];
    let mut sphere_truth = Scenario::load(&scenario).unwrap().nominal().targets[0].centre;
    if let Some([x, y]) = sphere_xy {
        let text = std::fs::read_to_string(&scenario).unwrap();
        assert!(
            text.contains(SPHERE_XY),
            "the sphere moved in {}",
            scenario.display()
        );
        let truth = dir.join("truth.toml");
        std::fs::write(
            &truth,
            text.replacen(SPHERE_XY, &format!("xy = [{x}, {y}]"), 1),
        )
        .unwrap();
        sphere_truth = Scenario::load(&truth).unwrap().nominal().targets[0].centre;
        args.extend([
            "--graph".into(),
            graph_with_truth(&dir, &truth).display().to_string(),
        ]);
    }
    let monitor = ArmMonitor::start(&ns);
    let start = Instant::now();
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let mut run = OrlRun::start_command(&ns, &["calibrate", "hand-eye"], &args);
    let status = run.wait(Duration::from_secs(300));
    let wall = start.elapsed().as_secs_f64();
    let log = run.log();
    assert!(
        status.success(),
        "orl calibrate hand-eye failed ({status}):\n{log}"
    );

    let nominal = Scenario::load(&scenario).unwrap().camera.mount.isometry();
    let truth: Isometry3<f64> = offset.parse::<MountOffset>().unwrap().apply(&nominal);
    let found = orl_capture::load_hand_eye(&out).expect("the hand-eye file reads back");
    let dt_mm = (found.translation.vector - truth.translation.vector).norm() * 1e3;
    let dr_deg = found.rotation.angle_to(&truth.rotation).to_degrees();
    let moved_mm = (truth.translation.vector - nominal.translation.vector).norm() * 1e3;
    let turned_deg = truth.rotation.angle_to(&nominal.rotation).to_degrees();
    eprintln!(
        "orl calibrate hand-eye, mount {moved_mm:.1} mm and {turned_deg:.2}° off the scenario's: \
         recovered within {dt_mm:.3} mm and {dr_deg:.4}° in {wall:.1} s"
    );
    assert!(
        dt_mm < MAX_TRANSLATION_MM && dr_deg < MAX_ROTATION_DEG,
        "hand_T_camera off the truth by {dt_mm:.3} mm, {dr_deg:.4}°:\n{log}"
    );
    // Not the nominal mount written back: the truth was far from it.
    assert!(
        moved_mm > 3.0 && turned_deg > 0.5,
        "{moved_mm} {turned_deg}"
    );

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    // The sphere found where it stands, not where the file said.
    let found_sphere: Vec<f64> = report["sphere_in_base"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let sphere_mm =
        (nalgebra::Vector3::from_column_slice(&found_sphere) - sphere_truth.coords).norm() * 1e3;
    assert!(
        sphere_mm < 1.0,
        "sphere found {sphere_mm:.2} mm off:\n{log}"
    );
    let stations = report["stations"].as_array().unwrap();
    let used = stations
        .iter()
        .filter(|s| s["residual_mm"].is_number())
        .count();
    assert!(
        used >= 10,
        "only {used} stations saw the sphere: {report:#}"
    );
    assert!(report["rms_mm"].as_f64().unwrap() < 0.5, "{report:#}");
    assert!(log.contains("residuals: rms"), "{log}");
    let arm = monitor.record();
    assert!(arm.samples > 1000, "{arm:?}");
    arm.assert_clean_run();
    let left = wait_gone(&ns, Duration::from_secs(5));
    assert!(left.is_empty(), "left running: {left:?}");
    (dt_mm, dr_deg)
}

#[test]
fn orl_calibrate_hand_eye_recovers_a_mount_a_few_millimetres_and_a_degree_off() {
    hand_eye_recovers(
        "calibrate_he_small",
        "0.004,-0.003,0.002,0.012,-0.008,0.015",
        None,
    );
}

#[test]
fn orl_calibrate_hand_eye_recovers_a_mount_a_decimetre_off() {
    // 0.1 m exactly and turned by 2°, and the sphere 4.2 cm from where the scenario says.
    hand_eye_recovers(
        "calibrate_he_far",
        "0.06,-0.048,0.064,0.02,0.01,-0.03",
        Some([0.58, 0.07]),
    );
}

/// The low table where the simulator has it (the test's truth): 2 cm and 1.5 cm off in x
/// and y, its top 1 cm lower, turned by 0.03 rad. The high table stays as the file says;
/// both are calibrated.
const TRUTH_TABLE: (&str, &str) = (
    "size = [1.0, 0.5, 0.15]\ncenter = [0.75, 0.0, 0.075]",
    "size = [1.0, 0.5, 0.14]\ncenter = [0.77, 0.015, 0.07]\nyaw = 0.03",
);
/// Tolerances of the table overlay against the truth.
const TOP_TOLERANCE_MM: f64 = 2.0;
const YAW_TOLERANCE_DEG: f64 = 0.2;
const EDGE_TOLERANCE_MM: f64 = 3.0;

#[test]
fn orl_calibrate_table_measures_a_table_the_simulator_moved() {
    let _lane = lane();
    binaries(&CALIBRATE);
    let ns = namespace("calibrate_table");
    let dir = scratch("calibrate_table");
    let root = workspace_root();
    let nominal_path = root.join("scenarios/pick-place.toml");
    // orl-sim builds the moved table; the calibration reads the file as shipped.
    let text = std::fs::read_to_string(&nominal_path).unwrap();
    assert!(
        text.contains(TRUTH_TABLE.0),
        "pick-place's low table changed"
    );
    let truth_path = dir.join("truth.toml");
    std::fs::write(&truth_path, text.replacen(TRUTH_TABLE.0, TRUTH_TABLE.1, 1)).unwrap();
    let graph_path = graph_with_truth(&dir, &truth_path);
    let out = dir.join("tables.overlay.toml");

    let monitor = ArmMonitor::start(&ns);
    let start = Instant::now();
    let mut run = OrlRun::start_command(
        &ns,
        &["calibrate", "table"],
        &[
            nominal_path.to_str().unwrap(),
            "--graph",
            graph_path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    let status = run.wait(Duration::from_secs(300));
    let wall = start.elapsed().as_secs_f64();
    let log = run.log();
    assert!(
        status.success(),
        "orl calibrate table failed ({status}):\n{log}"
    );

    let truth = Scenario::load(&truth_path).unwrap().nominal();
    let overlaid = Scenario::load_with_overlay(&nominal_path, Some(&out))
        .expect("the overlay applies")
        .nominal();
    let overlay = orl_scenario::Overlay::load(&out).unwrap();
    assert_eq!(overlay.file.tables.len(), 2, "{log}");
    for entry in &overlay.file.tables {
        let truth = truth.table(&entry.name).unwrap();
        let measured = overlaid.table(&entry.name).unwrap();
        let top_mm = (measured.top_z() - truth.top_z()).abs() * 1e3;
        let yaw = truth.pose.rotation.euler_angles().2;
        let yaw_deg = (measured.pose.rotation.euler_angles().2 - yaw)
            .abs()
            .to_degrees();
        // Every measured edge lies on the truth's side it names.
        let edges = &entry.measured.as_ref().unwrap().edges;
        let c = truth.pose.translation.vector.xy();
        let mut worst_edge_mm: f64 = 0.0;
        for e in edges {
            let (normal, half) = match e.side.as_str() {
                "+x" => (Vector2::x(), truth.half_extents.x),
                "-x" => (-Vector2::x(), truth.half_extents.x),
                "+y" => (Vector2::y(), truth.half_extents.y),
                _ => (-Vector2::y(), truth.half_extents.y),
            };
            let n = Rotation2::new(yaw) * normal;
            for p in [e.start, e.end] {
                let off = (Point2::new(p[0], p[1]).coords - c).dot(&n) - half;
                worst_edge_mm = worst_edge_mm.max(off.abs() * 1e3);
            }
        }
        // The centre follows from the sides seen (both sides of an axis, or one and the
        // file's size).
        let dc = (measured.pose.translation.vector.xy() - c).norm() * 1e3;
        let sides: Vec<&str> = edges.iter().map(|e| e.side.as_str()).collect();
        eprintln!(
            "orl calibrate table, {}: top within {top_mm:.2} mm, yaw within {yaw_deg:.3}°, \
             centre within {dc:.2} mm, sides {sides:?} within {worst_edge_mm:.2} mm",
            entry.name
        );
        assert!(
            sides.len() >= 3,
            "{}: sides measured: {sides:?}\n{log}",
            entry.name
        );
        assert!(
            top_mm < TOP_TOLERANCE_MM,
            "{}: top off by {top_mm:.2} mm\n{log}",
            entry.name
        );
        assert!(
            yaw_deg < YAW_TOLERANCE_DEG,
            "{}: yaw off by {yaw_deg:.3}°\n{log}",
            entry.name
        );
        assert!(
            worst_edge_mm < EDGE_TOLERANCE_MM,
            "{}: an edge is {worst_edge_mm:.2} mm off its side\n{log}",
            entry.name
        );
        assert!(
            dc < EDGE_TOLERANCE_MM,
            "{}: centre off by {dc:.2} mm\n{log}",
            entry.name
        );
    }
    eprintln!("orl calibrate table of both tables: {wall:.1} s");
    monitor.record().assert_clean_run();
    let left = wait_gone(&ns, Duration::from_secs(5));
    assert!(left.is_empty(), "left running: {left:?}");
}

/// Runs `orl <args>` to its end; returns whether it succeeded and what it printed.
fn orl_output(ns: &str, args: &[&str]) -> (bool, String) {
    let mut run = OrlRun::start_command(ns, args, &[]);
    let status = run.wait(Duration::from_secs(60));
    (status.success(), run.log())
}

#[test]
fn orl_calibrate_refuses_bad_input_before_anything_starts() {
    let _lane = lane();
    binaries(&[
        ("orl", "orl"),
        ("orl-planner-server", "orl-planner"),
        ("orl-perception-server", "orl-perception"),
    ]);
    let ns = namespace("calibrate_bad_input");
    let dir = scratch("calibrate_bad_input");
    let out = dir.join("x.toml");
    let out = out.to_str().unwrap();
    let cases: [(&[&str], &str); 5] = [
        (
            &[
                "calibrate",
                "hand-eye",
                "scenarios/pick-place.toml",
                "--out",
                out,
            ],
            "scenarios/pick-place.toml: no [[targets]] entry",
        ),
        (
            &[
                "calibrate",
                "hand-eye",
                "scenarios/calibrate-hand-eye.toml",
                "--out",
                out,
                "--views",
                "3",
            ],
            "--views 3",
        ),
        (
            &[
                "calibrate",
                "hand-eye",
                "scenarios/calibrate-hand-eye.toml",
                "--out",
                out,
                "--backend",
                "hardware",
                "--sim-camera-mount-offset=0.01,0,0,0,0,0",
            ],
            "--camera-mount-offset is a simulation setting",
        ),
        (
            &[
                "calibrate",
                "hand-eye",
                "scenarios/calibrate-hand-eye.toml",
                "--out",
                out,
                "--sim-camera-mount-offset=0.01,0,0",
            ],
            "give six numbers",
        ),
        (
            &[
                "calibrate",
                "table",
                "scenarios/pick-place.toml",
                "--out",
                out,
                "--table",
                "desk",
            ],
            "--table desk: no such table",
        ),
    ];
    for (args, expected) in cases {
        let (ok, log) = orl_output(&ns, args);
        assert!(!ok, "{args:?} succeeded:\n{log}");
        assert!(
            log.contains(expected),
            "{args:?}: no {expected:?} in:\n{log}"
        );
        // Refused before the graph: nothing was started, so nothing could move.
        assert!(!log.contains("started orl-"), "{args:?}:\n{log}");
        assert!(!Path::new(out).exists(), "{args:?} wrote {out}");
    }
    // A bad overlay stops the planner and perception at start-up, naming the file and field.
    let bad = dir.join("bad.overlay.toml");
    std::fs::write(&bad, "[[tables]]\nname = \"bench\"\nyaw = 0.1\n").unwrap();
    let bad = bad.to_str().unwrap();
    let bins = binaries(&[("orl", "orl")]);
    for (binary, extra) in [
        ("orl-planner", vec!["--scene-source", "scenario"]),
        ("orl-perception", vec![]),
    ] {
        let output = std::process::Command::new(bins.join(binary))
            .current_dir(workspace_root())
            .args(["--scenario", "scenarios/pick-place.toml", "--overlay", bad])
            .args(["--namespace", &ns])
            .args(extra)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{binary}: {text}");
        assert!(
            text.contains("bad.overlay.toml:1: tables[0].name")
                && text.contains("no table `bench`"),
            "{binary}: {text}"
        );
    }
    // A good overlay: both start with it and say so.
    let good = dir.join("good.overlay.toml");
    std::fs::write(&good, "[[tables]]\nname = \"low_table\"\nyaw = 0.01\n").unwrap();
    let good = good.to_str().unwrap();
    for (binary, extra, said) in [
        (
            "orl-planner",
            vec!["--scene-source", "scenario"],
            "tables as measured in the overlay",
        ),
        (
            "orl-perception",
            vec![],
            "table heights as measured in the overlay",
        ),
    ] {
        let log_path = dir.join(format!("{binary}.log"));
        let log = std::fs::File::create(&log_path).unwrap();
        let mut child = std::process::Command::new(bins.join(binary))
            .current_dir(workspace_root())
            .args(["--scenario", "scenarios/pick-place.toml", "--overlay", good])
            .args(["--namespace", &ns])
            .args(extra)
            .env("RUST_LOG", "info")
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .unwrap();
        let start = Instant::now();
        let text = loop {
            let text = std::fs::read_to_string(&log_path).unwrap_or_default();
            let exited = child.try_wait().unwrap();
            if text.contains("ready")
                || exited.is_some()
                || start.elapsed() > Duration::from_secs(30)
            {
                break text;
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let status = child.wait().unwrap();
        assert!(
            text.contains(said) && text.contains("ready"),
            "{binary}: {text}"
        );
        assert!(status.success(), "{binary} ({status}): {text}");
    }
    orl_test_support::clean_up(&ns);
    // orl run passes an overlay only to a graph that has a planner or perception to take it.
    let graph = dir.join("sim-only.toml");
    std::fs::write(
        &graph,
        "[[process]]\nname = \"orl-sim\"\nbinary = \"orl-sim\"\nargs = [\"--scenario\", \"{scenario}\"]\n",
    )
    .unwrap();
    let (ok, log) = orl_output(
        &ns,
        &[
            "run",
            "scenarios/pick-place.toml",
            "--graph",
            graph.to_str().unwrap(),
            "--overlay",
            bad,
        ],
    );
    assert!(
        !ok && log.contains("bad.overlay.toml:1: tables[0].name"),
        "{log}"
    );
    let (ok, log) = orl_output(
        &ns,
        &[
            "run",
            "scenarios/pick-place.toml",
            "--graph",
            graph.to_str().unwrap(),
            "--overlay",
            good,
        ],
    );
    assert!(
        !ok && log.contains("runs no orl-planner or orl-perception to take it"),
        "{log}"
    );
    assert!(!log.contains("started orl-"), "{log}");
}
