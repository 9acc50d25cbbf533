//! Fig. 10: the world from above with its obstacles and flown trajectories (also `qavoid
//! fly`'s after-flight picture, with lidar points).

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use qavoid_sitl::world::{wall_rect, Footprint, Obstacle, World};

use super::draw::{render, series_colour, titled, DrawResult, FigureError, FONT};
use crate::offline::record::Trajectory;

/// The outline of an obstacle at flight height, as `(east, north)` points (plot x, y), drawn
/// from the obstacle's one footprint ([`Obstacle::footprint`]).
fn obstacle_outline(o: &Obstacle) -> Vec<(f64, f64)> {
    match o.footprint() {
        Footprint::Circle {
            centre_ne_m: [north_m, east_m],
            radius_m,
        } => (0..40)
            .map(|k| {
                let t = k as f64 / 40.0 * std::f64::consts::TAU;
                (east_m + radius_m * t.sin(), north_m + radius_m * t.cos())
            })
            .collect(),
        Footprint::Rect(r) => {
            let [north_m, east_m] = r.centre_ne_m;
            let (s, c) = r.yaw_rad.sin_cos();
            [(1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0)]
                .iter()
                .map(|(a, b)| {
                    let (x, y) = (a * r.half_length_m, b * r.half_width_m);
                    // box frame x along yaw (clockwise from north): north = c x - s y,
                    // east = s x + c y
                    (east_m + s * x + c * y, north_m + c * x - s * y)
                })
                .collect()
        }
        Footprint::Stadium {
            from,
            to,
            thickness_m,
        } => wall_rect(from, to, thickness_m)
            .corners_ne_m
            .iter()
            .map(|c| (c[1], c[0]))
            .collect(),
    }
}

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
    let map = Map {
        world,
        trajectories,
        lidar_points_ne_m,
        title,
        east_m: (b.east_min_m - pad)..(b.east_max_m + pad),
        north_m: (b.north_min_m - pad)..(b.north_max_m + pad),
    };
    // Equal scale on both axes: size the plot area to the world's aspect ratio.
    let plot_w = 900.0;
    let plot_h = (plot_w * (map.north_m.end - map.north_m.start)
        / (map.east_m.end - map.east_m.start))
        .clamp(300.0, 1400.0);
    let size = (plot_w as u32 + 300, plot_h as u32 + 110);
    render(png, size, |r| map.draw(r, size.0), |r| map.draw(r, size.0))
}

/// What Fig. 10 shows, and the plotted ranges (metres, padded around the world's bounds).
struct Map<'a> {
    world: &'a World,
    trajectories: &'a [Trajectory],
    lidar_points_ne_m: &'a [[f64; 2]],
    title: &'a str,
    east_m: std::ops::Range<f64>,
    north_m: std::ops::Range<f64>,
}

type MapChart<'c, DB> = ChartContext<'c, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// How a trajectory ended, in the legend's words.
fn end_of(t: &Trajectory) -> &'static str {
    if t.collision {
        "collision"
    } else if t.contact {
        "contact"
    } else {
        "ok"
    }
}

impl Map<'_> {
    /// The whole figure on `root` (`width`: its width in pixels; the legend sits in the
    /// right margin).
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, width: u32) -> DrawResult<()>
    where
        DB::ErrorType: 'static,
    {
        let root = titled(root, &format!("Fig. 10 - {}", self.title), 20)?;
        let mut c = ChartBuilder::on(&root)
            .margin(10)
            .margin_right(240)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(self.east_m.clone(), self.north_m.clone())?;
        c.configure_mesh()
            .x_desc("east (m)")
            .y_desc("north (m)")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.0}"))
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        self.draw_world(&mut c)?;
        for (k, t) in self.trajectories.iter().enumerate() {
            draw_trajectory(&mut c, t, series_colour(k))?;
        }
        self.draw_legend(&root, width as i32 - 225)
    }

    /// The spawn region, the bounds, the obstacles and the lidar returns.
    fn draw_world<DB: DrawingBackend>(&self, c: &mut MapChart<'_, DB>) -> DrawResult<()>
    where
        DB::ErrorType: 'static,
    {
        let (sp, b) = (self.world.spawn, self.world.bounds);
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
            self.world
                .obstacles
                .iter()
                .map(|o| Polygon::new(obstacle_outline(o), RGBColor(90, 90, 90).filled())),
        )?
        .label("obstacle")
        .legend(|(x, y)| {
            Rectangle::new([(x, y - 5), (x + 20, y + 5)], RGBColor(90, 90, 90).filled())
        });
        if !self.lidar_points_ne_m.is_empty() {
            c.draw_series(
                self.lidar_points_ne_m
                    .iter()
                    .map(|p| Circle::new((p[1], p[0]), 2, RGBColor(230, 0, 0).filled())),
            )?
            .label("lidar returns")
            .legend(|(x, y)| Circle::new((x + 10, y), 2, RGBColor(230, 0, 0).filled()));
        }
        Ok(())
    }

    /// The legend right of the plot (in the right margin, from pixel column `x`), never over
    /// the world: the swatches, the first 24 flights, what the markers mean.
    fn draw_legend<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        x: i32,
    ) -> DrawResult<()>
    where
        DB::ErrorType: 'static,
    {
        let mut y = 60;
        let font = (FONT, 13).into_font();
        let swatch =
            |c: RGBColor, y: i32| Rectangle::new([(x, y - 6), (x + 20, y + 6)], c.filled());
        root.draw(&swatch(RGBColor(255, 235, 150), y))?;
        root.draw(&Text::new("spawn region", (x + 28, y - 7), font.clone()))?;
        y += 20;
        root.draw(&swatch(RGBColor(90, 90, 90), y))?;
        root.draw(&Text::new("obstacle", (x + 28, y - 7), font.clone()))?;
        y += 20;
        if !self.lidar_points_ne_m.is_empty() {
            root.draw(&Circle::new((x + 10, y), 3, RGBColor(230, 0, 0).filled()))?;
            root.draw(&Text::new("lidar returns", (x + 28, y - 7), font.clone()))?;
            y += 20;
        }
        for (k, t) in self.trajectories.iter().enumerate().take(24) {
            let col = series_colour(k);
            root.draw(&PathElement::new(
                vec![(x, y), (x + 20, y)],
                col.stroke_width(3),
            ))?;
            root.draw(&Text::new(
                format!("{} ({})", t.label, end_of(t)),
                (x + 28, y - 7),
                font.clone(),
            ))?;
            y += 20;
        }
        y += 10;
        let goals = self.trajectories.iter().any(|t| t.goal_ne_m.is_some());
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
    }
}

/// One flight: its line in `col`, its goal, its start and how it ended.
fn draw_trajectory<DB: DrawingBackend>(
    c: &mut MapChart<'_, DB>,
    t: &Trajectory,
    col: RGBColor,
) -> DrawResult<()>
where
    DB::ErrorType: 'static,
{
    let pts: Vec<(f64, f64)> = t.points_ne_m.iter().map(|p| (p[1], p[0])).collect();
    c.draw_series(LineSeries::new(pts.clone(), col.stroke_width(2)))?
        .label(format!("{} ({})", t.label, end_of(t)))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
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
            c.draw_series(std::iter::once(TriangleMarker::new(*last, 7, col.filled())))?;
        }
    }
    Ok(())
}
