//! What every figure shares: the bundled font (registered once), the error, and the writer
//! that draws one picture into a PNG and the SVG beside it, both atomically.

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

/// A figure could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("cannot write figure {path}: {message}")]
pub struct FigureError {
    pub path: String,
    pub message: String,
}

/// The family name the bundled font is registered under.
pub const FONT: &str = "sans-serif";

/// The bundled font under [`FONT`], registered once per process (plotters' text has no
/// system fonts): every picture the crate or the binary draws calls this first.
pub fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The bundled font is a valid TrueType file; if registration failed, text would be
        // missing from figures but nothing else would break.
        let _ = plotters::style::register_font(
            FONT,
            FontStyle::Normal,
            include_bytes!("../../../assets/fonts/DejaVuSans.ttf"),
        );
    });
}

pub(crate) type DrawResult<T> = Result<T, Box<dyn std::error::Error>>;

/// Draws with `draw` into `png` and into the `.svg` beside it, atomically.
pub(crate) fn render(
    png: &Path,
    size: (u32, u32),
    draw_png: impl Fn(&DrawingArea<BitMapBackend, Shift>) -> DrawResult<()>,
    draw_svg: impl Fn(&DrawingArea<SVGBackend, Shift>) -> DrawResult<()>,
) -> Result<(), FigureError> {
    register_font();
    let err = |p: &Path, e: &dyn std::fmt::Display| FigureError {
        path: p.display().to_string(),
        message: e.to_string(),
    };
    // PNG: drawn into a temporary .png in the same directory, then renamed.
    qavoid_sitl::contract::config::write_atomic_with(png, |tmp| -> DrawResult<()> {
        let root = BitMapBackend::new(tmp, size).into_drawing_area();
        draw_png(&root)?;
        root.present()?;
        Ok(())
    })
    .map_err(|e| err(png, &e))?;
    let svg_path = png.with_extension("svg");
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        draw_svg(&root).map_err(|e| err(&svg_path, &e))?;
        root.present().map_err(|e| err(&svg_path, &e))?;
    }
    qavoid_sitl::contract::config::write_atomic(&svg_path, svg.as_bytes())
        .map_err(|e| err(&svg_path, &e))
}

/// A chart over plain metres/episodes/seconds (`f64` on both axes).
pub(crate) type Chart<'c, DB> = ChartContext<'c, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The series legend every figure draws: the font, a white box with a black border, at `pos`.
pub(crate) fn series_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    c: &mut ChartContext<'a, DB, CT>,
    pos: SeriesLabelPosition,
) -> DrawResult<()>
where
    DB::ErrorType: 'static,
{
    c.configure_series_labels()
        .position(pos)
        .label_font((FONT, 14))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

/// A line swatch for a legend entry: 20 pixels of `style`.
pub(crate) fn line_swatch<S: Into<ShapeStyle> + Copy>(
    style: S,
) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style)
}

/// A chart of a value per episode on `area`: episodes `0..n` across, `y` up, the mesh
/// labelled as whole numbers (`desc_size`: the axis descriptions' font size).
pub(crate) fn episode_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    n: f64,
    y: std::ops::Range<f64>,
    y_desc: &str,
    desc_size: u32,
) -> DrawResult<Chart<'a, DB>>
where
    DB::ErrorType: 'static,
{
    let mut c = ChartBuilder::on(area)
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..n, y)?;
    c.configure_mesh()
        .x_desc("episode")
        .y_desc(y_desc)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style((FONT, 14))
        .axis_desc_style((FONT, desc_size))
        .draw()?;
    Ok(c)
}

/// The start of every figure: `root` filled white and titled `title` in the figures' font at
/// `size` points; the area below the title.
pub(crate) fn titled<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    size: u32,
) -> DrawResult<DrawingArea<DB, Shift>>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    Ok(root.titled(title, (FONT, size).into_font())?)
}

/// The frame of a one-panel line chart (the cruise speeds, the survival curves): 14 pixels of
/// margin, 40 below for the x labels, 60 left for the y labels. Build its axes on it.
pub(crate) fn line_chart<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
) -> ChartBuilder<'a, 'b, DB> {
    let mut b = ChartBuilder::on(area);
    b.margin(14).x_label_area_size(40).y_label_area_size(60);
    b
}

/// One colour per series (a line, a trajectory), cycled: the same eight in every figure, so a
/// reader who learnt "blue is the first table" on one picture reads the next the same way.
pub(crate) fn series_colour(i: usize) -> RGBColor {
    const PALETTE: [RGBColor; 8] = [
        RGBColor(0, 90, 200),
        RGBColor(220, 60, 20),
        RGBColor(0, 150, 60),
        RGBColor(140, 60, 170),
        RGBColor(200, 150, 0),
        RGBColor(0, 170, 190),
        RGBColor(120, 120, 120),
        RGBColor(0, 0, 0),
    ];
    PALETTE[i % PALETTE.len()]
}
