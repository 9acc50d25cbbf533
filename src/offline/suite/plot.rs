//! The survival-curve picture of a suite: for each series (a table, a baseline), the share of
//! flights still successful against decisions flown, log-scaled decisions. PNG and SVG.

use std::path::Path;

use plotters::prelude::*;

use crate::offline::figures::draw::{
    line_chart, line_swatch, render, series_colour, series_legend, titled, FigureError, FONT,
};

/// One curve: its label and the share still successful after decisions `1..=n`.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    pub label: String,
    pub survival: Vec<f64>,
}

/// Draws `curves` into `png` (and the `.svg` beside it).
pub fn survival_curves(png: &Path, curves: &[Curve], title: &str) -> Result<(), FigureError> {
    let n = curves
        .iter()
        .map(|c| c.survival.len())
        .max()
        .unwrap_or(1)
        .max(2) as f64;
    macro_rules! draw {
        ($root:expr) => {{
            let root = titled($root, title, 20)?;
            let mut c = line_chart(&root).build_cartesian_2d((1f64..n).log_scale(), 0f64..100.0)?;
            c.configure_mesh()
                .x_desc("decisions flown")
                .y_desc("flights still successful (%)")
                .x_label_formatter(&|x| format!("{x:.0}"))
                .y_label_formatter(&|y| format!("{y:.0}"))
                .label_style((FONT, 14))
                .axis_desc_style((FONT, 16))
                .draw()?;
            for (i, curve) in curves.iter().enumerate() {
                let col = series_colour(i);
                c.draw_series(LineSeries::new(
                    curve
                        .survival
                        .iter()
                        .enumerate()
                        .map(|(k, s)| ((k + 1) as f64, 100.0 * s)),
                    col.stroke_width(3),
                ))?
                .label(curve.label.as_str())
                .legend(line_swatch(col.stroke_width(3)));
            }
            series_legend(&mut c, SeriesLabelPosition::LowerLeft)
        }};
    }
    render(png, (1100, 700), |r| draw!(r), |r| draw!(r))
}
