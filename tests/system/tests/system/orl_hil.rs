//! `orl hil hil/smoke.toml`, as CI runs it: the shipped smoke suite through every process on
//! the simulation backend, each run judged by the suite's expectations (goal or the failure
//! expected, time bounds, tracking error and speed bounds, no reflex), the faults of each
//! case carried out (orl-camera's drops, delay and noise; the executive killed as the arm
//! moves), and the report with its two plots. A suite that does not parse starts nothing.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use crate::support::{
    json, lane, namespace, stack_binaries, wait_gone, whole_machine, workspace_root,
};

#[test]
fn orl_hil_smoke_suite_meets_its_expectations_and_reports_them() {
    let _lane = lane();
    let out = orl_test_support::scratch(Path::new(env!("CARGO_TARGET_TMPDIR")), "orl_hil");
    let ns = namespace("orl_hil");
    let start = Instant::now();
    let run = Command::new(stack_binaries().join("orl"))
        .current_dir(workspace_root())
        .args(["hil", "hil/smoke.toml", "--namespace", &ns])
        .arg("--out")
        .arg(&out)
        .env("RUST_LOG", "info")
        .output()
        .expect("starting orl hil");
    let stdout = String::from_utf8_lossy(&run.stdout).into_owned();
    let logs: String = std::fs::read_dir(&out)
        .into_iter()
        .flatten()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "log"))
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap_or_default();
            let tail: Vec<&str> = text.lines().rev().take(40).collect();
            format!(
                "--- {}:\n{}\n",
                p.display(),
                tail.into_iter().rev().collect::<Vec<_>>().join("\n")
            )
        })
        .collect();
    assert!(
        run.status.success(),
        "orl hil failed ({}):\n{stdout}\n{}\n{logs}",
        run.status,
        String::from_utf8_lossy(&run.stderr)
    );
    eprintln!(
        "orl hil hil/smoke.toml: {:.0} s\n{stdout}",
        start.elapsed().as_secs_f64()
    );
    assert!(stdout.contains("2 of 2 run(s) as expected"), "{stdout}");

    // The camera faults were carried out by orl-camera, and the goal met through them.
    let stem = "01-pick-place-camera-frames-dropped-delayed-and-noised-seed1";
    let faulty = json(&out.join(format!("{stem}.json")));
    assert!(faulty["failure"].is_null(), "{faulty}");
    let log = std::fs::read_to_string(out.join(format!("{stem}.log"))).unwrap();
    let stopped = log
        .lines()
        .find(|l| l.contains("orl-camera") && l.contains("injected faults: "))
        .unwrap_or_else(|| panic!("orl-camera's summary names no injected fault:\n{log}"));
    eprintln!("{stopped}");
    // "injected faults: D dropped, N delayed (...), Z noised": each kind carried out.
    let counts = stopped.split("injected faults: ").nth(1).unwrap();
    for kind in ["dropped", "delayed", "noised"] {
        let n: u64 = counts
            .split(&format!(" {kind}"))
            .next()
            .and_then(|before| before.split_whitespace().last()?.parse().ok())
            .unwrap_or_else(|| panic!("{kind}: {stopped}"));
        assert!(n > 0, "no frame {kind}: {stopped}");
    }
    let arm = &faulty["arm"];
    assert!(arm["paired"].as_u64().is_some_and(|n| n > 10_000), "{arm}");
    let peak = arm["peak_tracking_error_rad"].as_f64().unwrap();
    assert!(peak > 0.0 && peak <= 0.02, "{arm}");
    assert!(arm["peak_speed_ratio"].as_f64().unwrap() <= 1.0, "{arm}");
    assert_eq!(
        faulty["faults"].as_array().map(Vec::len),
        Some(3),
        "{faulty}"
    );

    // The executive was killed as the arm moved, and the run failed by that death.
    let killed = json(&out.join("02-pick-place-executive-killed-as-the-arm-moves-seed2.json"));
    assert_eq!(killed["failure"]["cause"], "process-died", "{killed}");
    assert_eq!(killed["failure"]["process"], "orl-executive", "{killed}");
    let fault = &killed["faults"][0];
    assert_eq!(fault["fault"], "kill:orl-executive", "{killed}");
    assert!(fault["fired_at_s"].is_number(), "{killed}");

    let md = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    assert!(
        md.contains("**2 of 2 run(s) as expected, 0 regression(s)**"),
        "{md}"
    );
    assert!(md.contains("orl hil hil/smoke.toml"), "{md}");
    for png in ["tracking.png", "timing.png"] {
        let bytes = std::fs::read(out.join(png)).expect(png);
        assert_eq!(&bytes[1..4], b"PNG", "{png}");
    }
    for case in 1..=2 {
        for seed in [1, 2] {
            let left = wait_gone(
                &format!("{ns}-{case}-{seed}"),
                std::time::Duration::from_secs(5),
            );
            assert!(left.is_empty(), "case {case} left running: {left:?}");
        }
    }
}

