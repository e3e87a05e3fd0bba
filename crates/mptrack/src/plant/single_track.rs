//! The dynamic single-track ("bicycle") plant: lateral and yaw dynamics with a
//! magic-formula tyre per axle ([`super::tyre`]), quasi-static longitudinal load transfer
//! and a friction ellipse, on the same actuators and powertrain as the kinematic plant.
//!
//! State (SI units, radians): the kinematic plant's `z = [s, y, theta, delta, v, a_r]`
//! extended by the body-frame lateral velocity of the centre of gravity `v_y` and the yaw
//! rate `r`. `s, y, theta` stay the **rear-axle** pose in the world frame and `v` is the
//! body-frame longitudinal velocity `v_x` (the same at every point of the rigid body, so
//! also at the rear axle). `l_f, l_r` are the distances of the CG to the front and rear
//! axles, `L = l_f + l_r`, `h` the CG height, `I_z` the yaw inertia.
//!
//! ```text
//! F      = clamp(F(a_r, v), ±mu m g)                  powertrain/brake force at the tyres
//! a_x    = (F - F_aero(v) - F_roll) / m               quasi-static longitudinal acceleration
//! F_zf   = m (g l_r - a_x h) / L,  F_zr = m (g l_f + a_x h) / L      (each clamped >= 0)
//! F_xi   = F F_zi / (F_zf + F_zr)                     ideal (load-proportional) split
//! k      = sqrt(1 - (F / (mu m g))^2)                 friction ellipse, same on both axles
//! alpha_f = delta - atan2(v_y + l_f r, v),  alpha_r = -atan2(v_y - l_r r, v)
//! F_yi   = k MF_i(alpha_i, D = mu F_zi)               (magic formula per axle)
//!
//! v'   = (F_xf cos(delta) - F_yf sin(delta) + F_xr - F_aero(v) - F_roll) / m + r v_y
//! v_y' = (F_xf sin(delta) + F_yf cos(delta) + F_yr) / m - r v
//! r'   = (l_f (F_xf sin(delta) + F_yf cos(delta)) - l_r F_yr) / I_z
//! s'   = v cos(theta) - v_yr sin(theta),  y' = v sin(theta) + v_yr cos(theta),  theta' = r
//!        with v_yr = v_y - l_r r, the lateral velocity of the rear axle
//! delta', a_r'  exactly as in the kinematic plant (steering lag, rate and angle limits,
//!        acceleration-request lag)
//! ```
//!
//! Simplifications, all deliberate: one tyre per axle (no lateral load transfer, no
//! camber, no relaxation length); the longitudinal force is split between the axles in
//! proportion to their load (the ideal brake distribution an EBD approximates; for traction
//! it treats the car as all-wheel drive), so both axles use the same share
//! `|F| / (mu m g)` of their friction and the ellipse factor `k` is the same on both; the
//! longitudinal force is taken as commanded (no wheel-slip dynamics) but clipped at the road's
//! `mu m g` (inactive at the defaults, where 4 and 8 m/s^2 are below `mu g = 10.3` m/s^2);
//! the load transfer uses `a_x` from the force balance along the body axis, without the small
//! tyre-drag and `r v_y` terms, which keeps it explicit (no algebraic loop).
//!
//! **Low speed.** The slip angles are singular at `v -> 0`. Below `blend_speed_low` the
//! plant uses the kinematic equations (rear-axle velocity along the heading, `theta' = v
//! tan(delta) / L`) and pulls `v_y, r` onto their kinematic values `r_k = v tan(delta) / L`,
//! `v_yk = l_r r_k` (following their derivatives, plus a relaxation with time constant
//! [`KINEMATIC_RELAXATION_TIME`]); above `blend_speed_high` it is purely dynamic; in between
//! the derivatives are blended with the weight `w = 3 t^2 - 2 t^3`,
//! `t = (v - v_low) / (v_high - v_low)`. So standstill and start-up behave exactly like the
//! kinematic plant.
//!
//! **What is measured.** [`super::Plant::state`] reports `[s, y, theta, delta, v, alpha]`
//! with the rear-axle pose, `v = v_x` and `alpha = v'` (the derivative of the reported
//! speed, so eq. 2e `v' = alpha` holds for the measurement). With slip the rear axle also
//! moves sideways at `v_yr = -v tan(alpha_r)`: its speed is `sqrt(v^2 + v_yr^2)` and its
//! course is `theta + atan(v_yr / v)`; the paper's model assumes `v_yr = 0`, so `v_yr` is
//! what the controller sees as model error. An accelerometer would read `v' - r v_y`.

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use super::tyre::MagicFormula;
use super::{A_R, GRAVITY, PlantParams};
use crate::error::{SettingsError, non_negative, positive};
use crate::model::{Input, idx};

