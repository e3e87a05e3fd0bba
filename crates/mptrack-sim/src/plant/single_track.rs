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
//! a_x    = (F_xf cos(delta) - F_yf sin(delta) + F_xr - F_aero(v) - F_roll) / m
//!                                                     body-axis acceleration of the CG
//! F_zf   = m (g l_r - a_x h) / L,  F_zr = m (g l_f + a_x h) / L      (quasi-static, >= 0)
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
//! the load transfer is quasi-static (no pitch dynamics), and since `a_x` depends on the
//! loads through `F_yf`, one fixed-point pass resolves it, which keeps the right-hand side
//! explicit.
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
use mptrack::error::{SettingsError, non_negative, positive};
use mptrack::model::{Input, idx};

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
    /// Yaw moment of inertia `I_z` [kg m^2]. Default 3091 (type doc).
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
        mptrack::error::in_range(
            "plant.single_track.cg_height",
            self.cg_height,
            0.0,
            super::MAX_CG_HEIGHT,
        )?;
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

/// The axle forces at state `z`; needs `v > 0`. The load transfer uses the body-axis
/// acceleration `a_x = (F_xf cos(delta) - F_yf sin(delta) + F_xr - F_aero - F_roll) / m`,
/// which depends on the loads through `F_yf`: one fixed-point pass from the loads at
/// `a_x0 = (F - F_aero - F_roll) / m` (module doc). The pass's loop gain is about
/// `(F_yf / F_zf) sin(delta) h / L < 0.05`, so the residual is under 5 % of the tyre-drag
/// term `F_yf sin(delta) / m`.
pub(crate) fn axle_forces(p: &PlantParams, z: &SingleTrackState) -> AxleForces {
    let v = z[idx::V];
    let f = tyre_force(p, z[A_R], v.max(0.0));
    let first = forces_at(p, z, f, p.net_accel(f, v));
    let (sd, cd) = z[idx::DELTA].sin_cos();
    let body_x = first.fx_f * cd - first.fy_f * sd + first.fx_r;
    let a_x = (body_x - p.aero_force(v) - p.rolling_force()) / p.mass;
    forces_at(p, z, f, a_x)
}

