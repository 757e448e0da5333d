//! `orl bench` through every process on several seeds of pick-place, as CI runs it: each seed
//! an `orl run` of its own that reaches the goal, its report and log written, the tally in
//! summary.json with orl-sim's lost ticks and runs.csv, a second call that runs nothing
//! again, and `orl bench report` drawing the comparison from the folder; and `orl bench
//! compare` in quick mode on edge-push with every method, whose ORL and HB runs are also
//! issue 16's and issue 18's acceptance runs of EdgePush carried out by the stack.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use crate::support::{json, lane, namespace, stack_binaries, wait_gone, workspace_root};

/// First seed and count: 2, 3 and 4, three the stack once failed on (no estimate after the
/// motion, twice; a grasp that held nothing).
const SEEDS: (u64, u64) = (2, 3);

fn bench(out: &Path, ns: &str) -> std::process::Output {
    Command::new(stack_binaries().join("orl"))
        .current_dir(workspace_root())
        .args(["bench", "scenarios/pick-place.toml", "--namespace", ns])
        .args(["--first-seed", &SEEDS.0.to_string()])
        .args(["--seeds", &SEEDS.1.to_string()])
        .arg("--out")
        .arg(out)
        .output()
        .expect("starting orl bench")
}

/// Edge-push's seed of the comparison: one HB plans (2 pushes) and whose pushes leave the
/// plate where HB assumed it closely enough for the planned pick.
const EDGE_PUSH_SEED: &str = "3";

/// `orl bench compare` on edge-push with every method, quick, on [`EDGE_PUSH_SEED`] at 10 s
/// per request.
fn compare(out: &Path, md: &Path, ns: Option<&str>) -> std::process::Output {
    let mut command = Command::new(stack_binaries().join("orl"));
    command
        .current_dir(workspace_root())
        .args(["bench", "compare", "--quick", "--problem", "edge-push"])
        .args([
            "--first-seed",
            EDGE_PUSH_SEED,
            "--seeds",
            "1",
            "--time-limit",
            "10",
        ])
        .arg("--root")
        .arg(out)
        .arg("--out")
        .arg(md);
    if let Some(ns) = ns {
        command.args(["--namespace", ns]);
    }
    command.output().expect("starting orl bench compare")
}

/// The last `n` lines of the log at `path` under a heading, for a failure's message.
fn log_tail(path: &Path, n: usize, heading: &str) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let tail: Vec<&str> = text.lines().rev().take(n).collect();
    format!(
        "--- {heading}, last lines:\n{}\n",
        tail.into_iter().rev().collect::<Vec<_>>().join("\n")
    )
}

/// The report's three figures are PNG files in `dir`.
fn assert_figures(dir: &Path) {
    for png in [
        "planning_time.png",
        "planning_success.png",
        "execution_success.png",
    ] {
        let bytes = std::fs::read(dir.join(png)).expect(png);
        assert_eq!(&bytes[1..4], b"PNG", "{png}");
    }
}

