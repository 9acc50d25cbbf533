//! A route: the waypoints to reach in order (local NED), each with its acceptance radius and
//! hold time, and what to do at the end. Made from `--goal`, from a TOML waypoint file
//! ([`WaypointFile`], the format below), from a QGroundControl `.plan` file
//! ([`super::plan`]) or from the autopilot's mission ([`super::items::route_of_items`]).
//!
//! The TOML waypoint format (`configs/waypoints/paper-cross.toml` is an example):
//!
//! ```toml
//! acceptance_radius_m = 1.0      # optional: for waypoints without their own
//! end = "land"                   # "land", "rtl" or "hold" (default "hold")
//! home = { lat_deg = 47.3977, lon_deg = 8.5456 }   # optional: only for lat/lon waypoints
//!
//! [[waypoint]]
//! north_m = 10.0                 # metres from the local origin ...
//! east_m = 0.0
//!
//! [[waypoint]]
//! lat_deg = 47.39780             # ... or degrees
//! lon_deg = 8.54573
//! acceptance_radius_m = 0.5      # optional
//! hold_s = 2.0                   # optional: hover this long once reached
//! ```
//!
//! A lat/lon waypoint is converted about the vehicle's own origin when it is known (its
//! HOME_POSITION), else about the file's `home`; without either the file is refused.

use std::path::Path;

use qavoid_sitl::contract::config::{parse_toml, read_text, Check, ConfigError};

use super::geo::{LatLon, MapProjection, PointNe};

/// What the vehicle does once the last waypoint is reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndAction {
    /// PX4 AUTO.LAND / ArduPilot LAND where it is.
    Land,
    /// Return to launch: the companion flies home itself, with avoidance, and lands there
    /// (the autopilot's own RTL would fly straight home over whatever is in the way).
    Rtl,
    /// Stay at the last waypoint (PX4 AUTO.LOITER / ArduPilot holds its GUIDED target).
    #[default]
    Hold,
}

/// One waypoint of a route.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Waypoint {
    pub at: PointNe,
    /// Reached within this horizontal distance, metres (`None`: the flight's default).
    pub acceptance_radius_m: Option<f64>,
    /// Hover this long once reached, seconds.
    pub hold_s: f64,
    /// Where it came from, for messages ("waypoint[2] of x.toml", "mission.items[3]").
    pub label: String,
}

/// Waypoints in order and the end action.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Route {
    pub waypoints: Vec<Waypoint>,
    pub end: EndAction,
    /// Take-off altitude above home the source asked for (a mission's NAV_TAKEOFF), metres.
    pub takeoff_altitude_m: Option<f64>,
    /// What the source asked for and will not be flown as asked (skipped items, ...).
    pub warnings: Vec<String>,
}

impl Route {
    /// One goal (`--goal N,E`, `--goal-geo` once projected), then `end`.
    pub fn to_goal(at: PointNe, end: EndAction) -> Route {
        Route {
            waypoints: vec![Waypoint {
                at,
                acceptance_radius_m: None,
                hold_s: 0.0,
                label: "the goal".into(),
            }],
            end,
            takeoff_altitude_m: None,
            warnings: Vec::new(),
        }
    }

    /// Waypoint `i`'s acceptance radius, or `default_m`.
    pub fn acceptance_m(&self, i: usize, default_m: f64) -> f64 {
        self.waypoints
            .get(i)
            .and_then(|w| w.acceptance_radius_m)
            .unwrap_or(default_m)
    }

    /// The straight-line length from `start` through every waypoint, metres: the denominator
    /// of "path flown / straight line" in the flight summary and goal evaluation.
    pub fn straight_line_m(&self, start: PointNe) -> f64 {
        let mut from = start;
        let mut total = 0.0;
        for w in &self.waypoints {
            total += from.distance_m(&w.at);
            from = w.at;
        }
        total
    }
}

/// A TOML waypoint file as written (see the module doc).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointFile {
    #[serde(default)]
    pub acceptance_radius_m: Option<f64>,
    #[serde(default)]
    pub end: EndAction,
    #[serde(default)]
    pub home: Option<LatLon>,
    #[serde(rename = "waypoint", default)]
    pub waypoints: Vec<WaypointEntry>,
}

