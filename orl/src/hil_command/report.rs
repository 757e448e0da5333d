//! What `orl hil` writes: `report.md` (every run's figures and verdict, the regressions
//! spelt out, the machine, date and command), `tracking.png` (each run's largest joint
//! tracking error over time) and `timing.png` (planning and execution time per run).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use orl_plot::plotters::prelude::*;
use orl_plot::{COLORS, FONT, PlotError, font_available, save_png, titled_chart};

use super::{Outcome, Suite, outcome_text, tally};
use crate::bench_command::report::{machine, today};

pub struct Context {
    pub command: String,
    pub wall_s: f64,
    pub interrupted: bool,
}

const SIZE: (u32, u32) = (1000, 450);

/// Writes the three files into `dir`; gives their paths.
pub fn write(
    dir: &Path,
    suite: &Suite,
    outcomes: &[Outcome],
    context: &Context,
) -> anyhow::Result<Vec<PathBuf>> {
    let md = dir.join("report.md");
    let tracking = dir.join("tracking.png");
    let timing = dir.join("timing.png");
    std::fs::write(&md, markdown(suite, outcomes, context))
        .with_context(|| format!("{}: cannot write", md.display()))?;
    tracking_plot(&tracking, outcomes)?;
    timing_plot(&timing, outcomes)?;
    Ok(vec![md, tracking, timing])
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.digits$}"))
}

pub fn markdown(suite: &Suite, outcomes: &[Outcome], context: &Context) -> String {
    let mut out = String::new();
    let regressed = outcomes
        .iter()
        .filter(|o| !o.regressions.is_empty())
        .count();
    let _ = writeln!(out, "# orl hil: {}\n", suite.name);
    if !suite.description.is_empty() {
        let _ = writeln!(out, "{}\n", suite.description.trim());
    }
    let _ = writeln!(
        out,
        "**{} of {} run(s) as expected, {regressed} regression(s)**{}. {}, {}; {:.0} s in \
         all.\n\nCommand: `{}`\n",
        outcomes.len() - regressed,
        outcomes.len(),
        if context.interrupted {
            " (interrupted: the suite did not run whole)"
        } else {
            ""
        },
        today(),
        machine(),
        context.wall_s,
        context.command
    );
    out.push_str(
        "| run | case | seed | faults | outcome | planning s | execution s | tracking peak mrad | \
         tracking rms mrad | speed / limit | ticks lost | verdict |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for (i, o) in outcomes.iter().enumerate() {
        let r = &o.report;
        let arm = r.arm.as_ref();
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            i + 1,
            o.case,
            o.seed,
            if o.faults.is_empty() {
                "-".to_owned()
            } else {
                o.faults.join(", ")
            },
            outcome_text(r).replace('|', "/"),
            opt(r.planning_time_s, 2),
            opt(r.execution_s, 1),
            opt(arm.map(|a| a.peak_tracking_error_rad * 1e3), 2),
            opt(arm.map(|a| a.rms_tracking_error_rad * 1e3), 2),
            opt(arm.map(|a| a.peak_speed_ratio), 2),
            r.ticks_lost.map_or("-".to_owned(), |t| t.to_string()),
            if o.regressions.is_empty() {
                "as expected"
            } else {
                "**regression**"
            }
        );
    }
    out.push('\n');
    out.push_str("| case | as expected |\n|---|---|\n");
    for (case, ok, all) in tally(outcomes) {
        let _ = writeln!(out, "| {case} | {ok} of {all} |");
    }
    if regressed > 0 {
        out.push_str("\n## Regressions\n\n");
        for o in outcomes.iter().filter(|o| !o.regressions.is_empty()) {
            let _ = writeln!(out, "- **{}**, seed {}:", o.case, o.seed);
            for r in &o.regressions {
                let _ = writeln!(out, "  - {}", r.replace('\n', " "));
            }
        }
    }
    let fired: Vec<_> = outcomes
        .iter()
        .flat_map(|o| o.report.faults.iter().map(move |f| (o, f)))
        .collect();
    if !fired.is_empty() {
        out.push_str("\n## Faults\n\n");
        for (o, f) in fired {
            let _ = writeln!(
                out,
                "- {} seed {}: `{}`{}: {}",
                o.case,
                o.seed,
                f.fault,
                f.fired_at_s
                    .map_or(String::new(), |t| format!(" at {t:.1} s")),
                f.detail
            );
        }
    }
    out.push_str(
        "\nTracking error: the largest |commanded - measured| position of any joint, each \
         measured state against the command it followed (the executive's mirrored \
         orl/joint_command and orl/robot_state). Speed / limit: the fastest joint against its \
         velocity limit. Planning: the planner's own time over every request of the run.\n",
    );
    out
}

/// The 95th percentile (nearest rank) of a run's 10 Hz tracking-error series, rad.
fn series_p95(o: &Outcome) -> Option<f64> {
    let mut v: Vec<f64> = o
        .report
        .arm
        .as_ref()?
        .tracking_series
        .iter()
        .map(|p| p[1])
        .collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let rank = ((0.95 * v.len() as f64).ceil() as usize).clamp(1, v.len());
    Some(v[rank - 1])
}

