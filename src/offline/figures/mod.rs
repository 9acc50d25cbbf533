//! The paper's figures, as PNG and SVG (plotters; text with the bundled DejaVu Sans):
//! - Fig. 8 [`training_curves`]: episode reward and steps per episode, with moving averages;
//! - Fig. 9 [`qtable_heatmap`]: the 144 x 3 Q-table, state_ids labelled, visit counts in cells;
//! - Fig. 10 [`world_map`]: the world, obstacles, spawn region, trajectories, collisions marked
//!   (reused by `qavoid fly` for its after-flight picture, with lidar points).
//!
//! Each figure kind has its file: [`curves`] (Figs. 8 over one or several seeds), [`heatmap`]
//! (Fig. 9), [`map`] (Fig. 10); [`draw`] holds what they share (the font, the atomic PNG + SVG
//! writer). Each function takes the `.png` path and writes the `.svg` beside it; both atomically.

pub mod curves;
pub mod draw;
pub mod heatmap;
pub mod map;

pub use curves::{moving_average, seeds_curves, training_curves};
pub use draw::FigureError;
pub use heatmap::qtable_heatmap;
pub use map::world_map;

#[cfg(test)]
mod tests;
