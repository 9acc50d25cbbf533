//! Fig. 9: the paper design's Q-table as a heatmap.

use std::path::Path;

use plotters::prelude::*;

use super::draw::{render, FigureError, FONT};
use crate::flight::policy::actions::Action;
use crate::flight::policy::table::DesignTable;
use crate::flight::sense::perception::State;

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
