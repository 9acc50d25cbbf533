//! The cruise figure (issue 19): ground speed against the path flown, one line per flight,
//! so a reader sees where a flight cruised, slowed and braked. PNG and SVG. Offline only.

use std::path::Path;

use plotters::prelude::*;

use crate::offline::figures::{render, FigureError, FONT};

const COLOURS: [RGBColor; 5] = [
    RGBColor(0, 90, 200),
    RGBColor(220, 60, 20),
    RGBColor(0, 150, 60),
    RGBColor(140, 60, 170),
    RGBColor(200, 150, 0),
];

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
            let root = $root;
            root.fill(&WHITE)?;
            let root = root.titled(title, (FONT, 20).into_font())?;
            let mut c = ChartBuilder::on(&root)
                .margin(14)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(0f64..max_path_m, 0f64..max_speed)?;
            c.configure_mesh()
                .x_desc("path flown (m)")
                .y_desc("ground speed (m/s)")
                .label_style((FONT, 14))
                .axis_desc_style((FONT, 16))
                .draw()?;
            for (i, (label, points)) in series.iter().enumerate() {
                let col = COLOURS[i % COLOURS.len()];
                c.draw_series(LineSeries::new(points.iter().copied(), col.stroke_width(2)))?
                    .label(label.as_str())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(3))
                    });
            }
            c.configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .label_font((FONT, 14))
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()?;
            Ok(())
        }};
    }
    render(png, (1100, 600), |r| draw!(r), |r| draw!(r))
}