/// The axle forces at state `z` for the longitudinal tyre force `f` \[N\] and the load
/// transfer of the acceleration `a_x` [m/s^2] (module doc).
fn forces_at(p: &PlantParams, z: &SingleTrackState, f: f64, a_x: f64) -> AxleForces {
    let st = &p.single_track;
    let (m, wheelbase, mu) = (p.mass, p.wheelbase, st.friction);
    let (lf, lr) = (st.cg_to_front_axle, wheelbase - st.cg_to_front_axle);
    let (delta, v, v_y, r) = (z[idx::DELTA], z[idx::V], z[V_Y], z[R]);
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
    let r = v / p.wheelbase * delta.tan();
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{Plant, PlantModel};
    use mptrack::model::State;

    /// Control interval of the tests \[s\] (the simulator's TVLQR rate).
    const DT: f64 = 0.02;
    /// How far below the steady-state friction limit the ramp's peak may stay: the magic
    /// formula is within 0.3 % of `D` over +-0.02 rad around its peak slip, and the ramp
    /// (0.015 rad/s of steering) passes that in ~1 s, slowly against the ~0.05 s lateral
    /// modes; 1 % covers both.
    const SATURATION_SHORTFALL: f64 = 0.01;
    /// Gain of the tests' proportional speed hold [1/s].
    const SPEED_GAIN: f64 = 2.0;

    fn single_track(st: SingleTrackParams) -> PlantParams {
        PlantParams {
            model: PlantModel::SingleTrack,
            single_track: st,
            ..Default::default()
        }
    }

    /// The default car with a front axle of `factor` times the stiffness: it understeers.
    fn understeering(factor: f64) -> SingleTrackParams {
        let mut st = SingleTrackParams::default();
        st.front_tyre.b *= factor;
        st
    }

    /// Acceleration command that holds `v_ref` against the resistances (P control).
    fn hold_speed(p: &Plant, v_ref: f64) -> f64 {
        let params = p.params();
        let v = p.internal_state()[idx::V];
        (params.aero_force(v) + params.rolling_force()) / params.mass + SPEED_GAIN * (v_ref - v)
    }

    /// Cornering stiffnesses `(C_af, C_ar)` [N/rad] at the plant's current axle loads.
    fn stiffnesses(p: &Plant) -> (f64, f64) {
        let st = &p.params().single_track;
        let f = p.axle_forces().unwrap();
        (
            st.front_tyre.cornering_stiffness(st.friction * f.fz_f),
            st.rear_tyre.cornering_stiffness(st.friction * f.fz_r),
        )
    }

    /// Runs a steady turn at `v` with the steering command `delta_in` for `t_end` seconds.
    fn steady_turn(params: PlantParams, v: f64, delta_in: f64, t_end: f64) -> Plant {
        let mut p = Plant::new(params, &State::new(0.0, 0.0, 0.0, 0.0, v, 0.0)).unwrap();
        for _ in 0..(t_end / DT).round() as usize {
            let u = Input::new(delta_in, hold_speed(&p, v));
            p.advance(&u, DT);
        }
        p
    }

    /// Second-order terms the linear slip analysis leaves out, relative to the slip angle:
    /// the magic formula's cubic term `c_3 (B alpha)^2` with `c_3 = (1 + E) / 3 + C^2 / 6`
    /// (Taylor expansion of `sin(C atan(...))`), the `cos(delta)` of the front force
    /// (`delta^2 / 2`), and `atan(x) = x - x^3 / 3` in the slip definitions (`x^2 / 3`, `x`
    /// the slip angle or `delta`). Returns `sum_i (c_3 (B_i alpha_i)^2 + delta^2) alpha_i`
    /// plus the front drive force's share of the lateral load: `F_xf sin(delta)` relieves
    /// `F_yf`, moving `alpha_f` by `F_xf tan(delta) / C_af`.
    fn second_order_slip(p: &Plant, alpha: (f64, f64), delta: f64) -> f64 {
        let st = &p.params().single_track;
        let c3 = |t: &MagicFormula| (1.0 + t.e) / 3.0 + t.c * t.c / 6.0;
        let term = |t: &MagicFormula, a: f64| (c3(t) * (t.b * a).powi(2) + delta * delta) * a.abs();
        let drive = p.axle_forces().map_or(0.0, |f| {
            (f.fx_f * delta.tan()).abs() / st.front_tyre.cornering_stiffness(st.friction * f.fz_f)
        });
        term(&st.front_tyre, alpha.0) + term(&st.rear_tyre, alpha.1) + drive
    }

    #[test]
    fn default_geometry_follows_the_bmw_320i() {
        let st = SingleTrackParams::default();
        let (l, lf) = (2.8, st.cg_to_front_axle);
        // l_f / L and the dynamic index I_z / (m l_f l_r) of CommonRoad's vehicle 2.
        assert!((lf / l - 1.1562 / 2.5789).abs() < 1e-12);
        let index = st.yaw_inertia / (1600.0 * lf * (l - lf));
        let bmw_index = 1791.6 / (1093.3 * 1.1562 * 1.4227);
        assert!((index - bmw_index).abs() < 1e-12, "{index} vs {bmw_index}");
        assert!(st.validate(l).is_ok());
    }

    /// In a steady turn `v_y' = 0`, so the body-frame lateral acceleration
    /// `(F_xf sin(delta) + F_yf cos(delta) + F_yr) / m = v_y' + r v` equals `r v` (`v` is the
    /// body-frame longitudinal speed); the turn settles within a few lateral time constants
    /// (~0.05 s) of the 15 s run, leaving the integration's rounding (~1e-12).
    const STEADY_LAT_ACCEL_TOL: f64 = 1e-9;

    #[test]
    fn lateral_acceleration_is_r_v_in_a_steady_turn_and_not_the_kinematic_value() {
        // Aimed at 4 m/s^2 at 20 m/s: the tyres slip, so v^2 tan(delta) / L overstates it.
        let (v, a_aim) = (20.0, 4.0);
        let l = PlantParams::default().wheelbase;
        let delta_in = (l * a_aim / (v * v)).atan();
        let p = steady_turn(single_track(understeering(0.7)), v, delta_in, 15.0);
        let x = p.state();
        let a_y = p.lateral_acceleration();
        let v_r = x[idx::V] * p.yaw_rate();
        assert!(
            (a_y - v_r).abs() <= STEADY_LAT_ACCEL_TOL,
            "a_y {a_y} vs v r {v_r}"
        );
        let kinematic = x[idx::V] * x[idx::V] * x[idx::DELTA].tan() / l;
        assert!(
            kinematic - a_y > 0.05 * a_y,
            "understeer: a_y {a_y} should be well below the kinematic {kinematic}"
        );
        let kin = steady_turn(PlantParams::default(), v, delta_in, 15.0);
        let xk = kin.state();
        let expected = xk[idx::V] * xk[idx::V] * xk[idx::DELTA].tan() / l;
        assert_eq!(kin.lateral_acceleration(), expected);
    }

    #[test]
    fn small_lateral_acceleration_steady_turn_agrees_with_kinematic_plant() {
        // a_y = 0.5 m/s^2 at 10 m/s: R = 200 m.
        let (v, a_y) = (10.0, 0.5);
        let l = PlantParams::default().wheelbase;
        let delta_in = (l * a_y / (v * v)).atan();
        let kin = steady_turn(PlantParams::default(), v, delta_in, 15.0);
        for st in [SingleTrackParams::default(), understeering(0.7)] {
            let p = steady_turn(single_track(st), v, delta_in, 15.0);
            let x = p.state();
            let (c_af, c_ar) = stiffnesses(&p);
            // Predicted slip angles: each axle carries its yaw-balance share of m a_y, at
            // the reached a_y = v r (the understeering car turns less than aimed).
            let (m, lf) = (p.params().mass, st.cg_to_front_axle);
            let lr = l - lf;
            let a = x[idx::V] * p.yaw_rate();
            let alpha_f = m * lr / l * a / c_af;
            let alpha_r = m * lf / l * a / c_ar;
            let slack = second_order_slip(&p, (alpha_f, alpha_r), x[idx::DELTA]);
            // Yaw rate against the kinematic law at the same speed and steering angle:
            // L r / v = delta - (alpha_f - alpha_r) (small angles).
            let r_k = kinematic_lateral(p.params(), x[idx::V], x[idx::DELTA]).1;
            let dr = (p.yaw_rate() - r_k).abs();
            let bound_r = v / l * ((alpha_f - alpha_r).abs() + slack);
            assert!(dr <= bound_r, "yaw rate off by {dr} > {bound_r}");
            // Sideways slide of the rear axle: v_yr = -v tan(alpha_r).
            let slide = p.rear_lateral_velocity() + v * alpha_r;
            assert!(slide.abs() <= v * slack, "rear slide off by {slide}");
            // Same speed and steering to the speed loop's and the tyre drag's effect:
            // the drag F_yf sin(delta) ~ m a_y delta l_r / L costs v' / k_v in speed.
            let drag = m * a_y * delta_in * lr / l / m;
            assert!((x[idx::V] - kin.state()[idx::V]).abs() <= drag / SPEED_GAIN);
            assert_eq!(x[idx::DELTA], kin.state()[idx::DELTA]);
        }
    }

    #[test]
    fn gentle_slalom_agrees_with_kinematic_plant() {
        // Sine steer of 0.5 Hz at 15 m/s, peak lateral acceleration ~ 0.5 m/s^2.
        let (v, a_peak, f_hz) = (15.0, 0.5, 0.5);
        let base = PlantParams::default();
        let l = base.wheelbase;
        let omega = 2.0 * std::f64::consts::PI * f_hz;
        // Steering lag gain at omega: 1 / sqrt(1 + (omega / lambda_1)^2).
        let gain = 1.0 / (1.0 + (omega / base.steer_lag).powi(2)).sqrt();
        let amp = l * a_peak / (v * v) / gain;
        let st = SingleTrackParams::default();
        let x0 = State::new(0.0, 0.0, 0.0, 0.0, v, 0.0);
        let mut kin = Plant::new(base, &x0).unwrap();
        let mut dynp = Plant::new(single_track(st), &x0).unwrap();
        let (mut dtheta_max, mut dy_max, mut r_max) = (0.0_f64, 0.0_f64, 0.0_f64);
        let mut slide_max = 0.0_f64;
        for k in 0..(8.0 / DT) as usize {
            let t = k as f64 * DT;
            let d = amp * (omega * t).sin();
            kin.advance(&Input::new(d, hold_speed(&kin, v)), DT);
            dynp.advance(&Input::new(d, hold_speed(&dynp, v)), DT);
            let (a, b) = (kin.state(), dynp.state());
            dtheta_max = dtheta_max.max((a[idx::THETA] - b[idx::THETA]).abs());
            dy_max = dy_max.max((a[idx::Y] - b[idx::Y]).abs());
            r_max = r_max.max(dynp.yaw_rate().abs());
            slide_max = slide_max.max(dynp.rear_lateral_velocity().abs());
        }
        // From m a_y = F_yf + F_yr and I_z r' = l_f F_yf - l_r F_yr (small angles),
        // alpha_f - alpha_r = K a_y + I_z r' / L (1/C_af + 1/C_ar); the car is neutral
        // (K = 0), so theta - theta_k = v / L * int(alpha_f - alpha_r) = c (r - r(0)) with
        // c = v I_z / L^2 (1/C_af + 1/C_ar), and |r - r(0)| <= 2 max |r|.
        let (m, g, mu) = (base.mass, GRAVITY, st.friction);
        let lf = st.cg_to_front_axle;
        let lr = l - lf;
        let c_af = st.front_tyre.cornering_stiffness(mu * m * g * lr / l);
        let c_ar = st.rear_tyre.cornering_stiffness(mu * m * g * lf / l);
        let c = v * st.yaw_inertia / (l * l) * (1.0 / c_af + 1.0 / c_ar);
        let a_max = v * r_max;
        let alpha_r = (m * lf / l * a_max + st.yaw_inertia * omega * r_max / l) / c_ar;
        let alpha_f = (m * lr / l * a_max + st.yaw_inertia * omega * r_max / l) / c_af;
        let rel = 1.0 + second_order_slip(&dynp, (alpha_f, alpha_r), amp) / (alpha_f + alpha_r);
        let bound_theta = c * 2.0 * r_max * rel;
        assert!(dtheta_max <= bound_theta, "{dtheta_max} > {bound_theta}");
        // The rear axle slides sideways at v_yr = -v alpha_r.
        assert!(
            slide_max <= v * alpha_r * rel,
            "{slide_max} > {}",
            v * alpha_r
        );
        // Lateral offset: y - y_k = int(v (theta - theta_k) + v_yr); both terms oscillate
        // at omega, and the heading itself swings by at most 2 max|r| / omega, so
        // |y - y_k| <= v c 2 (2 r_max / omega) + 2 v alpha_r / omega.
        let bound_y = (v * c * 4.0 * r_max / omega + 2.0 * v * alpha_r / omega) * rel;
        assert!(dy_max <= bound_y, "{dy_max} > {bound_y}");
    }

    #[test]
    fn steady_cornering_gives_the_analytic_understeer_gradient() {
        let v = 15.0;
        for st in [SingleTrackParams::default(), understeering(0.7)] {
            let params = single_track(st);
            let (m, l, lf) = (params.mass, params.wheelbase, st.cg_to_front_axle);
            let lr = l - lf;
            for a_y in [0.5, 1.0, 2.0, 3.0] {
                // Aim with the static-load gradient, then measure.
                let c_f0 = st
                    .front_tyre
                    .cornering_stiffness(st.friction * m * GRAVITY * lr / l);
                let c_r0 = st
                    .rear_tyre
                    .cornering_stiffness(st.friction * m * GRAVITY * lf / l);
                let k0 = m / l * (lr / c_f0 - lf / c_r0);
                let delta_in = l * a_y / (v * v) + k0 * a_y;
                let p = steady_turn(params, v, delta_in, 15.0);
                let x = p.state();
                let (vx, r, delta) = (x[idx::V], p.yaw_rate(), x[idx::DELTA]);
                let (c_af, c_ar) = stiffnesses(&p);
                let k = m / l * (lr / c_af - lf / c_ar);
                let a = vx * r; // steady state: v_y' = 0
                let predicted = l * r / vx + k * a;
                let alpha = (m * lr / l * a / c_af, m * lf / l * a / c_ar);
                let tol = second_order_slip(&p, alpha, delta);
                assert!(
                    (delta - predicted).abs() <= tol,
                    "a_y {a}: delta {delta} vs L/R + K a_y = {predicted} (tol {tol})"
                );
                if st == SingleTrackParams::default() {
                    // Same normalised tyre on both axles: neutral steer at the static loads.
                    assert!(k0.abs() <= 1e-12 * m / l * lr / c_f0, "K = {k0}");
                }
            }
        }
    }

    #[test]
    fn ramp_steer_saturates_at_mu_g() {
        let v = 20.0;
        for st in [SingleTrackParams::default(), understeering(0.7)] {
            let params = single_track(st);
            let mu_g = st.friction * GRAVITY;
            let x0 = State::new(0.0, 0.0, 0.0, 0.0, v, 0.0);
            let mut p = Plant::new(params, &x0).unwrap();
            let (mut a_max, mut at_max) = (0.0_f64, None);
            // 0.015 rad/s: quasi-static against the 0.25 s steering lag and the ~0.05 s
            // lateral modes; 20 s reach 0.3 rad, well past the peak slip of 0.15 rad.
            for k in 0..1000 {
                let d = 0.015 * k as f64 * DT;
                p.advance(&Input::new(d, hold_speed(&p, v)), DT);
                let f = p.axle_forces().unwrap();
                let delta = p.internal_state()[idx::DELTA];
                let a_y = (f.fx_f * delta.sin() + f.fy_f * delta.cos() + f.fy_r) / params.mass;
                if a_y > a_max {
                    a_max = a_y;
                    at_max = Some((f, delta));
                }
            }
            let (f, delta) = at_max.unwrap();
            // Upper bound: each axle's force is at most mu F_zi and F_zf + F_zr = m g.
            assert!(a_max <= mu_g * (1.0 + 1e-12), "{a_max} > mu g = {mu_g}");
            // Lower bound: in the yaw balance each axle carries its share of m a_y, so the
            // axle that saturates first (at k mu F_zi, k the ellipse factor of the speed
            // hold's drive force) caps a_y at k mu g_i, g_i = F_zf L / (m l_r) or
            // F_zr L / (m l_f) (longitudinal load transfer moves g_i off g); the front force
            // also turns by delta.
            let (l, lf) = (params.wheelbase, st.cg_to_front_axle);
            let g_f = f.fz_f * l / (params.mass * (l - lf));
            let g_r = f.fz_r * l / (params.mass * lf);
            let usage = (f.fx_f + f.fx_r) / (st.friction * params.mass * GRAVITY);
            let ellipse = (1.0 - usage * usage).sqrt();
            let lower =
                st.friction * ellipse * g_f.min(g_r) * delta.cos() * (1.0 - SATURATION_SHORTFALL);
            assert!(a_max >= lower, "{a_max} < {lower} (mu g = {mu_g})");
        }
    }

    #[test]
    fn starts_from_standstill_like_the_kinematic_plant_and_stops_again() {
        let x0 = State::new(0.0, 0.0, 0.0, 0.1, 0.0, 0.0);
        let mut kin = Plant::new(PlantParams::default(), &x0).unwrap();
        let mut dynp = Plant::new(single_track(SingleTrackParams::default()), &x0).unwrap();
        let u = Input::new(0.1, 1.0);
        let low = SingleTrackParams::default().blend_speed_low;
        // Below blend_speed_low both plants integrate the same kinematic equations.
        while dynp.state()[idx::V] < low * 0.9 {
            kin.advance(&u, DT);
            dynp.advance(&u, DT);
            assert_eq!(kin.internal_state(), dynp.internal_state());
        }
        for _ in 0..250 {
            dynp.advance(&u, DT);
            assert!(dynp.single_track_state().iter().all(|c| c.is_finite()));
        }
        assert!(dynp.state()[idx::V] > 5.0);
        // Brake to a stop: the car stays stopped and its yaw rate decays to zero.
        for _ in 0..500 {
            dynp.advance(&Input::new(0.1, -6.0), DT);
        }
        let x = dynp.state();
        assert_eq!(x[idx::V], 0.0);
        assert_eq!(x[idx::ALPHA], 0.0);
        assert!(dynp.yaw_rate().abs() < 1e-12, "{}", dynp.yaw_rate());
    }
}
