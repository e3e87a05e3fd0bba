//! The speed loop shared by the baselines: PID on the time-indexed reference speed with the
//! reference acceleration as feedforward, and conditional integration against windup.
//!
//! With `e(t) = v_ref(t) - v` [m/s] and `a_ref(t) = dv_ref/dt` [m/s^2] (a central difference
//! of the reference over one feedback step),
//!
//! ```text
//! alpha_in = a_ref(t + t_pre) + k_p e + k_i I + k_d (e - e_prev) / dt,     I <- I + e dt
//! ```
//!
//! The preview `t_pre` compensates the first-order acceleration lag `1 / lambda_2` of the
//! car for a reference acceleration that ramps (a lag delays a ramp by its time constant).
//!
//! `I = integral of e dt` is the along-track position error of the car against the
//! time-indexed reference, so the integral term also pulls the car back to where the
//! reference is at time `t`. **Anti-windup** (conditional integration): `I` is not
//! integrated in a step whose command is beyond the acceleration box in the direction
//! `e` pushes it, and it is clamped to `±integral_limit`. The derivative term starts at
//! zero in the first step. All three baselines run this loop with the same
//! `[baseline.speed]` gains, so that a comparison differs in the lateral law only: a PI
//! loop at the default `k_d = 0`, a PID loop with `k_d > 0`.
//!
//! # Memory
//! Scalars only; nothing allocates.

use serde::{Deserialize, Serialize};

use crate::error::{SettingsError, non_negative, positive};

/// Gains of a speed loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpeedSettings {
    /// Proportional gain `k_p` [1/s]: acceleration per unit speed error. Default 1.0 (a
    /// speed-error time constant of 1 s, slow against the 0.4 s acceleration lag).
    pub kp: f64,
    /// Integral gain `k_i` [1/s^2]. Default 0.3 (measured with `k_p = 1` and `preview =
    /// 0.4` over `scenarios/lane_change.toml`, `double_lane_change.toml` and the evasive
    /// lane change among 0.1-1: it halves the along-track error of 0.1 and never
    /// saturates the acceleration box; larger `k_p` or `k_i` do).
    pub ki: f64,
    /// Derivative gain `k_d` \[-\]. Default 0 (the derivative of the speed error is the
    /// acceleration error, which the reference feedforward already supplies).
    pub kd: f64,
    /// Bound on the integral `|I|` \[m\]. Default 5.
    pub integral_limit: f64,
    /// Preview `t_pre` of the feedforward \[s\]: `a_ref` is taken at `t + t_pre`.
    /// Default 0.4, the time constant `1 / lambda_2` of the default acceleration lag,
    /// which the preview compensates for references whose acceleration ramps.
    pub preview: f64,
}

impl Default for SpeedSettings {
    fn default() -> Self {
        Self {
            kp: 1.0,
            ki: 0.3,
            kd: 0.0,
            integral_limit: 5.0,
            preview: 0.4,
        }
    }
}

impl SpeedSettings {
    /// Checks the gains; errors name `<section>.<field>`.
    pub fn validate(&self, section: &str) -> Result<(), SettingsError> {
        non_negative(format!("{section}.kp"), self.kp)?;
        non_negative(format!("{section}.ki"), self.ki)?;
        non_negative(format!("{section}.kd"), self.kd)?;
        positive(format!("{section}.integral_limit"), self.integral_limit)?;
        non_negative(format!("{section}.preview"), self.preview)
    }
}

/// A running speed loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedLoop {
    s: SpeedSettings,
    /// `I`, integral of the speed error \[m\].
    integral: f64,
    /// Previous error [m/s]; `None` before the first step.
    e_prev: Option<f64>,
}

impl SpeedLoop {
    /// A loop at rest.
    pub fn new(s: SpeedSettings) -> Self {
        Self {
            s,
            integral: 0.0,
            e_prev: None,
        }
    }

    /// The integral `I` \[m\].
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// The raw (unsaturated) acceleration command [m/s^2] for reference speed `v_ref`,
    /// reference acceleration `a_ref` and measured speed `v`, over a step `dt` \[s\];
    /// `[a_min, a_max]` is the box the command will be clipped to (for anti-windup).
    pub fn step(&mut self, v_ref: f64, a_ref: f64, v: f64, dt: f64, a_min: f64, a_max: f64) -> f64 {
        let e = v_ref - v;
        let d = match self.e_prev {
            Some(ep) if self.s.kd > 0.0 => self.s.kd * (e - ep) / dt,
            _ => 0.0,
        };
        self.e_prev = Some(e);
        let raw = a_ref + self.s.kp * e + self.s.ki * self.integral + d;
        let pushes_out = (raw > a_max && e > 0.0) || (raw < a_min && e < 0.0);
        if !pushes_out && e.is_finite() {
            let lim = self.s.integral_limit;
            self.integral = (self.integral + e * dt).clamp(-lim, lim);
        }
        raw
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sums of a few products of short decimals.
    const ARITH_TOL: f64 = 1e-12;

    #[test]
    fn pi_law_by_hand() {
        let mut l = SpeedLoop::new(SpeedSettings::default());
        // e = 2: 0.5 + 1.0 * 2 + 0.3 * 0 = 2.5; then I = 2 * 0.02 = 0.04.
        let a = l.step(20.0, 0.5, 18.0, 0.02, -4.0, 2.5);
        assert!((a - 2.5).abs() < ARITH_TOL);
        assert!((l.integral() - 0.04).abs() < ARITH_TOL);
        // Second step: 0.5 + 2 + 0.3 * 0.04 = 2.512 > 2.5 with e > 0: no integration.
        let a = l.step(20.0, 0.5, 18.0, 0.02, -4.0, 2.5);
        assert!((a - 2.512).abs() < ARITH_TOL);
        assert!((l.integral() - 0.04).abs() < ARITH_TOL);
    }
}
