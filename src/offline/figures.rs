//! The paper's figures, as PNG and SVG (plotters; text with the bundled DejaVu Sans):
//! - Fig. 8 [`training_curves`]: episode reward and steps per episode, with moving averages;
//! - Fig. 9 [`qtable_heatmap`]: the 144 x 3 Q-table, state_ids labelled, visit counts in cells;
//! - Fig. 10 [`world_map`]: the world, obstacles, spawn region, trajectories, collisions marked
//!   (reused by `qavoid fly` for its after-flight picture, with lidar points).
//!
//! Each function takes the `.png` path and writes the `.svg` beside it; both atomically.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use qavoid_sitl::world::{Obstacle, World};

use crate::flight::policy::actions::Action;
use crate::flight::policy::table::DesignTable;
use crate::flight::sense::perception::State;
use crate::offline::record::{EpisodeLog, Trajectory};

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
            include_bytes!("../../assets/fonts/DejaVuSans.ttf"),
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
/// (scaled by `pos`), white at 0.
fn q_colour(q: f64, pos: f64, neg: f64) -> RGBColor {
    let mix = |t: f64, c: (f64, f64, f64)| {
        let t = t.clamp(0.0, 1.0);
        RGBColor(
            (255.0 + (c.0 - 255.0) * t) as u8,
            (255.0 + (c.1 - 255.0) * t) as u8,
            (255.0 + (c.2 - 255.0) * t) as u8,
        )
    };
    if q >= 0.0 {
        mix(q / pos.max(1e-9), (30.0, 150.0, 60.0))
    } else {
        // sqrt: a -100 collision value would otherwise wash out every small negative value
        mix((-q / neg.max(1e-9)).sqrt(), (210.0, 40.0, 40.0))
    }
}

/// Fig. 9: the Q-table of the paper design as a heatmap, 144 states (four columns of 36, each
/// row labelled with its state_id) x 3 actions; each cell shows Q and the visit count; the
/// greedy action (flight tie-break) is outlined; never-visited pairs are grey. A table of
/// another shape is refused (the figure is the paper's).
pub fn qtable_heatmap(png: &Path, table: &DesignTable, title: &str) -> Result<(), FigureError> {
    if table.states() != State::COUNT || table.actions() != Action::ALL.len() {
        return Err(FigureError {
            path: png.display().to_string(),
            message: format!(
                "Fig. 9 draws the paper design's 144 states x 3 actions; this table is {} x {} \
                 (`qavoid inspect --qtable FILE` prints any table)",
                table.states(),
                table.actions()
            ),
        });
    }
    let all: Vec<f64> = (0..State::COUNT)
        .flat_map(|i| table.row(i).to_vec())
        .collect();
    let pos = all.iter().copied().fold(0.0, f64::max);
    let neg = -all.iter().copied().fold(0.0, f64::min);
    let (label_w, cell_w, row_h, top, left) = (62i32, 92i32, 24i32, 92i32, 20i32);
    let group_w = label_w + 3 * cell_w + 16;
    let width = (left * 2 + 4 * group_w) as u32;
    let height = (top + 36 * row_h + 40) as u32;
    macro_rules! draw {
        ($root:expr) => {{
            let root = $root;
            root.fill(&WHITE)?;
            root.draw(&Text::new(
                format!("Fig. 9 - Q-table after training ({title})"),
                (left, 10),
                (FONT, 22).into_font(),
            ))?;
            root.draw(&Text::new(
                format!(
                    "cell: Q value (visits). green = positive (max {pos:.2}), red = negative \
                     (min {:.1}, sqrt scale), grey = never visited; outlined = greedy action",
                    -neg
                ),
                (left, 40),
                (FONT, 14).into_font(),
            ))?;
            for g in 0..4i32 {
                let x0 = left + g * group_w;
                root.draw(&Text::new("state", (x0, top - 24), (FONT, 14).into_font()))?;
                for a in Action::ALL {
                    let x = x0 + label_w + a.index() as i32 * cell_w;
                    root.draw(&Text::new(
                        a.name(),
                        (x + 20, top - 24),
                        (FONT, 14).into_font(),
                    ))?;
                }
                for r in 0..36i32 {
                    let i = (g * 36 + r) as usize;
                    let s = State::from_index(i).expect("i < 144");
                    let y = top + r * row_h;
                    root.draw(&Text::new(
                        format!("{:04}", s.id()),
                        (x0 + 6, y + 5),
                        (FONT, 14).into_font(),
                    ))?;
                    let greedy = table.ranked(i)[0];
                    for a in Action::ALL {
                        let x = x0 + label_w + a.index() as i32 * cell_w;
                        let q = table.q(i, a.index());
                        let v = table.visits(i)[a.index()];
                        let fill = if v == 0 {
                            RGBColor(215, 215, 215)
                        } else {
                            q_colour(q, pos, neg)
                        };
                        root.draw(&Rectangle::new(
                            [(x, y), (x + cell_w - 2, y + row_h - 2)],
                            fill.filled(),
                        ))?;
                        if v > 0 && a.index() == greedy {
                            root.draw(&Rectangle::new(
                                [(x, y), (x + cell_w - 2, y + row_h - 2)],
                                BLACK.stroke_width(2),
                            ))?;
                        }
                        let text = if v == 0 {
                            "-".to_string()
                        } else {
                            format!("{q:.2} ({v})")
                        };
                        root.draw(&Text::new(text, (x + 4, y + 5), (FONT, 12).into_font()))?;
                    }
                }
            }
            Ok(())
        }};
    }
    render(png, (width, height), |r| draw!(r), |r| draw!(r))
}