fn tracking_plot(path: &Path, outcomes: &[Outcome]) -> Result<(), PlotError> {
    let bars: Vec<[f64; 2]> = outcomes
        .iter()
        .map(|o| {
            [
                o.report
                    .arm
                    .as_ref()
                    .map_or(0.0, |a| a.peak_tracking_error_rad * 1e3),
                series_p95(o).map_or(0.0, |v| v * 1e3),
            ]
        })
        .collect();
    run_bars(
        path,
        "Joint tracking error per run",
        "largest joint error, mrad",
        ["peak", "p95 of 0.1 s steps"],
        &bars,
    )
}

fn timing_plot(path: &Path, outcomes: &[Outcome]) -> Result<(), PlotError> {
    let bars: Vec<[f64; 2]> = outcomes
        .iter()
        .map(|o| {
            [
                o.report.planning_time_s.unwrap_or(0.0),
                o.report.execution_s.unwrap_or(0.0),
            ]
        })
        .collect();
    run_bars(
        path,
        "Planning and execution time per run",
        "s",
        ["planning", "execution"],
        &bars,
    )
}

/// Two bars per run, the runs numbered as in report.md's table.
fn run_bars(
    path: &Path,
    title: &str,
    y_label: &str,
    names: [&str; 2],
    bars: &[[f64; 2]],
) -> Result<(), PlotError> {
    let top = bars
        .iter()
        .flat_map(|b| b.iter().copied())
        .fold(1e-3f64, f64::max)
        // Room above the tallest bar for the legend.
        * 1.3;
    let n = bars.len().max(1) as f64;
    let text = font_available();
    let mut rgb = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| PlotError::at(path, e))?;
        let mut builder = titled_chart(&root, title);
        let mut chart = builder
            .build_cartesian_2d(0.0..n, 0.0..top)
            .map_err(|e| PlotError::at(path, e))?;
        let count = bars.len();
        let x_label = move |x: &f64| {
            let i = x.floor() as usize;
            if (x - x.floor() - 0.5).abs() < 1e-6 && i < count {
                (i + 1).to_string()
            } else {
                String::new()
            }
        };
        let mut mesh = chart.configure_mesh();
        mesh.disable_x_mesh();
        if text {
            mesh.x_desc("run (report.md's numbering)")
                .y_desc(y_label)
                .label_style((FONT, 13))
                .x_labels(2 * count + 1)
                .x_label_formatter(&x_label);
        } else {
            mesh.x_labels(0).y_labels(0);
        }
        mesh.draw().map_err(|e| PlotError::at(path, e))?;
        for (k, name) in names.iter().enumerate() {
            let color = COLORS[k];
            let drawn = chart
                .draw_series(bars.iter().enumerate().map(|(i, b)| {
                    let x0 = i as f64 + 0.1 + k as f64 * 0.4;
                    Rectangle::new([(x0, 0.0), (x0 + 0.38, b[k])], color.filled())
                }))
                .map_err(|e| PlotError::at(path, e))?;
            if text {
                drawn.label(*name).legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled())
                });
            }
        }
        if text {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font((FONT, 13))
                .draw()
                .map_err(|e| PlotError::at(path, e))?;
        }
        root.present().map_err(|e| PlotError::at(path, e))?;
    }
    save_png(path, SIZE, &rgb)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run_command::outcome::{ArmFigures, FailureCause, RunFailure, RunReport};

    #[test]
    fn the_report_spells_out_every_run_and_regression_and_draws_both_plots() {
        let suite = Suite::parse(
            &format!(
                "name = \"t\"\n[[case]]\nname = \"plain\"\nscenario = \"{}\"\nseeds = [1, 2]\n",
                Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("../scenarios/pick-place.toml")
                    .display()
            ),
            Path::new("t.toml"),
        )
        .unwrap();
        let run = |seed: u64, failure: Option<RunFailure>| {
            let mut r = RunReport::new("pick-place", seed, "sim");
            r.failure = failure;
            r.planning_time_s = Some(1.5);
            r.execution_s = Some(40.0);
            r.arm = Some(ArmFigures {
                states: 40_000,
                paired: 39_000,
                peak_tracking_error_rad: 0.004,
                tracking_series: (0..400).map(|k| [k as f64 * 0.1, 0.002]).collect(),
                ..Default::default()
            });
            let regressions = suite.cases[0].expect.judge(&r);
            Outcome {
                case: "plain".into(),
                seed,
                faults: vec![],
                report: r,
                regressions,
            }
        };
        let outcomes = vec![
            run(1, None),
            run(
                2,
                Some(RunFailure::new(FailureCause::Grasp, "held nothing")),
            ),
        ];
        let dir = std::env::temp_dir().join(format!("orl-hil-report-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let context = Context {
            command: "orl hil t.toml".into(),
            wall_s: 100.0,
            interrupted: false,
        };
        let files = write(&dir, &suite, &outcomes, &context).unwrap();
        let md = std::fs::read_to_string(&files[0]).unwrap();
        assert!(
            md.contains("**1 of 2 run(s) as expected, 1 regression(s)**"),
            "{md}"
        );
        assert!(
            md.contains("| plain | 1 | - | goal met | 1.50 | 40.0 | 4.00 |"),
            "{md}"
        );
        assert!(md.contains("goal not met (grasp): held nothing"), "{md}");
        assert!(md.contains("| plain | 1 of 2 |"), "{md}");
        for png in &files[1..] {
            let bytes = std::fs::read(png).unwrap();
            assert!(bytes.starts_with(b"\x89PNG"), "{}", png.display());
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
