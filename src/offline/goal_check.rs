//! Before take-off: every waypoint of a route must lie inside the geofence and, when the world
//! is known, clear of every obstacle by the collision distance ([`check_route`]). In flight:
//! the progress watchdog ([`ProgressWatchdog`]): when the best distance to the current
//! waypoint has not improved by `min_gain_m` within `window_s`, the goal counts as unreachable
//! and the flight holds and says so. Pure; `now_s` is an argument.

use qavoid_sitl::contract::geometry::Vec3;
use qavoid_sitl::world::World;

use crate::flight::goal::geo::PointNe;
use crate::flight::goal::route::Route;
use crate::flight::safety::Fence;

/// A route refused before take-off: which waypoint, why, what to do.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{label} ({at}) refused: {problem}")]
pub struct GoalRefused {
    pub label: String,
    pub at: PointNe,
    pub problem: String,
}

/// Checks every waypoint: inside `fence` (when given) and, in a known `world`, at least
/// `clearance_m` (the paper's collision distance, 1.2 m) from every obstacle surface at the
/// world's flight altitude. The first failing waypoint is the error.
pub fn check_route(
    route: &Route,
    world: Option<&World>,
    fence: Option<&Fence>,
    clearance_m: f64,
) -> Result<(), GoalRefused> {
    for w in &route.waypoints {
        let refuse = |problem: String| GoalRefused {
            label: w.label.clone(),
            at: w.at,
            problem,
        };
        if !(w.at.north_m.is_finite() && w.at.east_m.is_finite()) {
            return Err(refuse("not a finite position".into()));
        }
        let alt_m = world.map_or(0.0, |wd| wd.altitude_m);
        let p = Vec3::new(w.at.north_m, w.at.east_m, -alt_m);
        if let Some(f) = fence {
            if !f.contains(&p) {
                return Err(refuse(format!(
                    "outside the geofence (north {:.1}..{:.1} m, east {:.1}..{:.1} m): move \
                     it inside, or widen the fence",
                    f.north_min_m, f.north_max_m, f.east_min_m, f.east_max_m
                )));
            }
        }
        if let Some(wd) = world {
            let d = wd.distance_to_obstacles(&p);
            if d < 0.0 {
                return Err(refuse(format!(
                    "inside an obstacle ({:.2} m deep) of world `{}`: move it at least \
                     {:.2} m out of the obstacle",
                    -d,
                    wd.name,
                    clearance_m - d
                )));
            }
            if d < clearance_m {
                return Err(refuse(format!(
                    "{d:.2} m from an obstacle of world `{}`, nearer than the collision \
                     distance {clearance_m} m: move it at least {:.2} m farther away",
                    wd.name,
                    clearance_m - d
                )));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flight::goal::progress::{Progress, ProgressWatchdog};
    use crate::flight::goal::route::EndAction;
    use qavoid_sitl::world::{Obstacle, Rect};

    fn world() -> World {
        let bounds = Rect {
            north_min_m: -20.0,
            north_max_m: 20.0,
            east_min_m: -20.0,
            east_max_m: 20.0,
        };
        let post = Obstacle::Cylinder {
            north_m: 10.0,
            east_m: 0.0,
            radius_m: 1.0,
            height_m: 10.0,
        };
        World::new("one post", 2.0, bounds, bounds, vec![post])
    }

    fn goal(n: f64, e: f64) -> Route {
        Route::to_goal(PointNe::new(n, e), EndAction::Hold)
    }

    #[test]
    fn goals_inside_or_near_obstacles_or_outside_the_fence_are_refused() {
        let w = world();
        let fence = crate::offline::env::fence_of(&w.bounds);
        assert!(check_route(&goal(10.0, 5.0), Some(&w), Some(&fence), 1.2).is_ok());
        let e = check_route(&goal(10.0, 0.5), Some(&w), Some(&fence), 1.2).unwrap_err();
        assert!(
            e.problem.contains("inside an obstacle") && e.problem.contains("one post"),
            "{e}"
        );
        assert!(
            e.to_string()
                .starts_with("the goal (north 10.00 m, east 0.50 m) refused"),
            "{e}"
        );
        let e = check_route(&goal(10.0, 1.5), Some(&w), Some(&fence), 1.2).unwrap_err();
        assert!(
            e.problem.contains("nearer than the collision distance"),
            "{e}"
        );
        let e = check_route(&goal(25.0, 0.0), Some(&w), Some(&fence), 1.2).unwrap_err();
        assert!(e.problem.contains("outside the geofence"), "{e}");
        // Without a world or fence, only the position itself is checked.
        assert!(check_route(&goal(10.0, 0.0), None, None, 1.2).is_ok());
        assert!(check_route(&goal(f64::NAN, 0.0), None, None, 1.2).is_err());
    }

    #[test]
    fn watchdog_fires_only_without_progress_for_the_window() {
        let mut w = ProgressWatchdog::new(10.0, 0.5, 0.0);
        assert_eq!(w.update(0.0, 20.0), Progress::Ok);
        // Steady progress: never stalls.
        for k in 1..40 {
            assert_eq!(
                w.update(k as f64, 20.0 - 0.3 * k as f64),
                Progress::Ok,
                "t={k}"
            );
        }
        // Circling at the same distance: stalls 10 s after the last real gain.
        let mut w = ProgressWatchdog::new(10.0, 0.5, 0.0);
        w.update(0.0, 20.0);
        w.update(2.0, 15.0);
        for t in 3..12 {
            assert_eq!(w.update(t as f64, 14.8), Progress::Ok, "t={t}");
        }
        assert_eq!(
            w.update(12.0, 14.7),
            Progress::Stalled {
                best_m: 15.0,
                since_s: 2.0
            }
        );
        w.reset(12.0);
        assert_eq!(w.update(13.0, 14.7), Progress::Ok);
        assert_eq!(w.best_m(), 14.7);
    }

    #[test]
    fn shipped_examples_parse_to_the_same_cross_clear_of_the_paper_world() {
        use crate::flight::goal::plan::load_plan;
        use crate::flight::goal::route::WaypointFile;
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let world = World::load(&dir.join("configs/worlds/paper.toml")).unwrap();
        let fence = crate::offline::env::fence_of(&world.bounds);
        let toml_path = dir.join("configs/waypoints/paper-cross.toml");
        let t = WaypointFile::load(&toml_path)
            .unwrap()
            .route(&toml_path, None)
            .unwrap();
        let p = load_plan(&dir.join("configs/waypoints/paper-cross.plan"), None).unwrap();
        assert_eq!(t.waypoints.len(), 4);
        assert_eq!((t.end, p.end), (EndAction::Land, EndAction::Rtl));
        assert_eq!(p.takeoff_altitude_m, Some(2.0));
        assert!(p
            .warnings
            .iter()
            .any(|w| w.contains("MAV_CMD 178") && w.contains("skipped")));
        for (a, b) in t.waypoints.iter().zip(&p.waypoints) {
            assert!(a.at.distance_m(&b.at) < 0.01, "{:?} vs {:?}", a.at, b.at);
            assert_eq!(a.hold_s, b.hold_s);
        }
        assert_eq!(t.waypoints[2].acceptance_radius_m, Some(0.5));
        assert_eq!(p.waypoints[2].acceptance_radius_m, Some(0.5));
        check_route(&t, Some(&world), Some(&fence), 1.2).unwrap();
        check_route(&p, Some(&world), Some(&fence), 1.2).unwrap();
    }
}
