//! Fig. 8: training curves (episode reward and steps) for one seed or several.

use std::path::Path;

use plotters::prelude::*;

use super::draw::{render, FigureError, FONT};
use crate::offline::record::EpisodeLog;

/// Trailing moving average over `w` values.
pub fn moving_average(xs: &[f64], w: usize) -> Vec<f64> {
    let w = w.max(1);
    let mut out = Vec::with_capacity(xs.len());
    let mut sum = 0.0;
    for i in 0..xs.len() {
        sum += xs[i];
        if i >= w {
            sum -= xs[i - w];
        }
        out.push(sum / (i + 1).min(w) as f64);
    }
    out
}

const MA_WINDOW: usize = 20;

/// Fig. 8: episode reward (top) and steps per episode (bottom), each with a 20-episode moving
/// average; episodes that ended in a collision are marked on the steps panel.
pub fn training_curves(png: &Path, log: &[EpisodeLog], title: &str) -> Result<(), FigureError> {
    let rewards: Vec<f64> = log.iter().map(|e| e.reward).collect();
    let steps: Vec<f64> = log.iter().map(|e| e.steps as f64).collect();
    let ra = moving_average(&rewards, MA_WINDOW);
    let sa = moving_average(&steps, MA_WINDOW);
    let n = log.len().max(1) as f64;
    let rmin = rewards.iter().copied().fold(0.0, f64::min);
    let rmax = rewards.iter().copied().fold(1.0, f64::max);
    let smax = steps.iter().copied().fold(1.0, f64::max);
    macro_rules! draw {
        ($root:expr) => {{
            let root = $root;
            root.fill(&WHITE)?;
            let root = root.titled(
                &format!("Fig. 8 - training: {title}"),
                (FONT, 22).into_font(),
            )?;
            let (top, bottom) = root.split_vertically((50).percent());
            let mut c = ChartBuilder::on(&top)
                .margin(12)
                .x_label_area_size(36)
                .y_label_area_size(60)
                .build_cartesian_2d(0f64..n, (rmin - 2.0)..(rmax + 1.0))?;
            c.configure_mesh()
                .x_desc("episode")
                .x_label_formatter(&|x| format!("{x:.0}"))
                .y_label_formatter(&|y| format!("{y:.0}"))
                .y_desc("episode reward")
                .label_style((FONT, 14))
                .axis_desc_style((FONT, 16))
                .draw()?;
            c.draw_series(LineSeries::new(
                rewards.iter().enumerate().map(|(i, r)| (i as f64, *r)),
                RGBColor(150, 180, 230).stroke_width(1),
            ))?
            .label("episode reward")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(150, 180, 230)));
            c.draw_series(LineSeries::new(
                ra.iter().enumerate().map(|(i, r)| (i as f64, *r)),
                BLUE.stroke_width(3),
            ))?
            .label(format!("moving average ({MA_WINDOW})"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(3)));
            c.configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .label_font((FONT, 14))
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()?;
            let mut c = ChartBuilder::on(&bottom)
                .margin(12)
                .x_label_area_size(36)
                .y_label_area_size(60)
                .build_cartesian_2d(0f64..n, 0f64..(smax + 1.0))?;
            c.configure_mesh()
                .x_desc("episode")
                .x_label_formatter(&|x| format!("{x:.0}"))
                .y_label_formatter(&|y| format!("{y:.0}"))
                .y_desc("steps per episode")
                .label_style((FONT, 14))
                .axis_desc_style((FONT, 16))
                .draw()?;
            c.draw_series(LineSeries::new(
                steps.iter().enumerate().map(|(i, r)| (i as f64, *r)),
                RGBColor(150, 210, 150).stroke_width(1),
            ))?
            .label("steps")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(150, 210, 150)));
            c.draw_series(LineSeries::new(
                sa.iter().enumerate().map(|(i, r)| (i as f64, *r)),
                RGBColor(0, 120, 0).stroke_width(3),
            ))?
            .label(format!("moving average ({MA_WINDOW})"))
            .legend(|(x, y)| {
                PathElement::new(
                    vec![(x, y), (x + 20, y)],
                    RGBColor(0, 120, 0).stroke_width(3),
                )
            });
            c.draw_series(
                log.iter()
                    .filter(|e| e.collided || e.contact)
                    .map(|e| Cross::new((e.episode as f64, e.steps as f64), 3, RED)),
            )?
            .label("ended in a collision")
            .legend(|(x, y)| Cross::new((x + 10, y), 3, RED));
            c.configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .label_font((FONT, 14))
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()?;
            Ok(())
        }};
    }
    render(png, (1200, 800), |r| draw!(r), |r| draw!(r))
}