/// `orl hil hil/franka-sim.toml --backend franka-sim`: the Franka backend in the loop. Each
/// run gets franka-sim (PyPI, installed once under /var/tmp/orl-franka-sim) in a network
/// namespace of its own; the executive drives its FR3 over the FCI with the FCI's motion and
/// communication limits enforced, and orl-sim follows the measured arm with the hand, the
/// objects and the camera. Pick-place reaches its goal, within the tracking bound; with the
/// executive killed the run fails by that death; no namespace is left behind.
#[test]
#[ignore = "franka-sim aborts about one run in three on a 2-core host with an \
            acceleration-discontinuity reflex (a single jerk spike near 1e4 rad/s^3) whose cause \
            is not found yet (issue 19); run it with `cargo test -- --ignored orl_hil_runs`"]
fn orl_hil_runs_pick_place_with_the_franka_backend_against_franka_sim() {
    // franka-sim's MuJoCo server takes most of a core to hold its 1 kHz: beside another
    // whole run on 2 cores its states come late and few.
    let _lanes = whole_machine();
    let out = orl_test_support::scratch(Path::new(env!("CARGO_TARGET_TMPDIR")), "orl_hil_franka");
    let ns = namespace("orl_hil_franka");
    let start = Instant::now();
    let run = Command::new(stack_binaries().join("orl"))
        .current_dir(workspace_root())
        .args(["hil", "hil/franka-sim.toml", "--backend", "franka-sim"])
        .args(["--namespace", &ns])
        .arg("--out")
        .arg(&out)
        .env("RUST_LOG", "info")
        .output()
        .expect("starting orl hil");
    let stdout = String::from_utf8_lossy(&run.stdout).into_owned();
    let log = |name: &str| std::fs::read_to_string(out.join(name)).unwrap_or_default();
    let stem = "01-pick-place-on-franka-sim-seed1";
    assert!(
        run.status.success(),
        "orl hil failed ({}):\n{stdout}\n{}\n{}\n{}",
        run.status,
        String::from_utf8_lossy(&run.stderr),
        log(&format!("{stem}.log")),
        log(&format!("{stem}-franka-sim.log")),
    );
    eprintln!(
        "orl hil hil/franka-sim.toml --backend franka-sim: {:.0} s\n{stdout}",
        start.elapsed().as_secs_f64()
    );
    assert!(stdout.contains("2 of 2 run(s) as expected"), "{stdout}");
    let plain = json(&out.join(format!("{stem}.json")));
    assert!(plain["failure"].is_null(), "{plain}");
    assert_eq!(plain["backend"], "franka-sim", "{plain}");
    let arm = &plain["arm"];
    assert!(arm["paired"].as_u64().is_some_and(|n| n > 10_000), "{arm}");
    let peak = arm["peak_tracking_error_rad"].as_f64().unwrap();
    assert!(peak > 0.0 && peak <= 0.02, "{arm}");
    // The executive spoke the FCI to franka-sim, and orl-sim followed it.
    let run_log = log(&format!("{stem}.log"));
    assert!(run_log.contains("followed states"), "{run_log}");
    assert!(
        log(&format!("{stem}-franka-sim.log")).contains("Control session ended"),
        "franka-sim ran no motion"
    );
    let killed =
        json(&out.join("02-pick-place-on-franka-sim-executive-killed-as-the-arm-moves-seed2.json"));
    assert_eq!(killed["failure"]["cause"], "process-died", "{killed}");
    assert_eq!(killed["failure"]["process"], "orl-executive", "{killed}");
    let own: Vec<String> = std::fs::read_dir("/var/run/netns")
        .into_iter()
        .flatten()
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("orl-hil-franka-"))
        .collect();
    assert!(own.is_empty(), "network namespaces left behind: {own:?}");
    for case in 1..=2 {
        for seed in [1, 2] {
            let left = wait_gone(
                &format!("{ns}-{case}-{seed}"),
                std::time::Duration::from_secs(5),
            );
            assert!(left.is_empty(), "case {case} left running: {left:?}");
        }
    }
}