/// The outline of an obstacle at flight height, as `(east, north)` points (plot x, y).
fn obstacle_outline(o: &Obstacle) -> Vec<(f64, f64)> {
    match o {
        Obstacle::Cylinder {
            north_m,
            east_m,
            radius_m,
            ..
        } => (0..40)
            .map(|k| {
                let t = k as f64 / 40.0 * std::f64::consts::TAU;
                (east_m + radius_m * t.sin(), north_m + radius_m * t.cos())
            })
            .collect(),
        Obstacle::Box {
            north_m,
            east_m,
            half_length_m,
            half_width_m,
            yaw_deg,
            ..
        } => {
            let (s, c) = yaw_deg.to_radians().sin_cos();
            [(1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0)]
                .iter()
                .map(|(a, b)| {
                    let (x, y) = (a * half_length_m, b * half_width_m);
                    // box frame x along yaw (clockwise from north): north = c x - s y,
                    // east = s x + c y
                    (east_m + s * x + c * y, north_m + c * x - s * y)
                })
                .collect()
        }
        Obstacle::Wall {
            from,
            to,
            thickness_m,
            ..
        } => {
            let (dn, de) = (to[0] - from[0], to[1] - from[1]);
            let len = (dn * dn + de * de).sqrt().max(1e-9);
            let (pn, pe) = (-de / len * thickness_m / 2.0, dn / len * thickness_m / 2.0);
            vec![
                (from[1] + pe, from[0] + pn),
                (to[1] + pe, to[0] + pn),
                (to[1] - pe, to[0] - pn),
                (from[1] - pe, from[0] - pn),
            ]
        }
    }
}

const TRAJ_COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(188, 189, 34),
];

