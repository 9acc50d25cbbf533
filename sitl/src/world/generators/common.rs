//! What every generator shares: the boundary walls' thickness, millimetre rounding, the flight
//! layer's checks, and an error's field put under the spec's place in the file.

use crate::contract::config::{Check, ConfigError};

/// Thickness of generated boundary walls, metres.
pub const GENERATED_WALL_THICKNESS_M: f64 = 0.2;

/// Rounds to a millimetre so generated files read well (and round-trip exactly).
pub fn mm(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// The flight layer every walled generator checks: the altitude flown, and obstacles taller
/// than it (a lower one would be flown over, not avoided). `f` names a field in the file.
pub fn check_flight_layer(
    c: &Check,
    f: &dyn Fn(&str) -> String,
    altitude_m: f64,
    height_m: f64,
) -> Result<(), ConfigError> {
    c.range(&f("altitude_m"), altitude_m, 0.1, 1000.0)?;
    c.range(&f("height_m"), height_m, altitude_m + 0.1, 1e4)
}

/// `e` with its field put under `field` (the spec's place in the file).
pub fn renamed(e: ConfigError, field: &str) -> ConfigError {
    match e {
        ConfigError::Invalid {
            path,
            field: f,
            value,
            allowed,
        } => ConfigError::Invalid {
            path,
            field: format!("{field}.{f}"),
            value,
            allowed,
        },
        other => other,
    }
}
