//! Fig. 8: training curves (episode reward and steps) for one seed or several.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::draw::{
    episode_chart, line_swatch, render, series_legend, titled, DrawResult, FigureError,
};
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
    let curves = Training {
        ra: moving_average(&rewards, MA_WINDOW),
        sa: moving_average(&steps, MA_WINDOW),
        n: log.len().max(1) as f64,
        rmin: rewards.iter().copied().fold(0.0, f64::min),
        rmax: rewards.iter().copied().fold(1.0, f64::max),
        smax: steps.iter().copied().fold(1.0, f64::max),
        rewards,
        steps,
        log,
        title,
    };
    render(png, (1200, 800), |r| curves.draw(r), |r| curves.draw(r))
}

/// What Fig. 8 shows: the per-episode series, their moving averages and ranges.
struct Training<'a> {
    log: &'a [EpisodeLog],
    title: &'a str,
    rewards: Vec<f64>,
    steps: Vec<f64>,
    ra: Vec<f64>,
    sa: Vec<f64>,
    n: f64,
    rmin: f64,
    rmax: f64,
    smax: f64,
}

/// `ys` against their index, as chart points.
fn indexed(ys: &[f64]) -> impl Iterator<Item = (f64, f64)> + '_ {
    ys.iter().enumerate().map(|(i, y)| (i as f64, *y))
}

impl Training<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<()>
    where
        DB::ErrorType: 'static,
    {
        let root = titled(root, &format!("Fig. 8 - training: {}", self.title), 22)?;
        let (top, bottom) = root.split_vertically((50).percent());
        let y = (self.rmin - 2.0)..(self.rmax + 1.0);
        let mut c = episode_chart(&top, self.n, y, "episode reward", 16)?;
        let light = RGBColor(150, 180, 230);
        c.draw_series(LineSeries::new(
            indexed(&self.rewards),
            light.stroke_width(1),
        ))?
        .label("episode reward")
        .legend(line_swatch(light));
        c.draw_series(LineSeries::new(indexed(&self.ra), BLUE.stroke_width(3)))?
            .label(format!("moving average ({MA_WINDOW})"))
            .legend(line_swatch(BLUE.stroke_width(3)));
        series_legend(&mut c, SeriesLabelPosition::LowerRight)?;
        let y = 0f64..(self.smax + 1.0);
        let mut c = episode_chart(&bottom, self.n, y, "steps per episode", 16)?;
        let (light, dark) = (RGBColor(150, 210, 150), RGBColor(0, 120, 0));
        c.draw_series(LineSeries::new(indexed(&self.steps), light.stroke_width(1)))?
            .label("steps")
            .legend(line_swatch(light));
        c.draw_series(LineSeries::new(indexed(&self.sa), dark.stroke_width(3)))?
            .label(format!("moving average ({MA_WINDOW})"))
            .legend(line_swatch(dark.stroke_width(3)));
        c.draw_series(
            self.log
                .iter()
                .filter(|e| e.collided || e.contact)
                .map(|e| Cross::new((e.episode as f64, e.steps as f64), 3, RED)),
        )?
        .label("ended in a collision")
        .legend(|(x, y)| Cross::new((x + 10, y), 3, RED));
        series_legend(&mut c, SeriesLabelPosition::LowerRight)
    }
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
    let smax = ma
        .iter()
        .flat_map(|m| m.2.iter().copied())
        .fold(1.0, f64::max);
    let reward = SeedsPanel {
        seeds: ma.iter().map(|m| m.1.as_slice()).collect(),
        mean: (0..n).map(|k| mean(k, false)).collect(),
        y: -101.0..5.0,
        y_desc: "episode reward (moving average 20)",
        colour: BLUE,
    };
    let steps = SeedsPanel {
        seeds: ma.iter().map(|m| m.2.as_slice()).collect(),
        mean: (0..n).map(|k| mean(k, true)).collect(),
        y: 0.0..smax + 1.0,
        y_desc: "steps per episode (moving average 20)",
        colour: RGBColor(0, 120, 0),
    };
    let title = format!("Fig. 8 over seeds - training: {title}");
    let n = n as f64;
    render(
        png,
        (1200, 800),
        |r| seeds_figure(r, &title, n, [&reward, &steps]),
        |r| seeds_figure(r, &title, n, [&reward, &steps]),
    )
}

/// One panel of the seeds figure: each seed's curve, their mean, the range and the colour.
struct SeedsPanel<'a> {
    seeds: Vec<&'a [f64]>,
    mean: Vec<f64>,
    y: std::ops::Range<f64>,
    y_desc: &'static str,
    colour: RGBColor,
}

fn seeds_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    n: f64,
    panels: [&SeedsPanel<'_>; 2],
) -> DrawResult<()>
where
    DB::ErrorType: 'static,
{
    let root = titled(root, title, 22)?;
    let (top, bottom) = root.split_vertically((50).percent());
    for (area, p) in [(&top, panels[0]), (&bottom, panels[1])] {
        let col = p.colour;
        let mut c = episode_chart(area, n, p.y.clone(), p.y_desc, 15)?;
        for v in &p.seeds {
            c.draw_series(LineSeries::new(indexed(v), col.mix(0.25).stroke_width(1)))?;
        }
        c.draw_series(LineSeries::new(indexed(&p.mean), col.stroke_width(3)))?
            .label(format!("mean of {} seeds", p.seeds.len()))
            .legend(line_swatch(col.stroke_width(3)));
        c.draw_series(std::iter::once(PathElement::new(
            vec![(0.0, p.y.start), (0.0, p.y.start)],
            col.mix(0.25),
        )))?
        .label("one seed")
        .legend(line_swatch(col.mix(0.25)));
        series_legend(&mut c, SeriesLabelPosition::LowerRight)?;
    }
    Ok(())
}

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