/// Fig. 10: the world seen from above (north up, east right) with its obstacles, bounds and
/// spawn region, `trajectories` (start: circle; end: red X for the paper's collision, black
/// square for physical contact, triangle for a completed flight) and optional lidar returns
/// (`[north_m, east_m]` points).
pub fn world_map(
    png: &Path,
    world: &World,
    trajectories: &[Trajectory],
    lidar_points_ne_m: &[[f64; 2]],
    title: &str,
) -> Result<(), FigureError> {
    let b = world.bounds;
    let pad = 1.0;
    let (e0, e1, n0, n1) = (
        b.east_min_m - pad,
        b.east_max_m + pad,
        b.north_min_m - pad,
        b.north_max_m + pad,
    );
    // Equal scale on both axes: size the plot area to the world's aspect ratio.
    let plot_w = 900.0;
    let plot_h = (plot_w * (n1 - n0) / (e1 - e0)).clamp(300.0, 1400.0);
    let size = (plot_w as u32 + 300, plot_h as u32 + 110);
    let sp = world.spawn;
    macro_rules! draw {
        ($root:expr) => {{
            let root = $root;
            root.fill(&WHITE)?;
            let root = root.titled(&format!("Fig. 10 - {title}"), (FONT, 20).into_font())?;
            let mut c = ChartBuilder::on(&root)
                .margin(10)
                .margin_right(240)
                .x_label_area_size(40)
                .y_label_area_size(50)
                .build_cartesian_2d(e0..e1, n0..n1)?;
            c.configure_mesh()
                .x_desc("east (m)")
                .y_desc("north (m)")
                .x_label_formatter(&|x| format!("{x:.0}"))
                .y_label_formatter(&|y| format!("{y:.0}"))
                .label_style((FONT, 14))
                .axis_desc_style((FONT, 16))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()?;
            c.draw_series(std::iter::once(Rectangle::new(
                [
                    (sp.east_min_m, sp.north_min_m),
                    (sp.east_max_m, sp.north_max_m),
                ],
                RGBColor(255, 235, 150).mix(0.5).filled(),
            )))?
            .label("spawn region")
            .legend(|(x, y)| {
                Rectangle::new(
                    [(x, y - 5), (x + 20, y + 5)],
                    RGBColor(255, 235, 150).filled(),
                )
            });
            c.draw_series(std::iter::once(Rectangle::new(
                [(b.east_min_m, b.north_min_m), (b.east_max_m, b.north_max_m)],
                BLACK.stroke_width(1),
            )))?;
            c.draw_series(
                world
                    .obstacles
                    .iter()
                    .map(|o| Polygon::new(obstacle_outline(o), RGBColor(90, 90, 90).filled())),
            )?
            .label("obstacle")
            .legend(|(x, y)| {
                Rectangle::new([(x, y - 5), (x + 20, y + 5)], RGBColor(90, 90, 90).filled())
            });
            if !lidar_points_ne_m.is_empty() {
                c.draw_series(
                    lidar_points_ne_m
                        .iter()
                        .map(|p| Circle::new((p[1], p[0]), 2, RGBColor(230, 0, 0).filled())),
                )?
                .label("lidar returns")
                .legend(|(x, y)| Circle::new((x + 10, y), 2, RGBColor(230, 0, 0).filled()));
            }
            for (k, t) in trajectories.iter().enumerate() {
                let col = TRAJ_COLOURS[k % TRAJ_COLOURS.len()];
                let pts: Vec<(f64, f64)> = t.points_ne_m.iter().map(|p| (p[1], p[0])).collect();
                let end = if t.collision {
                    "collision"
                } else if t.contact {
                    "contact"
                } else {
                    "ok"
                };
                c.draw_series(LineSeries::new(pts.clone(), col.stroke_width(2)))?
                    .label(format!("{} ({end})", t.label))
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2))
                    });
                if let Some([n, e]) = t.goal_ne_m {
                    // The goal: a ring in the flight's colour with a white centre (the black
                    // dot is a physical contact).
                    c.draw_series(std::iter::once(Circle::new((e, n), 9, col.stroke_width(3))))?;
                    c.draw_series(std::iter::once(Circle::new((e, n), 4, WHITE.filled())))?;
                }
                if let (Some(first), Some(last)) = (pts.first(), pts.last()) {
                    c.draw_series(std::iter::once(Circle::new(*first, 5, col.filled())))?;
                    if t.collision {
                        c.draw_series(std::iter::once(Cross::new(*last, 8, RED.stroke_width(3))))?;
                    } else if t.contact {
                        c.draw_series(std::iter::once(Rectangle::new(
                            [*last, *last],
                            BLACK.stroke_width(6),
                        )))?;
                    } else {
                        c.draw_series(std::iter::once(TriangleMarker::new(
                            *last,
                            7,
                            col.filled(),
                        )))?;
                    }
                }
            }
            // The legend sits right of the plot (in margin_right), never over the world.
            let x = size.0 as i32 - 225;
            let mut y = 60;
            let font = (FONT, 13).into_font();
            let swatch = |c: RGBColor| Rectangle::new([(x, y - 6), (x + 20, y + 6)], c.filled());
            root.draw(&swatch(RGBColor(255, 235, 150)))?;
            root.draw(&Text::new("spawn region", (x + 28, y - 7), font.clone()))?;
            y += 20;
            root.draw(&Rectangle::new(
                [(x, y - 6), (x + 20, y + 6)],
                RGBColor(90, 90, 90).filled(),
            ))?;
            root.draw(&Text::new("obstacle", (x + 28, y - 7), font.clone()))?;
            y += 20;
            if !lidar_points_ne_m.is_empty() {
                root.draw(&Circle::new((x + 10, y), 3, RGBColor(230, 0, 0).filled()))?;
                root.draw(&Text::new("lidar returns", (x + 28, y - 7), font.clone()))?;
                y += 20;
            }
            for (k, t) in trajectories.iter().enumerate().take(24) {
                let col = TRAJ_COLOURS[k % TRAJ_COLOURS.len()];
                let end = if t.collision {
                    "collision"
                } else if t.contact {
                    "contact"
                } else {
                    "ok"
                };
                root.draw(&PathElement::new(
                    vec![(x, y), (x + 20, y)],
                    col.stroke_width(3),
                ))?;
                root.draw(&Text::new(
                    format!("{} ({end})", t.label),
                    (x + 28, y - 7),
                    font.clone(),
                ))?;
                y += 20;
            }
            y += 10;
            let goals = trajectories.iter().any(|t| t.goal_ne_m.is_some());
            for line in [
                "circle: start",
                if goals {
                    "ring, white centre: goal"
                } else {
                    ""
                },
                "triangle: flight completed",
                "red X: collision (eq. 12)",
                "black dot: physical contact",
            ] {
                if line.is_empty() {
                    continue;
                }
                root.draw(&Text::new(line, (x, y), font.clone()))?;
                y += 18;
            }
            Ok(())
        }};
    }
    render(png, size, |r| draw!(r), |r| draw!(r))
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