/// The single-track state `[s, y, theta, delta, v, a_r, v_y, r]`
/// (m, m, rad, rad, m/s, m/s^2, m/s, rad/s).
pub type SingleTrackState = SVector<f64, 8>;
/// Index of the CG lateral velocity `v_y` in [`SingleTrackState`].
pub const V_Y: usize = 6;
/// Index of the yaw rate `r` in [`SingleTrackState`].
pub const R: usize = 7;

/// Time constant \[s\] with which `v_y, r` relax onto their kinematic values below the blend
/// speed: short against the manoeuvre (seconds), long against the 1 ms RK4 step
/// (`h / tau = 0.02`, far inside RK4's stability region).
pub const KINEMATIC_RELAXATION_TIME: f64 = 0.05;

/// Wheelbase of the CommonRoad BMW 320i (vehicle ID 2) \[m\]: `a + b = 1.1562 + 1.4227`.
const BMW_320I_WHEELBASE: f64 = 2.5789;
/// CG to front axle of the same car \[m\] (`a = 3.793293 ft`).
const BMW_320I_LF: f64 = 1.1562;

/// Parameters of the single-track plant (`[plant.single_track]`), used when
/// `plant.model = "single_track"`.
///
/// Sources: the BMW 320i of the CommonRoad vehicle models (M. Althoff, M. Koschi,
/// S. Manzinger, "CommonRoad: Composable benchmarks for motion planning on roads", IEEE IV
/// 2017; vehicle ID 2, its `parameters_vehicle2`): mass 1093.3 kg, `I_z = 1791.6 kg m^2`,
/// `a = l_f = 1.1562 m`, `b = l_r = 1.4227 m`, CG height 0.5749 m, tyre as in
/// [`MagicFormula::default`]. This plant keeps its own mass (1600 kg) and wheelbase (2.8 m,
/// the prediction model's), so the BMW's ratios are carried over: `l_f / L = 0.4483` and the
/// radius of gyration scaled with the wheelbase, `I_z = m (1791.6 / 1093.3) (L / 2.5789)^2`.
/// That keeps the dynamic index `I_z / (m l_f l_r) = 1.00` of the BMW, typical of sedans
/// (T. D. Gillespie, *Fundamentals of Vehicle Dynamics*, SAE 1992, ch. 6).
///
/// With the same normalised tyre on both axles the cornering stiffnesses are proportional
/// to the axle loads, so the default car is **neutral steer** (understeer gradient
/// `K = m / L (l_r / C_af - l_f / C_ar) = 0`), as is CommonRoad's single-track model of this
/// car; a smaller front `b` makes it understeer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SingleTrackParams {
    /// Distance `l_f` from the CG to the front axle \[m\], in (0, `plant.wheelbase`); `l_r =
    /// L - l_f`. Default 1.2553 (`0.4483 L`, the BMW 320i's ratio).
    pub cg_to_front_axle: f64,
    /// Yaw moment of inertia `I_z` [kg m^2]. Default 3093 (type doc).
    pub yaw_inertia: f64,
    /// CG height `h` above the road \[m\], for the longitudinal load transfer. Default 0.5749
    /// (the BMW 320i's).
    pub cg_height: f64,
    /// Road friction coefficient `mu` [-]; the peak tyre force is `D = mu F_z`. Default
    /// 1.0489 (the BMW 320i tyre's `p_dy1`, dry asphalt).
    pub friction: f64,
    /// Magic-formula coefficients of the front axle (`[plant.single_track.front_tyre]`).
    pub front_tyre: MagicFormula,
    /// Magic-formula coefficients of the rear axle (`[plant.single_track.rear_tyre]`).
    pub rear_tyre: MagicFormula,
    /// Speed \[m/s\] below which the plant is kinematic. Default 1.0: at 1 m/s the stiffest
    /// lateral mode, `(C_af + C_ar) / (m v) ~ 215` 1/s, is `0.2 / h` at the 1 ms step.
    pub blend_speed_low: f64,
    /// Speed \[m/s\] above which the plant is purely dynamic. Default 3.0.
    pub blend_speed_high: f64,
}

