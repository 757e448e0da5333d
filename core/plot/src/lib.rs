//! What every PNG figure of orl shares (learning curves, Θ's heatmap, the comparison of
//! `orl bench report`): [`plotters`] drawing into an RGB buffer, text in one registered
//! TrueType font, and the buffer written as PNG with `png`.
//!
//! Text needs a font: `ORL_PLOT_FONT` names one, else DejaVu Sans or Liberation Sans is
//! looked for in the usual system folders. Without any, [`font_available`] is false and a
//! figure is drawn without captions and tick labels rather than failing.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

pub use plotters;
use plotters::style::{FontStyle, RGBColor};

/// The family name the registered font is drawn with.
pub const FONT: &str = "sans-serif";

const CANDIDATES: [&str; 4] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
];

/// Series colours, in order (matplotlib's first four, which readers know).
pub const COLORS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
];

/// Registers a font once (`ORL_PLOT_FONT`, else a system one); true when text can be drawn.
pub fn font_available() -> bool {
    static AVAILABLE: OnceLock<bool> = OnceLock::new();
    *AVAILABLE.get_or_init(|| {
        let env = std::env::var("ORL_PLOT_FONT").ok();
        env.iter()
            .map(String::as_str)
            .chain(CANDIDATES)
            .filter_map(|p| std::fs::read(p).ok())
            .any(|bytes| {
                // The registry keeps &'static data: one font, leaked once per process.
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                plotters::style::register_font(FONT, FontStyle::Normal, bytes).is_ok()
            })
    })
}

/// A chart on `area` as every orl figure starts one: a 15 px margin and, when text can be
/// drawn, `title` above it and room for the axes' labels (40 px below, 60 px left).
pub fn titled_chart<'a, 'b, DB: plotters::prelude::DrawingBackend>(
    area: &'a plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
) -> plotters::prelude::ChartBuilder<'a, 'b, DB> {
    let mut builder = plotters::prelude::ChartBuilder::on(area);
    builder.margin(15);
    if font_available() {
        builder
            .caption(title, (FONT, 22))
            .x_label_area_size(40)
            .y_label_area_size(60);
    }
    builder
}

/// A figure that could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct PlotError {
    pub path: PathBuf,
    pub message: String,
}

impl PlotError {
    /// `e` while drawing or writing `path`.
    pub fn at(path: &Path, e: impl std::fmt::Display) -> Self {
        Self {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }
}

/// Writes `rgb` (8-bit RGB, row-major, `size` pixels) to `path` as PNG.
pub fn save_png(path: &Path, size: (u32, u32), rgb: &[u8]) -> Result<(), PlotError> {
    let file = std::fs::File::create(path).map_err(|e| PlotError::at(path, e))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), size.0, size.1);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header().map_err(|e| PlotError::at(path, e))?;
    w.write_image_data(rgb)
        .map_err(|e| PlotError::at(path, e))?;
    w.finish().map_err(|e| PlotError::at(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_buffer_is_written_as_a_png_of_its_size_and_a_bad_path_is_named() {
        let dir = std::env::temp_dir().join(format!("orl-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("grey.png");
        let rgb = vec![128u8; 4 * 3 * 3];
        save_png(&path, (4, 3), &rgb).unwrap();
        let decoder =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
        let reader = decoder.read_info().unwrap();
        let info = reader.info();
        assert_eq!((info.width, info.height), (4, 3));
        assert_eq!(info.color_type, png::ColorType::Rgb);
        let bad = dir.join("no-such-folder").join("x.png");
        let e = save_png(&bad, (4, 3), &rgb).unwrap_err();
        assert!(e.to_string().contains("no-such-folder"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