#[cfg(test)]
mod render_tests {
    use super::*;
    use qavoid_sitl::world::Rect;

    /// Where to write: a temp dir, or `QAVOID_FIG_DIR` to keep the pictures for a look.
    fn out_dir() -> (Option<tempfile::TempDir>, std::path::PathBuf) {
        match std::env::var_os("QAVOID_FIG_DIR") {
            Some(d) => (None, d.into()),
            None => {
                let t = tempfile::tempdir().unwrap();
                let p = t.path().to_path_buf();
                (Some(t), p)
            }
        }
    }

    fn assert_written(png: &Path) {
        let bytes = std::fs::read(png).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        let svg = std::fs::read_to_string(png.with_extension("svg")).unwrap();
        assert!(svg.contains("<svg"));
    }

    #[test]
    fn figures_are_written_as_png_and_svg() {
        let (_keep, dir) = out_dir();
        // Fig. 8 from a synthetic log whose reward rises
        let log: Vec<EpisodeLog> = (0..300)
            .map(|i| EpisodeLog {
                episode: i,
                reward: -100.0 * (i % 7 == 0 && i < 150) as u8 as f64 + i as f64 / 100.0,
                steps: if i % 7 == 0 && i < 150 { 3 } else { 10 },
                epsilon: 0.98f64.powi(i as i32),
                collided: i % 7 == 0 && i < 150,
                contact: false,
            })
            .collect();
        let p = dir.join("training.png");
        training_curves(&p, &log, "synthetic").unwrap();
        assert_written(&p);
        // Fig. 9 from a table with a few values
        let mut t = crate::offline::fixtures::design_table(
            crate::offline::train::long_flight::LongFlightConfig::paper("w"),
        );
        for i in (0..144).step_by(3) {
            t.set(i, 0, (i as f64 - 70.0) / 10.0);
            t.set(i, 1, if i % 2 == 0 { -60.0 } else { 1.0 });
            t.visit(i, 0);
            t.visit(i, 1);
        }
        let p = dir.join("qtable.png");
        qtable_heatmap(&p, &t, "synthetic").unwrap();
        assert_written(&p);
        // Fig. 10 over a small world
        let r = Rect {
            north_min_m: -10.0,
            north_max_m: 10.0,
            east_min_m: -15.0,
            east_max_m: 15.0,
        };
        let w = World::new(
            "fig",
            2.0,
            r,
            Rect {
                north_min_m: -4.0,
                north_max_m: 4.0,
                east_min_m: -6.0,
                east_max_m: 6.0,
            },
            vec![
                Obstacle::Cylinder {
                    north_m: 2.0,
                    east_m: 3.0,
                    radius_m: 1.0,
                    height_m: 5.0,
                },
                Obstacle::Box {
                    north_m: -3.0,
                    east_m: -4.0,
                    half_length_m: 2.0,
                    half_width_m: 0.5,
                    yaw_deg: 30.0,
                    height_m: 5.0,
                },
                Obstacle::Wall {
                    from: [10.0, -15.0],
                    to: [10.0, 15.0],
                    thickness_m: 0.3,
                    height_m: 5.0,
                },
            ],
        );
        let trajs = vec![
            Trajectory {
                points_ne_m: vec![[0.0, 0.0], [1.0, 0.0], [1.7, 0.7], [2.4, 1.4]],
                collision: true,
                contact: false,
                label: "start 0".into(),
                goal_ne_m: None,
            },
            Trajectory {
                points_ne_m: vec![[-1.0, 5.0], [-1.0, 6.0], [-1.0, 7.0]],
                collision: false,
                contact: false,
                label: "start 1".into(),
                goal_ne_m: Some([-1.0, 9.0]),
            },
        ];
        let p = dir.join("world.png");
        world_map(&p, &w, &trajs, &[[3.0, 2.5], [1.5, 3.2]], "synthetic").unwrap();
        assert_written(&p);
    }
}