#[test]
fn orl_bench_runs_each_seed_through_every_process_and_tallies_them() {
    let _lane = lane();
    let out = orl_test_support::scratch(Path::new(env!("CARGO_TARGET_TMPDIR")), "orl_bench");
    let ns = namespace("orl_bench");
    let start = Instant::now();
    let first = bench(&out, &ns);
    let stdout = String::from_utf8_lossy(&first.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&first.stderr).into_owned();
    let logs: String = (SEEDS.0..SEEDS.0 + SEEDS.1)
        .map(|s| log_tail(&out.join(format!("seed-{s}.log")), 40, &format!("seed {s}")))
        .collect();
    assert!(
        first.status.success(),
        "orl bench failed ({}):\n{stdout}\n{stderr}\n{logs}",
        first.status
    );
    eprintln!(
        "orl bench, {} seeds: {:.0} s\n{stdout}",
        SEEDS.1,
        start.elapsed().as_secs_f64()
    );
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["runs"], SEEDS.1, "{summary}");
    assert_eq!(summary["successes"], SEEDS.1, "{summary}\n{logs}");
    assert!(summary["ticks_lost"]["max"].is_number(), "{summary}");
    assert_eq!(summary["method"], "orl", "{summary}");
    assert_eq!(summary["plans_found"], SEEDS.1, "{summary}");
    assert!(summary["first_plan_s"]["p95"].is_number(), "{summary}");
    // runs.csv: a header and a row per seed, each with its plan found and the goal reached.
    let csv = std::fs::read_to_string(out.join("runs.csv")).expect("runs.csv");
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len() as u64, SEEDS.1 + 1, "{csv}");
    for (row, seed) in rows[1..].iter().zip(SEEDS.0..) {
        assert!(
            row.starts_with(&format!("pick-place,orl,{seed},true,true,,")),
            "{csv}"
        );
    }
    for seed in SEEDS.0..SEEDS.0 + SEEDS.1 {
        let report = json(&out.join(format!("seed-{seed}.json")));
        assert_eq!(report["seed"], seed);
        assert!(report["failure"].is_null(), "{report}");
        assert_eq!(report["goal"][0]["satisfied"], true, "{report}");
        assert!(
            report["planning_time_s"].as_f64().is_some_and(|t| t > 0.0),
            "{report}"
        );
        // The first plan's time by where it went, and what it predicts: no skill, so 1.
        let split = &report["first_plan_split"];
        assert!(
            split["search_s"].as_f64().is_some_and(|t| t > 0.0),
            "{report}"
        );
        assert!(
            split["streams_s"].as_f64().is_some_and(|t| t > 0.0),
            "{report}"
        );
        assert_eq!(split["skill_streams_s"], 0.0, "{report}");
        assert_eq!(report["predicted_success"], 1.0, "{report}");
        assert_eq!(report["time_limit_s"], 150.0, "{report}");
    }
    assert!(
        stdout.contains(&format!("{} of {} runs reached the goal", SEEDS.1, SEEDS.1)),
        "{stdout}"
    );
    // Run again: every seed has its report, so nothing runs and the tally is the same.
    let again = bench(&out, &ns);
    let stdout = String::from_utf8_lossy(&again.stdout);
    assert!(again.status.success(), "{stdout}");
    assert!(stdout.contains("0 seed(s) run now"), "{stdout}");
    assert_eq!(json(&out.join("summary.json")), summary);
    // The comparison drawn from the folder: the tables and the three figures.
    let md = out.join("comparison.md");
    let report = Command::new(stack_binaries().join("orl"))
        .current_dir(workspace_root())
        .args(["bench", "report"])
        .arg(&out)
        .arg("--out")
        .arg(&md)
        .output()
        .expect("starting orl bench report");
    assert!(
        report.status.success(),
        "{}",
        String::from_utf8_lossy(&report.stderr)
    );
    let text = std::fs::read_to_string(&md).expect("comparison.md");
    assert!(
        text.contains(&format!("| pick-place | 1.00 ({0}/{0}) |", SEEDS.1)),
        "{text}"
    );
    assert_figures(&out.join("comparison"));
    // Every process of every run stopped with it.
    for seed in SEEDS.0..SEEDS.0 + SEEDS.1 {
        let left = wait_gone(
            &format!("{ns}-seed{seed}"),
            std::time::Duration::from_secs(5),
        );
        assert!(left.is_empty(), "seed {seed} left running: {left:?}");
    }
}

