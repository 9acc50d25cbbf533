//! The figures are drawn and written, as PNG and SVG.

use std::path::Path;

use qavoid_sitl::world::{Obstacle, Rect, World};

use super::*;
use crate::offline::record::{EpisodeLog, Trajectory};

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
