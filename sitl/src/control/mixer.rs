//! Mixer (PX4 control allocation for a quad X): collective thrust and body torques -> rotor
//! speed commands, with saturation handling.
//!
//! Priority when the motors cannot give everything: roll and pitch first (they keep the vehicle
//! upright), then collective thrust (shifted, as PX4's airmode does, to make room for them),
//! then yaw, which is scaled down to whatever headroom is left.

use crate::contract::geometry::Vec3;
use crate::dynamics::{VehicleConfig, MOTOR_X, MOTOR_Y, MOTOR_YAW};

/// The mixer for one airframe.
#[derive(Debug, Clone)]
pub struct Mixer {
    max_thrust_n: f64,
    inv_kf: f64,
    inv_arm_xy: f64,
    /// kf / km: thrust per unit of yaw torque.
    inv_yaw_arm: f64,
}

/// Rotor speed commands and whether the mixer had to cut something.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MixerOutput {
    /// Rotor speed commands, rad/s, PX4 motor order.
    pub motor_radps: [f64; 4],
    /// True when roll, pitch or yaw torque could not be fully delivered.
    pub saturated: bool,
}

impl Mixer {
    pub fn new(v: &VehicleConfig) -> Self {
        Self {
            max_thrust_n: v.max_motor_thrust_n(),
            inv_kf: 1.0 / v.thrust_coeff_n_per_radps2,
            inv_arm_xy: std::f64::consts::SQRT_2 / v.arm_length_m,
            inv_yaw_arm: v.thrust_coeff_n_per_radps2 / v.torque_coeff_nm_per_radps2,
        }
    }

    /// Allocates `thrust_n` (collective) and `torque_frd_nm` to the four rotors.
    pub fn mix(&self, thrust_n: f64, torque_frd_nm: &Vec3) -> MixerOutput {
        let fmax = self.max_thrust_n;
        // Per-motor thrust split: f_i = T/4 + (r_i tau_x + p_i tau_y)/(4a) + y_i tau_z k_f/(4 k_m),
        // the exact inverse of the dynamics' allocation (the columns are orthogonal).
        let mut rp = [0.0; 4];
        let mut yw = [0.0; 4];
        for i in 0..4 {
            rp[i] = (-MOTOR_Y[i] * torque_frd_nm.x + MOTOR_X[i] * torque_frd_nm.y)
                * self.inv_arm_xy
                / 4.0;
            yw[i] = MOTOR_YAW[i] * torque_frd_nm.z * self.inv_yaw_arm / 4.0;
        }
        let mut saturated = false;
        // Roll/pitch must fit in [0, fmax] on their own, or they are scaled.
        let (lo, hi) = min_max(&rp);
        if hi - lo > fmax {
            let s = fmax / (hi - lo);
            rp.iter_mut().for_each(|v| *v *= s);
            saturated = true;
        }
        let (lo, hi) = min_max(&rp);
        // Shift the collective so roll/pitch fit. After the scaling above hi - lo may exceed
        // fmax by a rounding error: the upper bound never goes below the lower one.
        let c_want = thrust_n / 4.0;
        let c = c_want.clamp(-lo, (fmax - hi).max(-lo));
        // Yaw scaled to the headroom left.
        let mut s_yaw: f64 = 1.0;
        for i in 0..4 {
            let base = c + rp[i];
            let y = yw[i];
            if base + y > fmax {
                s_yaw = s_yaw.min((fmax - base) / y);
            } else if base + y < 0.0 {
                s_yaw = s_yaw.min(-base / y);
            }
        }
        let s_yaw = s_yaw.clamp(0.0, 1.0);
        if s_yaw < 1.0 {
            saturated = true;
        }
        let mut motor_radps = [0.0; 4];
        for i in 0..4 {
            let f = (c + rp[i] + s_yaw * yw[i]).clamp(0.0, fmax);
            motor_radps[i] = (f * self.inv_kf).sqrt();
        }
        MixerOutput {
            motor_radps,
            saturated,
        }
    }
}

fn min_max(v: &[f64; 4]) -> (f64, f64) {
    v.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn thrusts(v: &VehicleConfig, o: &MixerOutput) -> [f64; 4] {
        o.motor_radps.map(|w| v.thrust_coeff_n_per_radps2 * w * w)
    }

    #[test]
    fn unsaturated_mix_is_exact_inverse() {
        // GIVEN hover thrust and small torques
        let v = VehicleConfig::default();
        let m = Mixer::new(&v);
        let tau = Vec3::new(0.05, -0.03, 0.01);
        let o = m.mix(15.0, &tau);
        let f = thrusts(&v, &o);
        // THEN the motors give back exactly the thrust and torques asked for
        let a = v.arm_length_m / std::f64::consts::SQRT_2;
        let tx: f64 = (0..4).map(|i| -MOTOR_Y[i] * f[i] * a).sum();
        let ty: f64 = (0..4).map(|i| MOTOR_X[i] * f[i] * a).sum();
        let tz: f64 = (0..4).map(|i| MOTOR_YAW[i] * f[i]).sum::<f64>()
            * v.torque_coeff_nm_per_radps2
            / v.thrust_coeff_n_per_radps2;
        assert!(!o.saturated);
        assert!((f.iter().sum::<f64>() - 15.0).abs() < 1e-9);
        assert!(
            (tx - tau.x).abs() < 1e-9 && (ty - tau.y).abs() < 1e-9 && (tz - tau.z).abs() < 1e-9
        );
    }

    #[test]
    fn saturated_yaw_is_cut_before_roll() {
        // GIVEN a demand for full roll and a huge yaw at hover thrust
        let v = VehicleConfig::default();
        let m = Mixer::new(&v);
        let o = m.mix(15.0, &Vec3::new(0.8, 0.0, 5.0));
        let f = thrusts(&v, &o);
        // THEN every motor is in range, it reports saturation and roll keeps its sign
        let a = v.arm_length_m / std::f64::consts::SQRT_2;
        let tx: f64 = (0..4).map(|i| -MOTOR_Y[i] * f[i] * a).sum();
        assert!(o.saturated);
        assert!(f
            .iter()
            .all(|&x| (-1e-9..=v.max_motor_thrust_n() + 1e-9).contains(&x)));
        assert!((tx - 0.8).abs() < 1e-6, "{tx}");
    }

    #[test]
    fn a_roll_and_pitch_demand_past_the_motors_never_panics_at_the_rounding_edge() {
        // GIVEN roll/pitch torques far past what the motors can give (scaled down to fit),
        // over many magnitudes and thrusts (a cruise flight's hard braking met one whose
        // scaled spread exceeded the motors' range by a rounding error)
        let v = VehicleConfig::default();
        let m = Mixer::new(&v);
        for k in 1..400 {
            let t = 0.37 * k as f64;
            for thrust in [0.0, 5.0, 15.0, 33.0, 40.0] {
                let o = m.mix(thrust, &Vec3::new(t, -0.71 * t, 0.3));
                // THEN every motor command is finite and in range
                assert!(o.motor_radps.iter().all(|w| w.is_finite() && *w >= 0.0));
            }
        }
    }
}
