//! Where a goal is: local NED metres (`--goal N,E`) or geodetic degrees (`--goal-geo LAT,LON`),
//! and the conversion between the two about a reference point (the autopilot's local origin).
//!
//! The conversion is PX4's `MapProjection` (`src/lib/geo/geo.cpp`, `project` / `reproject`):
//! an azimuthal equidistant projection on a sphere of `CONSTANTS_RADIUS_OF_EARTH` = 6,371,000 m
//! (`src/lib/geo/geo.h`), the same one PX4's navigator uses for mission items against its local
//! origin. ArduPilot's `Location::get_distance_NE` (`libraries/AP_Common/Location.cpp`) is the
//! flat-earth form (1e-7 degree = `LATLON_TO_M` = 0.01113195 m, east scaled by cos(lat)); over the
//! tens of metres a companion's goals span, the two agree within a few centimetres (a test
//! measures it), far below the acceptance radius.

/// PX4's `CONSTANTS_RADIUS_OF_EARTH`, metres.
pub const EARTH_RADIUS_M: f64 = 6_371_000.0;

/// A horizontal point in local NED, metres from the local origin.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PointNe {
    pub north_m: f64,
    pub east_m: f64,
}

impl PointNe {
    pub fn new(north_m: f64, east_m: f64) -> Self {
        Self { north_m, east_m }
    }
    /// Horizontal distance, metres.
    pub fn distance_m(&self, other: &PointNe) -> f64 {
        (self.north_m - other.north_m).hypot(self.east_m - other.east_m)
    }
}

impl std::fmt::Display for PointNe {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "north {:.2} m, east {:.2} m", self.north_m, self.east_m)
    }
}

/// A geodetic position, degrees (WGS-84 latitude and longitude).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatLon {
    pub lat_deg: f64,
    pub lon_deg: f64,
}

impl LatLon {
    /// Why this is not a position on Earth, or `None` when it is.
    pub fn problem(&self) -> Option<String> {
        if !(self.lat_deg.is_finite() && (-90.0..=90.0).contains(&self.lat_deg)) {
            return Some(format!(
                "latitude {} is not in [-90, 90] degrees",
                self.lat_deg
            ));
        }
        if !(self.lon_deg.is_finite() && (-180.0..=180.0).contains(&self.lon_deg)) {
            return Some(format!(
                "longitude {} is not in [-180, 180] degrees",
                self.lon_deg
            ));
        }
        None
    }
}

impl std::fmt::Display for LatLon {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:.7}, {:.7}", self.lat_deg, self.lon_deg)
    }
}

/// PX4's map projection about a reference point (the local NED origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapProjection {
    reference: LatLon,
    ref_lat_rad: f64,
    ref_lon_rad: f64,
    ref_sin_lat: f64,
    ref_cos_lat: f64,
}

impl MapProjection {
    /// The projection about `reference` (which must be a position on Earth: see
    /// [`LatLon::problem`]).
    pub fn new(reference: LatLon) -> Self {
        let ref_lat_rad = reference.lat_deg.to_radians();
        Self {
            reference,
            ref_lat_rad,
            ref_lon_rad: reference.lon_deg.to_radians(),
            ref_sin_lat: ref_lat_rad.sin(),
            ref_cos_lat: ref_lat_rad.cos(),
        }
    }

    pub fn reference(&self) -> LatLon {
        self.reference
    }

    /// Geodetic -> local NED metres (PX4 `MapProjection::project`).
    pub fn project(&self, p: &LatLon) -> PointNe {
        let lat_rad = p.lat_deg.to_radians();
        let d_lon = p.lon_deg.to_radians() - self.ref_lon_rad;
        let (sin_lat, cos_lat) = lat_rad.sin_cos();
        let cos_d_lon = d_lon.cos();
        let arg =
            (self.ref_sin_lat * sin_lat + self.ref_cos_lat * cos_lat * cos_d_lon).clamp(-1.0, 1.0);
        let c = arg.acos();
        let k = if c.abs() > 0.0 { c / c.sin() } else { 1.0 };
        PointNe {
            north_m: k
                * (self.ref_cos_lat * sin_lat - self.ref_sin_lat * cos_lat * cos_d_lon)
                * EARTH_RADIUS_M,
            east_m: k * cos_lat * d_lon.sin() * EARTH_RADIUS_M,
        }
    }

    /// Local NED metres -> geodetic (PX4 `MapProjection::reproject`).
    pub fn reproject(&self, p: &PointNe) -> LatLon {
        let x_rad = p.north_m / EARTH_RADIUS_M;
        let y_rad = p.east_m / EARTH_RADIUS_M;
        let c = x_rad.hypot(y_rad);
        if c.abs() == 0.0 {
            return self.reference;
        }
        let (sin_c, cos_c) = c.sin_cos();
        let lat_rad = (cos_c * self.ref_sin_lat + x_rad * sin_c * self.ref_cos_lat / c).asin();
        let lon_rad = self.ref_lon_rad
            + (y_rad * sin_c)
                .atan2(c * self.ref_cos_lat * cos_c - x_rad * self.ref_sin_lat * sin_c);
        LatLon {
            lat_deg: lat_rad.to_degrees(),
            lon_deg: lon_rad.to_degrees(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ZURICH: LatLon = LatLon {
        lat_deg: 47.397742,
        lon_deg: 8.545594,
    };

    #[test]
    fn projection_round_trips_and_measures_metres() {
        let m = MapProjection::new(ZURICH);
        assert_eq!(m.project(&ZURICH), PointNe::new(0.0, 0.0));
        for p in [
            PointNe::new(40.0, 0.0),
            PointNe::new(0.0, 40.0),
            PointNe::new(-28.3, 28.3),
            PointNe::new(1500.0, -900.0),
        ] {
            let back = m.project(&m.reproject(&p));
            assert!(back.distance_m(&p) < 1e-6, "{p} -> {back}");
        }
        // One degree of latitude along a meridian is R * pi / 180 metres.
        let north = m.project(&LatLon {
            lat_deg: ZURICH.lat_deg + 1.0,
            lon_deg: ZURICH.lon_deg,
        });
        let expected = EARTH_RADIUS_M * std::f64::consts::PI / 180.0;
        assert!((north.north_m - expected).abs() < 1e-6 && north.east_m.abs() < 1e-6);
        // East of the origin: distance along the sphere is kept (equidistant), so slightly more
        // than the flat-earth east offset.
        let p = m.reproject(&PointNe::new(0.0, 40.0));
        assert!(p.lat_deg < ZURICH.lat_deg + 1e-9 && p.lon_deg > ZURICH.lon_deg);
    }

    #[test]
    fn agrees_with_ardupilot_flat_earth_within_centimetres_at_40_m() {
        // ArduPilot: north = dlat_e7 * LATLON_TO_M, east = dlon_e7 * LATLON_TO_M * cos(lat).
        const LATLON_TO_M: f64 = 0.011_131_95;
        let m = MapProjection::new(ZURICH);
        for p in [
            PointNe::new(40.0, 0.0),
            PointNe::new(-28.3, 28.3),
            PointNe::new(0.0, -40.0),
        ] {
            let g = m.reproject(&p);
            let n = (g.lat_deg - ZURICH.lat_deg) * 1e7 * LATLON_TO_M;
            let e = (g.lon_deg - ZURICH.lon_deg)
                * 1e7
                * LATLON_TO_M
                * ZURICH.lat_deg.to_radians().cos();
            let ap = PointNe::new(n, e);
            assert!(ap.distance_m(&p) < 0.05, "{p} vs ArduPilot {ap}");
        }
    }
}