/// One `[[waypoint]]`: either `north_m` + `east_m` or `lat_deg` + `lon_deg`.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointEntry {
    pub north_m: Option<f64>,
    pub east_m: Option<f64>,
    pub lat_deg: Option<f64>,
    pub lon_deg: Option<f64>,
    pub acceptance_radius_m: Option<f64>,
    pub hold_s: Option<f64>,
}

/// The largest acceptance radius and hold a file may ask for (a typo such as 1e9 is refused).
const MAX_ACCEPTANCE_M: f64 = 100.0;
const MAX_HOLD_S: f64 = 3600.0;
/// The farthest waypoint from the origin a file may hold, metres (a companion's field, not a
/// cross-country flight; also keeps a lat/lon typo from becoming a goal 100 km away).
pub const MAX_WAYPOINT_RANGE_M: f64 = 10_000.0;

impl WaypointFile {
    pub fn load(path: &Path) -> Result<WaypointFile, ConfigError> {
        parse_toml(&read_text(path)?, path)
    }

    /// The route, with lat/lon waypoints projected about `vehicle_origin` when given (the
    /// vehicle's home), else about the file's `home`. Every problem names the field.
    pub fn route(&self, path: &Path, vehicle_origin: Option<LatLon>) -> Result<Route, ConfigError> {
        let c = Check::new(path);
        c.require(
            !self.waypoints.is_empty(),
            "waypoint",
            "none",
            "the file has no [[waypoint]] table: add at least one",
        )?;
        if let Some(r) = self.acceptance_radius_m {
            c.positive_max("acceptance_radius_m", r, MAX_ACCEPTANCE_M)?;
        }
        if let Some(h) = &self.home {
            if let Some(problem) = h.problem() {
                return Err(invalid(path, "home", h, &problem));
            }
        }
        let origin = vehicle_origin.or(self.home).map(MapProjection::new);
        let mut waypoints = Vec::with_capacity(self.waypoints.len());
        for (i, w) in self.waypoints.iter().enumerate() {
            let f = |name: &str| format!("waypoint[{i}].{name}");
            let at = match (w.north_m, w.east_m, w.lat_deg, w.lon_deg) {
                (Some(n), Some(e), None, None) => {
                    c.range(
                        &f("north_m"),
                        n,
                        -MAX_WAYPOINT_RANGE_M,
                        MAX_WAYPOINT_RANGE_M,
                    )?;
                    c.range(&f("east_m"), e, -MAX_WAYPOINT_RANGE_M, MAX_WAYPOINT_RANGE_M)?;
                    PointNe::new(n, e)
                }
                (None, None, Some(lat_deg), Some(lon_deg)) => {
                    let ll = LatLon { lat_deg, lon_deg };
                    if let Some(problem) = ll.problem() {
                        return Err(invalid(path, &format!("waypoint[{i}]"), ll, &problem));
                    }
                    let Some(o) = &origin else {
                        return Err(invalid(
                            path,
                            &format!("waypoint[{i}]"),
                            ll,
                            "is given in lat/lon but the file has no `home` and the vehicle's \
                             home is not known: add home = { lat_deg = .., lon_deg = .. } or \
                             give north_m / east_m",
                        ));
                    };
                    let p = o.project(&ll);
                    c.require(
                        p.north_m.hypot(p.east_m) <= MAX_WAYPOINT_RANGE_M,
                        &format!("waypoint[{i}]"),
                        ll,
                        &format!(
                            "is {:.0} m from home; at most {MAX_WAYPOINT_RANGE_M} m (a typo?)",
                            p.north_m.hypot(p.east_m)
                        ),
                    )?;
                    p
                }
                _ => {
                    return Err(invalid(
                        path,
                        &format!("waypoint[{i}]"),
                        "?",
                        "give either north_m and east_m, or lat_deg and lon_deg (not both, \
                         not one of a pair)",
                    ))
                }
            };
            if let Some(r) = w.acceptance_radius_m {
                c.positive_max(&f("acceptance_radius_m"), r, MAX_ACCEPTANCE_M)?;
            }
            let hold_s = w.hold_s.unwrap_or(0.0);
            c.range(&f("hold_s"), hold_s, 0.0, MAX_HOLD_S)?;
            waypoints.push(Waypoint {
                at,
                acceptance_radius_m: w.acceptance_radius_m.or(self.acceptance_radius_m),
                hold_s,
                label: format!("waypoint[{i}] of {}", path.display()),
            });
        }
        Ok(Route {
            waypoints,
            end: self.end,
            takeoff_altitude_m: None,
            warnings: Vec::new(),
        })
    }
}

