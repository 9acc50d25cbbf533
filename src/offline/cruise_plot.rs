//! The cruise figure (issue 19): ground speed against the path flown, one line per flight,
//! so a reader sees where a flight cruised, slowed and braked. PNG and SVG. Offline only.

use std::path::Path;

use plotters::prelude::*;

use crate::offline::figures::draw::{
    line_chart, line_swatch, render, series_colour, series_legend, titled, FigureError, FONT,
};

/// Draws `series` (`label`, `(path_m, speed_mps)` points) into `png` and the `.svg` beside it.
pub fn speed_along_path(
    png: &Path,
    title: &str,
    series: &[(String, Vec<(f64, f64)>)],
) -> Result<(), FigureError> {
    let max_path_m = series
        .iter()
        .flat_map(|(_, p)| p.iter().map(|q| q.0))
        .fold(1.0, f64::max);
    let max_speed = series
        .iter()
        .flat_map(|(_, p)| p.iter().map(|q| q.1))
        .fold(1.0, f64::max)
        * 1.15;
    macro_rules! draw {
        ($root:expr) => {{
            let root = titled($root, title, 20)?;
            let mut c = line_chart(&root).build_cartesian_2d(0f64..max_path_m, 0f64..max_speed)?;
            c.configure_mesh()
                .x_desc("path flown (m)")
                .y_desc("ground speed (m/s)")
                .label_style((FONT, 14))
                .axis_desc_style((FONT, 16))
                .draw()?;
            for (i, (label, points)) in series.iter().enumerate() {
                let col = series_colour(i);
                c.draw_series(LineSeries::new(points.iter().copied(), col.stroke_width(2)))?
                    .label(label.as_str())
                    .legend(line_swatch(col.stroke_width(3)));
            }
            series_legend(&mut c, SeriesLabelPosition::LowerRight)
        }};
    }
    render(png, (1100, 600), |r| draw!(r), |r| draw!(r))
}