impl Default for SingleTrackParams {
    fn default() -> Self {
        let (m, wheelbase) = (1600.0, 2.8);
        let gyration_sq = 1791.6 / 1093.3 * (wheelbase / BMW_320I_WHEELBASE).powi(2);
        Self {
            cg_to_front_axle: wheelbase * BMW_320I_LF / BMW_320I_WHEELBASE,
            yaw_inertia: m * gyration_sq,
            cg_height: 0.5749,
            friction: super::tyre::BMW_320I_MU,
            front_tyre: MagicFormula::default(),
            rear_tyre: MagicFormula::default(),
            blend_speed_low: 1.0,
            blend_speed_high: 3.0,
        }
    }
}

impl SingleTrackParams {
    /// Checks every parameter against the plant's `wheelbase`; the error names the field as
    /// `plant.single_track.<field>`.
    pub fn validate(&self, wheelbase: f64) -> Result<(), SettingsError> {
        positive("plant.single_track.cg_to_front_axle", self.cg_to_front_axle)?;
        if self.cg_to_front_axle >= wheelbase {
            return Err(SettingsError::new(
                "plant.single_track.cg_to_front_axle",
                format!(
                    "must be below plant.wheelbase = {wheelbase} m, got {}",
                    self.cg_to_front_axle
                ),
            ));
        }
        positive("plant.single_track.yaw_inertia", self.yaw_inertia)?;
        non_negative("plant.single_track.cg_height", self.cg_height)?;
        positive("plant.single_track.friction", self.friction)?;
        self.front_tyre.validate("plant.single_track.front_tyre")?;
        self.rear_tyre.validate("plant.single_track.rear_tyre")?;
        positive("plant.single_track.blend_speed_low", self.blend_speed_low)?;
        positive("plant.single_track.blend_speed_high", self.blend_speed_high)?;
        if self.blend_speed_high <= self.blend_speed_low {
            return Err(SettingsError::new(
                "plant.single_track.blend_speed_high",
                format!(
                    "must exceed plant.single_track.blend_speed_low = {} m/s, got {}",
                    self.blend_speed_low, self.blend_speed_high
                ),
            ));
        }
        Ok(())
    }

    /// Weight `w` of the dynamic model at speed `v` (module doc): 0 below
    /// `blend_speed_low`, 1 above `blend_speed_high`, a cubic smoothstep in between.
    pub fn blend_weight(&self, v: f64) -> f64 {
        let t = ((v - self.blend_speed_low) / (self.blend_speed_high - self.blend_speed_low))
            .clamp(0.0, 1.0);
        t * t * (3.0 - 2.0 * t)
    }
}

/// One evaluation of the tyre model at a state (module doc), for logging and tests.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxleForces {
    /// Front slip angle `alpha_f` \[rad\].
    pub alpha_f: f64,
    /// Rear slip angle `alpha_r` \[rad\].
    pub alpha_r: f64,
    /// Front normal load `F_zf` \[N\].
    pub fz_f: f64,
    /// Rear normal load `F_zr` \[N\].
    pub fz_r: f64,
    /// Front longitudinal force `F_xf` \[N\] (wheel frame).
    pub fx_f: f64,
    /// Rear longitudinal force `F_xr` \[N\].
    pub fx_r: f64,
    /// Front lateral force `F_yf` \[N\] (wheel frame).
    pub fy_f: f64,
    /// Rear lateral force `F_yr` \[N\].
    pub fy_r: f64,
}

/// The longitudinal tyre force `F = clamp(F(a_r, v), ±mu m g)` \[N\].
fn tyre_force(p: &PlantParams, a_r: f64, v: f64) -> f64 {
    let f_max = p.single_track.friction * p.mass * GRAVITY;
    p.actuator_force(a_r, v).clamp(-f_max, f_max)
}

