//! What every figure shares: the bundled font (registered once), the error, and the writer
//! that draws one picture into a PNG and the SVG beside it, both atomically.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

/// A figure could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("cannot write figure {path}: {message}")]
pub struct FigureError {
    pub path: String,
    pub message: String,
}

pub(crate) const FONT: &str = "sans-serif";

fn register_font() {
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