/// `orl bench compare` in quick mode on one problem, as CI runs it so that the command cannot
/// rot: edge-push with every method on one seed, each an `orl bench` into its own folder, and
/// the report drawn from them with the limits it ran under. Its runs are whole runs through
/// every process, so two of them are checked as the acceptance of EdgePush in the stack:
/// ORL plans from perception, hands over to the skill, carries out its pushes closed loop
/// (each from a fresh estimate), refines the pick and place from what is seen after it and
/// reaches the goal; HB (issue 18) plans pushes toward the plate's nearest side with their
/// effects assumed, and the stack carries each planned push out once and the rest of its plan
/// as planned, with no policy and no look in between. In both the arm stays inside its limits
/// (the report's figures from the executive's mirrored states) and trips no reflex.
#[test]
fn orl_bench_compare_runs_every_method_on_a_problem_and_reports_them() {
    let _lane = lane();
    assert!(
        orl_test_support::onnxruntime(),
        "the planner opens the skill's bundle through ONNX Runtime"
    );
    let out = orl_test_support::scratch(Path::new(env!("CARGO_TARGET_TMPDIR")), "orl_compare");
    let ns = namespace("orl_compare");
    let md = out.join("comparison.md");
    let seed = EDGE_PUSH_SEED;
    let run_log = |m: &str| {
        out.join(format!("edge-push-{m}"))
            .join(format!("seed-{seed}.log"))
    };
    let run_report = |m: &str| {
        out.join(format!("edge-push-{m}"))
            .join(format!("seed-{seed}.json"))
    };
    let start = Instant::now();
    let run = compare(&out, &md, Some(&ns));
    let stdout = String::from_utf8_lossy(&run.stdout).into_owned();
    let logs: String = ["orl", "hb", "sb", "srl"]
        .iter()
        .map(|m| log_tail(&run_log(m), 30, m))
        .collect();
    assert!(
        run.status.success(),
        "orl bench compare failed ({}):\n{stdout}\n{}\n{logs}",
        run.status,
        String::from_utf8_lossy(&run.stderr)
    );
    eprintln!(
        "orl bench compare, edge-push, 4 methods, seed {seed}: {:.0} s",
        start.elapsed().as_secs_f64()
    );
    for m in ["orl", "hb", "sb", "srl"] {
        let summary = json(&out.join(format!("edge-push-{m}")).join("summary.json"));
        assert_eq!(summary["method"], m, "{summary}");
        assert_eq!(summary["runs"], 1, "{summary}");
        let report = json(&run_report(m));
        assert_eq!(report["time_limit_s"], 10.0, "{report}");
    }
    // EdgePush by ORL, through the stack.
    let orl = json(&out.join("edge-push-orl").join("summary.json"));
    assert_eq!(orl["successes"], 1, "{orl}\n{logs}");
    let log = std::fs::read_to_string(run_log("orl")).unwrap();
    assert!(log.contains("then the skill edgepush"), "{log}");
    assert!(log.contains("reached its effect"), "{log}");
    assert!(log.contains("goal (on plate high_table): reached"), "{log}");
    let r = json(&run_report("orl"));
    let steps = r["skill_steps"].as_u64().unwrap();
    assert!((1..=20).contains(&steps), "{r}");
    assert_eq!(r["refinements"].as_u64(), Some(1), "{r}");
    assert_clean_arm(&r);
    // EdgePush by HB: one step per planned push, each taken as done after it.
    let log = std::fs::read_to_string(run_log("hb")).unwrap();
    let r = json(&run_report("hb"));
    assert!(r["failure"].is_null(), "{r}\n{log}");
    assert!(
        log.contains("hb does not observe a skill's effect"),
        "{log}"
    );
    assert!(log.contains("goal (on plate high_table): reached"), "{log}");
    assert!(log.matches("then the skill edgepush").count() >= 2, "{log}");
    assert_eq!(r["skill_steps"].as_u64(), Some(2), "{r}");
    assert_eq!(r["grasp_replans"].as_u64(), Some(0), "{r}");
    assert_clean_arm(&r);

    let text = std::fs::read_to_string(&md).expect("comparison.md");
    for m in ["ORL", "HB", "SB", "SRL"] {
        assert!(
            text.contains(&format!("| edge-push | {m} | 1 | {seed}-{seed} | 10 |")),
            "{text}"
        );
    }
    assert!(
        text.contains("1 seed(s) per problem and method, 10 s per request"),
        "{text}"
    );
    assert!(text.contains("orl bench compare --quick"), "{text}");
    assert_figures(&out.join("comparison"));
    // Run again: every seed has its report, so nothing runs.
    let again = compare(&out, &md, None);
    let stdout = String::from_utf8_lossy(&again.stdout);
    assert!(again.status.success(), "{stdout}");
    assert_eq!(stdout.matches("0 seed(s) run now").count(), 4, "{stdout}");
    for m in ["orl", "hb", "sb", "srl"] {
        let left = wait_gone(
            &format!("{ns}-edge-push-{m}-seed{seed}"),
            std::time::Duration::from_secs(5),
        );
        assert!(left.is_empty(), "{m} left running: {left:?}");
    }
}

/// What a run that reached its goal must show of the arm, from its report: measured
/// throughout, no reflex, every joint inside its range and velocity limit.
fn assert_clean_arm(r: &serde_json::Value) {
    let arm = &r["arm"];
    assert!(arm["states"].as_u64().is_some_and(|n| n > 1000), "{arm}");
    assert!(r["reflex"].is_null(), "{r}");
    assert!(arm["position_violation"].is_null(), "{arm}");
    assert!(
        arm["peak_speed_ratio"].as_f64().is_some_and(|v| v <= 1.0),
        "{arm}"
    );
}