fn invalid(path: &Path, field: &str, value: impl std::fmt::Display, allowed: &str) -> ConfigError {
    ConfigError::Invalid {
        path: path.to_path_buf(),
        field: field.to_string(),
        value: value.to_string(),
        allowed: allowed.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Route, ConfigError> {
        let p = Path::new("w.toml");
        parse_toml::<WaypointFile>(text, p)?.route(p, None)
    }

    #[test]
    fn local_and_geodetic_waypoints_with_defaults() {
        let r = parse(
            "acceptance_radius_m = 1.0\nend = \"rtl\"\nhome = { lat_deg = 47.0, lon_deg = 8.0 }\n\
             [[waypoint]]\nnorth_m = 10.0\neast_m = -2.0\nhold_s = 3.0\n\
             [[waypoint]]\nlat_deg = 47.0001\nlon_deg = 8.0\nacceptance_radius_m = 0.4\n",
        )
        .unwrap();
        assert_eq!(r.end, EndAction::Rtl);
        assert_eq!(r.waypoints[0].at, PointNe::new(10.0, -2.0));
        assert_eq!(r.waypoints[0].acceptance_radius_m, Some(1.0));
        assert_eq!(r.waypoints[0].hold_s, 3.0);
        assert!(
            (r.waypoints[1].at.north_m - 11.12).abs() < 0.01,
            "{:?}",
            r.waypoints[1]
        );
        assert_eq!(r.acceptance_m(1, 9.0), 0.4);
        assert_eq!(r.acceptance_m(7, 9.0), 9.0);
        let straight = r.straight_line_m(PointNe::new(0.0, 0.0));
        assert!(
            (straight - (104.0f64.sqrt() + r.waypoints[0].at.distance_m(&r.waypoints[1].at))).abs()
                < 1e-9
        );
    }

    #[test]
    fn the_vehicle_home_wins_over_the_file_home() {
        let p = Path::new("w.toml");
        let f: WaypointFile = parse_toml(
            "home = { lat_deg = 47.0, lon_deg = 8.0 }\n[[waypoint]]\nlat_deg = 47.0\nlon_deg = 8.0\n",
            p,
        )
        .unwrap();
        let vehicle = LatLon {
            lat_deg: 47.0,
            lon_deg: 8.0001,
        };
        let r = f.route(p, Some(vehicle)).unwrap();
        assert!(r.waypoints[0].at.east_m < -7.0, "{:?}", r.waypoints[0]);
    }

    #[test]
    fn bad_files_name_the_field_and_what_to_do() {
        let msg = |t: &str| parse(t).unwrap_err().to_string();
        assert!(msg("end = \"land\"\n").contains("no [[waypoint]]"));
        let m = msg("[[waypoint]]\nnorth_m = 1.0\n");
        assert!(
            m.contains("waypoint[0]") && m.contains("either north_m and east_m"),
            "{m}"
        );
        let m = msg("[[waypoint]]\nlat_deg = 47.0\nlon_deg = 8.0\n");
        assert!(m.contains("waypoint[0]") && m.contains("no `home`"), "{m}");
        let m = msg("[[waypoint]]\nnorth_m = 1.0\neast_m = 1.0\n[[waypoint]]\nnorth_m = 1.0\neast_m = 1.0\nhold_s = -1\n");
        assert!(m.contains("waypoint[1].hold_s"), "{m}");
        let m = msg("[[waypoint]]\nnorth_m = 1.0\neast_m = 1.0\nacceptance_radius_m = 0\n");
        assert!(m.contains("waypoint[0].acceptance_radius_m"), "{m}");
        let m = msg("end = \"circle\"\n[[waypoint]]\nnorth_m = 1.0\neast_m = 1.0\n");
        assert!(m.contains("w.toml") && m.contains("circle"), "{m}");
        let m = msg("[[waypoint]]\nnorth_m = 1.0\neast_m = 1.0\nspeed = 3\n");
        assert!(m.contains("speed"), "{m}");
        let m = msg("home = { lat_deg = 47.0, lon_deg = 8.0 }\n[[waypoint]]\nlat_deg = 48.0\nlon_deg = 8.0\n");
        assert!(m.contains("m from home"), "{m}");
        let m = msg("[[waypoint]]\nnorth_m = 1e9\neast_m = 1.0\n");
        assert!(m.contains("waypoint[0].north_m"), "{m}");
    }
}