/// Fig. 8 over several seeds: each seed's 20-episode moving average of the episode reward (top)
/// and of the steps (bottom), thin, and their mean over seeds, bold.
pub fn seeds_curves(
    png: &Path,
    logs: &[(u64, Vec<EpisodeLog>)],
    title: &str,
) -> Result<(), FigureError> {
    let ma: Vec<(u64, Vec<f64>, Vec<f64>)> = logs
        .iter()
        .map(|(seed, l)| {
            let r: Vec<f64> = l.iter().map(|e| e.reward).collect();
            let s: Vec<f64> = l.iter().map(|e| e.steps as f64).collect();
            (
                *seed,
                moving_average(&r, MA_WINDOW),
                moving_average(&s, MA_WINDOW),
            )
        })
        .collect();
    let n = ma.iter().map(|m| m.1.len()).max().unwrap_or(1).max(1);
    // Mean over the seeds that have episode k (all do unless one was interrupted).
    let mean = |k: usize, steps: bool| {
        let v: Vec<f64> = ma
            .iter()
            .filter_map(|m| if steps { &m.2 } else { &m.1 }.get(k).copied())
            .collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let mean_r: Vec<f64> = (0..n).map(|k| mean(k, false)).collect();
    let mean_s: Vec<f64> = (0..n).map(|k| mean(k, true)).collect();
    let smax = ma
        .iter()
        .flat_map(|m| m.2.iter().copied())
        .fold(1.0, f64::max);
    macro_rules! draw {
        ($root:expr) => {{
            let root = $root;
            root.fill(&WHITE)?;
            let root = root.titled(
                &format!("Fig. 8 over seeds - training: {title}"),
                (FONT, 22).into_font(),
            )?;
            let (top, bottom) = root.split_vertically((50).percent());
            for (area, series, mean, ylo, yhi, ydesc, col) in [
                (
                    &top,
                    1usize,
                    &mean_r,
                    -101.0,
                    5.0,
                    "episode reward (moving average 20)",
                    BLUE,
                ),
                (
                    &bottom,
                    2usize,
                    &mean_s,
                    0.0,
                    smax + 1.0,
                    "steps per episode (moving average 20)",
                    RGBColor(0, 120, 0),
                ),
            ] {
                let mut c = ChartBuilder::on(area)
                    .margin(12)
                    .x_label_area_size(36)
                    .y_label_area_size(60)
                    .build_cartesian_2d(0f64..n as f64, ylo..yhi)?;
                c.configure_mesh()
                    .x_desc("episode")
                    .y_desc(ydesc)
                    .x_label_formatter(&|x| format!("{x:.0}"))
                    .y_label_formatter(&|y| format!("{y:.0}"))
                    .label_style((FONT, 14))
                    .axis_desc_style((FONT, 15))
                    .draw()?;
                for m in &ma {
                    let v = if series == 1 { &m.1 } else { &m.2 };
                    c.draw_series(LineSeries::new(
                        v.iter().enumerate().map(|(i, y)| (i as f64, *y)),
                        col.mix(0.25).stroke_width(1),
                    ))?;
                }
                c.draw_series(LineSeries::new(
                    mean.iter().enumerate().map(|(i, y)| (i as f64, *y)),
                    col.stroke_width(3),
                ))?
                .label(format!("mean of {} seeds", ma.len()))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(3))
                });
                c.draw_series(std::iter::once(PathElement::new(
                    vec![(0.0, ylo), (0.0, ylo)],
                    col.mix(0.25),
                )))?
                .label("one seed")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.mix(0.25)));
                c.configure_series_labels()
                    .position(SeriesLabelPosition::LowerRight)
                    .label_font((FONT, 14))
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .draw()?;
            }
            Ok(())
        }};
    }
    render(png, (1200, 800), |r| draw!(r), |r| draw!(r))
}

/// A diverging colour for a Q value: red for negative (scaled by `neg`), green for positive

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moving_average_is_trailing() {
        assert_eq!(
            moving_average(&[1.0, 3.0, 5.0, 7.0], 2),
            vec![1.0, 2.0, 4.0, 6.0]
        );
    }
}
