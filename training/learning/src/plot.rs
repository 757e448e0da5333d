//! PNG plots of learning and loss curves (`orl-plot`: plotters' bitmap backend, one font,
//! encoded with `png`).

use std::path::Path;

use orl_plot::plotters::prelude::*;
use orl_plot::{COLORS, FONT, font_available};

use crate::TrainError;
use crate::run::EpisodeRecord;

const SIZE: (u32, u32) = (1200, 450);

/// Moving average over the last `window` values.
fn moving_average(v: &[f32], window: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(v.len());
    let mut sum = 0.0f64;
    for (i, &x) in v.iter().enumerate() {
        sum += x as f64;
        if i >= window {
            sum -= v[i - window] as f64;
        }
        out.push((sum / (i + 1).min(window) as f64) as f32);
    }
    out
}

fn plot_err(path: &Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn save_png(path: &Path, rgb: &[u8]) -> Result<(), TrainError> {
    orl_plot::save_png(path, SIZE, rgb).map_err(TrainError::from)
}

/// One panel: `series` of (label, points), drawn as lines.
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, orl_plot::plotters::coord::Shift>,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(&str, Vec<(f32, f32)>)],
    y_range: Option<(f32, f32)>,
    path: &Path,
) -> Result<(), TrainError>
where
    DB::ErrorType: 'static,
{
    let text = font_available();
    let pts = series.iter().flat_map(|(_, p)| p.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 - x0 < 1e-6 {
        x1 = x0 + 1.0;
    }
    if let Some((lo, hi)) = y_range {
        (y0, y1) = (lo, hi);
    }
    let pad = ((y1 - y0) * 0.05).max(1e-3);
    let mut builder = orl_plot::titled_chart(area, title);
    let mut chart = builder
        .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
        .map_err(|e| plot_err(path, e))?;
    let mut mesh = chart.configure_mesh();
    if text {
        mesh.x_desc(x_label).y_desc(y_label).label_style((FONT, 14));
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(|e| plot_err(path, e))?;
    for (i, (label, points)) in series.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let drawn = chart
            .draw_series(LineSeries::new(
                points.iter().copied(),
                color.stroke_width(2),
            ))
            .map_err(|e| plot_err(path, e))?;
        if text {
            drawn
                .label(*label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
    }
    if text && !series.is_empty() {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font((FONT, 14))
            .draw()
            .map_err(|e| plot_err(path, e))?;
    }
    Ok(())
}

/// Episode return (left) and success rate (right) against environment steps, one line per
/// run (e.g. SAC beside PPO), each a moving average over 20 episodes; written to `out`.
pub fn plot_return_curves(runs: &[(&str, &[EpisodeRecord])], out: &Path) -> Result<(), TrainError> {
    let mut rgb = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(out, e))?;
        let (left, right) = root.split_horizontally(SIZE.0 / 2);
        let smooth = |f: &dyn Fn(&EpisodeRecord) -> f32| -> Vec<(&str, Vec<(f32, f32)>)> {
            runs.iter()
                .map(|(label, curve)| {
                    let v: Vec<f32> = curve.iter().map(f).collect();
                    let avg = moving_average(&v, 20);
                    (
                        *label,
                        curve
                            .iter()
                            .zip(avg)
                            .map(|(r, y)| (r.steps as f32, y))
                            .collect(),
                    )
                })
                .collect()
        };
        let returns = smooth(&|r| r.episode_return);
        let success = smooth(&|r| if r.success { 1.0 } else { 0.0 });
        panel(
            &left,
            "Episode return",
            "environment steps",
            "return (mean of 20)",
            &returns,
            None,
            out,
        )?;
        panel(
            &right,
            "Success rate",
            "environment steps",
            "success (mean of 20)",
            &success,
            Some((0.0, 1.0)),
            out,
        )?;
        root.present().map_err(|e| plot_err(out, e))?;
    }
    save_png(out, &rgb)
}

/// Loss curves against epoch (e.g. training and validation BCE), written to `out`.
pub fn plot_loss_curves(
    title: &str,
    series: &[(&str, &[f32])],
    out: &Path,
) -> Result<(), TrainError> {
    let mut rgb = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(out, e))?;
        let lines: Vec<(&str, Vec<(f32, f32)>)> = series
            .iter()
            .map(|(l, v)| {
                (
                    *l,
                    v.iter()
                        .enumerate()
                        .map(|(i, &y)| ((i + 1) as f32, y))
                        .collect(),
                )
            })
            .collect();
        panel(&root, title, "epoch", "loss", &lines, None, out)?;
        root.present().map_err(|e| plot_err(out, e))?;
    }
    save_png(out, &rgb)
}

/// [`plot_return_curves`] of the runs' `curve.csv` files, e.g.
/// `plot_runs(&[("SAC", &sac_run), ("PPO", &ppo_run)], "retrieve.png")`; runs without a
/// curve yet are left out.
pub fn plot_runs(runs: &[(&str, &crate::RunDir)], out: &Path) -> Result<(), TrainError> {
    let files: Vec<_> = runs
        .iter()
        .map(|(label, run)| (*label, run.curve_csv()))
        .collect();
    plot_curve_files(&files, out)
}

/// [`plot_return_curves`] of learning-curve CSV files (`curve.csv`'s format), one line
/// per label; files that do not exist are left out.
pub fn plot_curve_files(files: &[(&str, impl AsRef<Path>)], out: &Path) -> Result<(), TrainError> {
    let mut curves = Vec::new();
    for (label, file) in files {
        let file = file.as_ref();
        if file.is_file() {
            curves.push((*label, crate::run::read_curve(file)?));
        }
    }
    let series: Vec<(&str, &[EpisodeRecord])> =
        curves.iter().map(|(l, c)| (*l, c.as_slice())).collect();
    plot_return_curves(&series, out)
}