/// The axle forces at state `z`; needs `v > 0`.
pub(crate) fn axle_forces(p: &PlantParams, z: &SingleTrackState) -> AxleForces {
    let st = &p.single_track;
    let (m, wheelbase, mu) = (p.mass, p.wheelbase, st.friction);
    let (lf, lr) = (st.cg_to_front_axle, wheelbase - st.cg_to_front_axle);
    let (delta, v, v_y, r) = (z[idx::DELTA], z[idx::V], z[V_Y], z[R]);
    let f = tyre_force(p, z[A_R], v.max(0.0));
    let a_x = p.net_accel(f, v);
    let fz_f = (m * (GRAVITY * lr - a_x * st.cg_height) / wheelbase).max(0.0);
    let fz_r = (m * (GRAVITY * lf + a_x * st.cg_height) / wheelbase).max(0.0);
    let share = f / (fz_f + fz_r);
    let usage = f / (mu * m * GRAVITY);
    let ellipse = (1.0 - usage * usage).max(0.0).sqrt();
    let alpha_f = delta - (v_y + lf * r).atan2(v);
    let alpha_r = -(v_y - lr * r).atan2(v);
    AxleForces {
        alpha_f,
        alpha_r,
        fz_f,
        fz_r,
        fx_f: share * fz_f,
        fx_r: share * fz_r,
        fy_f: ellipse * st.front_tyre.force(alpha_f, mu * fz_f),
        fy_r: ellipse * st.rear_tyre.force(alpha_r, mu * fz_r),
    }
}

/// The kinematic values `(v_yk, r_k) = (l_r r_k, v tan(delta) / L)` of the lateral states.
pub(crate) fn kinematic_lateral(p: &PlantParams, v: f64, delta: f64) -> (f64, f64) {
    let r = v * delta.tan() / p.wheelbase;
    ((p.wheelbase - p.single_track.cg_to_front_axle) * r, r)
}

/// The right-hand side below `blend_speed_low` (module doc).
fn kinematic(p: &PlantParams, z: &SingleTrackState, u: &Input) -> SingleTrackState {
    let (theta, delta) = (z[idx::THETA], z[idx::DELTA]);
    let v = z[idx::V].max(0.0);
    let (d_rate, a_rate) = p.actuator_rates(delta, z[A_R], u);
    let a = p.net_accel(tyre_force(p, z[A_R], v), z[idx::V]);
    let (v_yk, r_k) = kinematic_lateral(p, v, delta);
    let (tan_d, cos_d) = (delta.tan(), delta.cos());
    let r_k_dot = (a * tan_d + v * d_rate / (cos_d * cos_d)) / p.wheelbase;
    let lr = p.wheelbase - p.single_track.cg_to_front_axle;
    let (st, ct) = theta.sin_cos();
    SingleTrackState::from([
        v * ct,
        v * st,
        r_k,
        d_rate,
        a,
        a_rate,
        lr * r_k_dot + (v_yk - z[V_Y]) / KINEMATIC_RELAXATION_TIME,
        r_k_dot + (r_k - z[R]) / KINEMATIC_RELAXATION_TIME,
    ])
}

/// The dynamic right-hand side (module doc); needs `v > 0`.
fn dynamic(p: &PlantParams, z: &SingleTrackState, u: &Input) -> SingleTrackState {
    let st = &p.single_track;
    let (lf, lr) = (st.cg_to_front_axle, p.wheelbase - st.cg_to_front_axle);
    let (theta, delta, v, v_y, r) = (z[idx::THETA], z[idx::DELTA], z[idx::V], z[V_Y], z[R]);
    let (d_rate, a_rate) = p.actuator_rates(delta, z[A_R], u);
    let f = axle_forces(p, z);
    let (sd, cd) = delta.sin_cos();
    let front_lateral = f.fx_f * sd + f.fy_f * cd;
    let body_x = f.fx_f * cd - f.fy_f * sd + f.fx_r - p.aero_force(v) - p.rolling_force();
    let v_yr = v_y - lr * r;
    let (s_th, c_th) = theta.sin_cos();
    SingleTrackState::from([
        v * c_th - v_yr * s_th,
        v * s_th + v_yr * c_th,
        r,
        d_rate,
        body_x / p.mass + r * v_y,
        a_rate,
        (front_lateral + f.fy_r) / p.mass - r * v,
        (lf * front_lateral - lr * f.fy_r) / st.yaw_inertia,
    ])
}

/// The blended right-hand side `z' = (1 - w) f_kin + w f_dyn` (module doc).
pub(crate) fn derivative(p: &PlantParams, z: &SingleTrackState, u: &Input) -> SingleTrackState {
    let w = p.single_track.blend_weight(z[idx::V]);
    if w >= 1.0 {
        return dynamic(p, z, u);
    }
    let k = kinematic(p, z, u);
    if w <= 0.0 {
        return k;
    }
    k + (dynamic(p, z, u) - k) * w
}
