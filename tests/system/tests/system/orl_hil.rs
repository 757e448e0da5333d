//! `orl hil hil/smoke.toml`, as CI runs it: the shipped smoke suite through every process on
//! the simulation backend, each run judged by the suite's expectations (goal or the failure
//! expected, time bounds, tracking error and speed bounds, no reflex), the faults of each
//! case carried out (orl-camera's drops, delay and noise; the executive killed as the arm
//! moves), and the report with its two plots. A suite that does not parse starts nothing.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use crate::support::{exclusive, namespace, stack_binaries, wait_gone, workspace_root};

fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}\n{text}", path.display()))
}

#[test]
fn orl_hil_smoke_suite_meets_its_expectations_and_reports_them() {
    let _one_at_a_time = exclusive();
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

#[test]
fn orl_hil_refuses_a_bad_suite_before_anything_starts() {
    let _one_at_a_time = exclusive();
    let dir = orl_test_support::scratch(Path::new(env!("CARGO_TARGET_TMPDIR")), "orl_hil_bad");
    let orl = stack_binaries().join("orl");
    for (text, says) in [
        (
            "name = \"bad\"\n[[case]]\nname = \"a\"\nscenario = \"scenarios/pick-place.toml\"\n\
             seeds = [1]\nfaults = [\"camera-drop:2\"]\n",
            "case \"a\": faults: fault \"camera-drop:2\": the probability 2 must be in [0, 1)",
        ),
        (
            "name = \"bad\"\n[[case]]\nname = \"a\"\nscenario = \"scenarios/pick-place.toml\"\n\
             seeds = [1]\nspeed = 1\n",
            "unknown field `speed`",
        ),
        (
            "name = \"bad\"\n[[case]]\nname = \"a\"\nscenario = \"scenarios/none.toml\"\n\
             seeds = [1]\n",
            "case \"a\": scenario",
        ),
    ] {
        let suite = dir.join("bad.toml");
        std::fs::write(&suite, text).unwrap();
        let out = Command::new(&orl)
            .current_dir(workspace_root())
            .arg("hil")
            .arg(&suite)
            .arg("--out")
            .arg(dir.join("out"))
            .output()
            .expect("starting orl hil");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{says}: {stderr}");
        assert!(stderr.contains(says), "{says}: {stderr}");
        assert!(stderr.contains("bad.toml"), "{stderr}");
        assert!(
            !dir.join("out").exists(),
            "{says}: the suite wrote before its check"
        );
    }
    // Hardware is never assumed: no address, no confirmation, no start.
    for (args, says) in [
        (&["--backend", "hardware"][..], "needs --robot-ip"),
        (
            &["--backend", "hardware", "--robot-ip", "10.0.0.2"][..],
            "give --confirm-robot-moves",
        ),
    ] {
        let out = Command::new(&orl)
            .current_dir(workspace_root())
            .args(["hil", "hil/smoke.toml"])
            .args(args)
            .arg("--out")
            .arg(dir.join("out"))
            .output()
            .expect("starting orl hil");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{says}: {stderr}");
        assert!(stderr.contains(says), "{says}: {stderr}");
    }
    // The smoke suite's faults exist on hardware too: refused only the simulated ones.
    let sim_only = dir.join("sim-only.toml");
    std::fs::write(
        &sim_only,
        "name = \"s\"\n[[case]]\nname = \"k\"\nscenario = \"scenarios/pick-place.toml\"\n\
         seeds = [1]\nfaults = [\"knock-grasp:1\"]\n",
    )
    .unwrap();
    let out = Command::new(&orl)
        .current_dir(workspace_root())
        .arg("hil")
        .arg(&sim_only)
        .args([
            "--backend",
            "hardware",
            "--robot-ip",
            "10.0.0.2",
            "--confirm-robot-moves",
        ])
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .expect("starting orl hil");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("case \"k\": --fault knock-grasp:1: knocking a grasp exists in the simulation backend only"),
        "{stderr}"
    );
    assert!(
        !dir.join("out").exists(),
        "a refused suite wrote its folder"
    );
}