/// `orl hil SUITE ARGS --out <dir>/out`, which must refuse its input (exit 2) without writing
/// the output folder; its stderr.
fn refused(dir: &Path, suite: &Path, args: &[&str]) -> String {
    let out = Command::new(stack_binaries().join("orl"))
        .current_dir(workspace_root())
        .arg("hil")
        .arg(suite)
        .args(args)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .expect("starting orl hil");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        !dir.join("out").exists(),
        "a refused suite wrote its folder: {stderr}"
    );
    stderr
}

#[test]
fn orl_hil_refuses_a_bad_suite_before_anything_starts() {
    let _lane = lane();
    let dir = orl_test_support::scratch(Path::new(env!("CARGO_TARGET_TMPDIR")), "orl_hil_bad");
    let case = "name = \"bad\"\n[[case]]\nname = \"a\"\nscenario = \"scenarios/pick-place.toml\"\n\
                seeds = [1]\n";
    let suite = dir.join("bad.toml");
    for (tail, says) in [
        (
            "faults = [\"camera-drop:2\"]\n",
            "case \"a\": faults: fault \"camera-drop:2\": the probability 2 must be in [0, 1)",
        ),
        ("speed = 1\n", "unknown field `speed`"),
        (
            "faults = [\"displace:mug,0.01,0\"]\n",
            "case \"a\": --fault displace:mug,0.01,0: the scenario pick-place has no object \"mug\"",
        ),
    ] {
        std::fs::write(&suite, format!("{case}{tail}")).unwrap();
        let stderr = refused(&dir, &suite, &[]);
        assert!(stderr.contains(says), "{says}: {stderr}");
        assert!(stderr.contains("bad.toml"), "{stderr}");
    }
    std::fs::write(&suite, case.replace("pick-place.toml", "none.toml")).unwrap();
    let stderr = refused(&dir, &suite, &[]);
    assert!(stderr.contains("case \"a\": scenario"), "{stderr}");
    // Hardware is never assumed: no address, no confirmation, no start.
    let smoke = workspace_root().join("hil/smoke.toml");
    let stderr = refused(&dir, &smoke, &["--backend", "hardware"]);
    assert!(stderr.contains("needs --robot-ip"), "{stderr}");
    let stderr = refused(
        &dir,
        &smoke,
        &["--backend", "hardware", "--robot-ip", "10.0.0.2"],
    );
    assert!(stderr.contains("give --confirm-robot-moves"), "{stderr}");
    // On hardware the simulated faults are refused, by case.
    std::fs::write(&suite, format!("{case}faults = [\"knock-grasp:1\"]\n")).unwrap();
    let hardware = [
        "--backend",
        "hardware",
        "--robot-ip",
        "10.0.0.2",
        "--confirm-robot-moves",
    ];
    let stderr = refused(&dir, &suite, &hardware);
    assert!(
        stderr.contains(
            "case \"a\": --fault knock-grasp:1: knocking a grasp exists in the simulation \
             backends only"
        ),
        "{stderr}"
    );
}
