//! What every generator shares: the boundary walls' thickness, millimetre rounding, and an
//! error's field put under the spec's place in the file.

use crate::contract::config::ConfigError;

/// Thickness of generated boundary walls, metres.
pub const GENERATED_WALL_THICKNESS_M: f64 = 0.2;

/// Rounds to a millimetre so generated files read well (and round-trip exactly).
pub fn mm(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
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
