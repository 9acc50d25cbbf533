//! Command-line values made of comma-separated numbers (`--goal N,E`, `--goal-geo LAT,LON`,
//! `--fence N_MIN,N_MAX,E_MIN,E_MAX`, `sitl --spawn N,E[,YAW]`, `sitl --home LAT,LON,ALT`):
//! one parser ([`comma_numbers`]) behind every such flag of every command, given to clap as a
//! `value_parser`, so that each takes the same form, negatives included (`--fence -10,10,-10,10`),
//! and a bad value is refused by clap (exit 2) with the flag, the value and what was expected.
//!
//! Every flag using these must also say `allow_hyphen_values = true`: without it clap reads
//! `-10,10` as an unknown short option.

use qavoid::flight::goal::geo::{LatLon, PointNe};
use qavoid::flight::safety::Fence;
use qavoid_sitl::autopilot::{GeoPoint, Spawn};

/// `value` as `names.len()` comma-separated finite numbers, the last `optional` of which may be
/// left out. `names` say what each number is, for the message.
pub fn comma_numbers(value: &str, names: &[&str], optional: usize) -> Result<Vec<f64>, String> {
    let parts: Vec<&str> = value.split(',').map(str::trim).collect();
    let (max, min) = (names.len(), names.len() - optional.min(names.len()));
    let form = names.join(",");
    if !(min..=max).contains(&parts.len()) {
        let count = if min == max {
            format!("{max}")
        } else {
            format!("{min} or {max}")
        };
        return Err(format!(
            "expected {count} comma-separated numbers {form} (no spaces needed, negatives \
             allowed: e.g. -5,3), found {} part(s)",
            parts.len()
        ));
    }
    parts
        .iter()
        .zip(names)
        .map(|(s, name)| {
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("{name} `{s}` is not a finite number (expected {form})"))
        })
        .collect()
}

/// `N,E`: metres north and east of the local origin (`--goal`).
pub fn north_east(value: &str) -> Result<PointNe, String> {
    let v = comma_numbers(value, &["N", "E"], 0)?;
    Ok(PointNe::new(v[0], v[1]))
}

/// `LAT,LON`: degrees, a position on Earth (`--goal-geo`).
pub fn lat_lon(value: &str) -> Result<LatLon, String> {
    let v = comma_numbers(value, &["LAT", "LON"], 0)?;
    let p = LatLon {
        lat_deg: v[0],
        lon_deg: v[1],
    };
    match p.problem() {
        Some(problem) => Err(problem),
        None => Ok(p),
    }
}

/// `LAT,LON,ALT`: degrees and metres above mean sea level (`sitl --home`).
pub fn lat_lon_alt(value: &str) -> Result<GeoPoint, String> {
    let v = comma_numbers(value, &["LAT", "LON", "ALT"], 0)?;
    lat_lon(&format!("{},{}", v[0], v[1]))?;
    Ok(GeoPoint {
        lat_deg: v[0],
        lon_deg: v[1],
        alt_m: v[2],
    })
}

/// `N,E[,YAW]`: a start on the floor, metres and degrees clockwise from north (`sitl --spawn`).
pub fn spawn(value: &str) -> Result<Spawn, String> {
    let v = comma_numbers(value, &["N", "E", "YAW"], 1)?;
    Ok(Spawn {
        north_m: v[0],
        east_m: v[1],
        yaw_deg: v.get(2).copied().unwrap_or(0.0),
    })
}

/// `N_MIN,N_MAX,E_MIN,E_MAX`: a geofence in local NED metres (`fly --fence`).
pub fn fence(value: &str) -> Result<Fence, String> {
    let v = comma_numbers(value, &["N_MIN", "N_MAX", "E_MIN", "E_MAX"], 0)?;
    let f = Fence {
        north_min_m: v[0],
        north_max_m: v[1],
        east_min_m: v[2],
        east_max_m: v[3],
    };
    if !(f.north_min_m < f.north_max_m && f.east_min_m < f.east_max_m) {
        return Err(
            "expected N_MIN,N_MAX,E_MIN,E_MAX with N_MIN < N_MAX and E_MIN < E_MAX \
             (e.g. -10,10,-10,10 around the take-off point)"
                .into(),
        );
    }
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_form_takes_negatives_and_bad_values_say_what_is_wrong() {
        assert_eq!(north_east("10, -3.5").unwrap(), PointNe::new(10.0, -3.5));
        assert!(north_east("10").unwrap_err().contains("found 1 part(s)"));
        assert!(north_east("10,nan").unwrap_err().contains("E `nan`"));
        assert!(north_east("1,2,3").unwrap_err().contains("3 part(s)"));
        let g = lat_lon("-33.9,151.2").unwrap();
        assert_eq!((g.lat_deg, g.lon_deg), (-33.9, 151.2));
        assert!(lat_lon("97.0,8.0").unwrap_err().contains("latitude 97"));
        assert!(lat_lon("47.0,181").unwrap_err().contains("longitude 181"));
        let h = lat_lon_alt("-33.9,151.2,10").unwrap();
        assert_eq!((h.lat_deg, h.lon_deg, h.alt_m), (-33.9, 151.2, 10.0));
        assert!(lat_lon_alt("-33.9,151.2")
            .unwrap_err()
            .contains("expected 3"));
        let s = spawn("-5,3").unwrap();
        assert_eq!((s.north_m, s.east_m, s.yaw_deg), (-5.0, 3.0, 0.0));
        assert_eq!(spawn("-5,3,-90").unwrap().yaw_deg, -90.0);
        assert!(spawn("-5").unwrap_err().contains("expected 2 or 3"));
        let f = fence("-10,10,-10,10").unwrap();
        assert_eq!((f.north_min_m, f.east_max_m), (-10.0, 10.0));
        assert!(fence("10,-10,-10,10")
            .unwrap_err()
            .contains("N_MIN < N_MAX"));
        assert!(fence("0,10,0").unwrap_err().contains("expected 4"));
    }
}
