//! Pacejka's magic formula for the lateral force of one axle (H. B. Pacejka, *Tire and
//! Vehicle Dynamics*, 3rd ed., Butterworth-Heinemann 2012, sec. 4.3.2), without shifts,
//! camber or load-dependent coefficients:
//!
//! ```text
//! F_y(alpha, F_z) = D sin(C atan(B alpha - E (B alpha - atan(B alpha))))    [N]
//! D = mu F_z                                                                 (peak force)
//! C_alpha = dF_y/dalpha at alpha = 0 = B C D                                 (cornering stiffness)
//! ```
//!
//! `alpha` is the slip angle \[rad\] (positive alpha gives positive `F_y`, towards the
//! wheel's left), `F_z` the axle's normal load \[N\], `mu` the road friction coefficient.
//! `B` is the stiffness factor [1/rad], `C` the shape factor and `E` the curvature factor.
//! For `1 < C < 2` the force peaks at exactly `D` where `C atan(phi) = pi/2`, and falls to
//! `D sin(C pi/2)` in full sliding.

use serde::{Deserialize, Serialize};

use mptrack::error::{SettingsError, positive};

/// Cornering stiffness per unit load `K_y / F_z` [1/rad] of the BMW 320i tyre of the
/// CommonRoad vehicle models (vehicle ID 2; its PAC2002 coefficient `p_ky1 = -21.92`, from
/// the ADAMS tyre handbook; CommonRoad's single-track model uses `C_S = -p_ky1 / p_dy1`).
pub const BMW_320I_KY_PER_FZ: f64 = 21.92;
/// Shape factor `C` of the same tyre (`p_cy1 = 1.3507`).
pub const BMW_320I_C: f64 = 1.3507;
/// Lateral friction coefficient `mu` of the same tyre (`p_dy1 = 1.0489`).
pub const BMW_320I_MU: f64 = 1.0489;
/// Curvature factor `E` of the same tyre at its nominal load (`p_ey1 = -0.0074722`).
pub const BMW_320I_E: f64 = -0.0074722;

/// The magic-formula coefficients `B, C, E` of one axle; `D = mu F_z` comes from the road
/// friction and the axle load (module doc).
///
/// The default is the BMW 320i tyre of the CommonRoad vehicle models (vehicle ID 2):
/// `C = 1.3507`, `E = -0.0074722`, and `B = K_y / (F_z C mu) = 21.92 / (1.3507 * 1.0489)
/// = 15.47` 1/rad, so that `B C D = 21.92 F_z` at its friction `mu = 1.0489`: the
/// cornering stiffness of CommonRoad's single-track model. Slip angle at the peak force:
/// 0.151 rad (8.6°).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MagicFormula {
    /// Stiffness factor `B` [1/rad]. Default 15.47 (see the type's doc).
    pub b: f64,
    /// Shape factor `C` [-], in (0, 2). Default 1.3507.
    pub c: f64,
    /// Curvature factor `E` [-], at most 1. Default -0.0074722.
    pub e: f64,
}

impl Default for MagicFormula {
    fn default() -> Self {
        Self {
            b: BMW_320I_KY_PER_FZ / (BMW_320I_C * BMW_320I_MU),
            c: BMW_320I_C,
            e: BMW_320I_E,
        }
    }
}

impl MagicFormula {
    /// Lateral force `F_y` \[N\] at slip angle `alpha` \[rad\] and peak force `d = mu F_z` \[N\].
    pub fn force(&self, alpha: f64, d: f64) -> f64 {
        let ba = self.b * alpha;
        d * (self.c * (ba - self.e * (ba - ba.atan())).atan()).sin()
    }

    /// Cornering stiffness `C_alpha = B C D` [N/rad] at peak force `d = mu F_z` \[N\].
    pub fn cornering_stiffness(&self, d: f64) -> f64 {
        self.b * self.c * d
    }

    /// Checks the coefficients; the error names the field as `<prefix>.<field>`.
    pub fn validate(&self, prefix: &str) -> Result<(), SettingsError> {
        positive(format!("{prefix}.b"), self.b)?;
        positive(format!("{prefix}.c"), self.c)?;
        if self.c >= 2.0 {
            return Err(SettingsError::new(
                format!("{prefix}.c"),
                format!(
                    "must be below 2 (else the force changes sign at large slip), got {}",
                    self.c
                ),
            ));
        }
        if !(self.e.is_finite() && self.e <= 1.0) {
            return Err(SettingsError::new(
                format!("{prefix}.e"),
                format!("must be finite and at most 1, got {}", self.e),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rounding of a handful of elementary functions, relative to the force.
    const FORCE_TOL: f64 = 1e-12;
    /// Central difference with `h = 1e-6`: truncation `h^2 |F'''| / 6` with
    /// `|F'''| ~ C_alpha B^2 (1 + E) ~ 2e7 N/rad^3` at `D = 5000 N` is ~3e-6 N/rad, rounding
    /// `eps D / h ~ 1e-6` N/rad.
    const SLOPE_TOL: f64 = 1e-4;
    /// At `alpha = 1e6` rad, `phi ~ B alpha (1 - E) ~ 1.6e7`, so `C atan(phi)` is within
    /// `C / phi ~ 1e-7` of `C pi / 2`: the force within `1e-7 D` of the sliding value.
    const SLIDING_TOL: f64 = 1e-6;

    #[test]
    fn slope_at_zero_is_bcd_and_peak_is_d() {
        let t = MagicFormula::default();
        let d = 5000.0;
        let h = 1e-6;
        let slope = (t.force(h, d) - t.force(-h, d)) / (2.0 * h);
        let c_alpha = t.cornering_stiffness(d);
        assert!((slope - c_alpha).abs() < SLOPE_TOL, "{slope} vs {c_alpha}");
        assert!((c_alpha / (BMW_320I_KY_PER_FZ * d / BMW_320I_MU) - 1.0).abs() < FORCE_TOL);
        // Peak where C atan(phi) = pi/2: phi* = tan(pi / (2 C)); solve phi(alpha) = phi* by
        // bisection (phi is increasing in alpha for E <= 1).
        let phi_star = (std::f64::consts::FRAC_PI_2 / t.c).tan();
        let phi = |a: f64| {
            let ba = t.b * a;
            ba - t.e * (ba - ba.atan())
        };
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if phi(mid) < phi_star {
                lo = mid
            } else {
                hi = mid
            }
        }
        assert!((t.force(lo, d) - d).abs() < FORCE_TOL * d);
        assert!((0.14..0.16).contains(&lo), "peak slip {lo}");
        // Odd in alpha; sliding force D sin(C pi / 2).
        assert_eq!(t.force(-0.1, d), -t.force(0.1, d));
        let sliding = d * (t.c * std::f64::consts::FRAC_PI_2).sin();
        assert!((t.force(1e6, d) - sliding).abs() < SLIDING_TOL * d);
    }

    #[test]
    fn validate_names_the_field() {
        let bad = MagicFormula {
            c: 2.5,
            ..Default::default()
        };
        assert_eq!(bad.validate("p.t").unwrap_err().field, "p.t.c");
        let bad = MagicFormula {
            e: 1.5,
            ..Default::default()
        };
        assert_eq!(bad.validate("p.t").unwrap_err().field, "p.t.e");
        let bad = MagicFormula {
            b: 0.0,
            ..Default::default()
        };
        assert_eq!(bad.validate("p.t").unwrap_err().field, "p.t.b");
    }
}
