//! The nonlinear test vehicle of Sec. IV.B: "a nonlinear vehicle model that takes into
//! account acceleration saturation of the powertrain, aero dynamics, and noises on steering
//! and acceleration measurements".
//!
//! It is deliberately *not* the prediction model of eq. 2 ([`mptrack::model::KinematicModel`]):
//! the kinematics are the same, but the actuators saturate and the longitudinal motion is a
//! force balance. Internal state and input (SI units, radians):
//!
//! ```text
//! z = [s, y, theta, delta, v, a_r]         u = [delta_in, alpha_in]
//!
//! s'     = v cos(theta)                                         [m/s]
//! y'     = v sin(theta)                                         [m/s]
//! theta' = v / L tan(delta)                                     [rad/s]
//! delta' = clamp(lambda_1 (clamp(delta_in, ±delta_max) - delta), ±delta_rate_max)  [rad/s]
//! a_r'   = lambda_2 (alpha_in - a_r)                            [m/s^3]
//! v'     = a(z) = (F(a_r, v) - F_aero(v) - F_roll) / m          [m/s^2]
//!          and v' := max(v', 0) while v <= 0  (a stopped car stays stopped)
//!
//! F(a_r, v) = min(m a_r, m a_trac, P_max / max(v, v_min))   if a_r >= 0  (powertrain)
//!           = max(m a_r, -m b_max)                          if a_r <  0  (brakes)
//! F_aero(v) = 1/2 rho C_d A v^2
//! F_roll    = C_rr m g
//! ```
//!
//! `a_r` is the actuator state: the lagged acceleration *request* of the powertrain and brake
//! controllers. What the outside sees ([`Plant::state`]) is the 6-state of eq. 2 with
//! `alpha = a(z)`, the **actual** longitudinal acceleration `v'` (what an IMU measures), so
//! that the drag, rolling resistance and saturation appear to the controller as a
//! disturbance on `alpha`, not as a different state space.
//!
//! The equations are integrated with classical RK4 at a fixed internal step no longer than
//! [`PlantParams::integration_dt`] under a zero-order hold of `u`; after every substep the
//! speed is clamped to `v >= 0`. The rate limit, the saturations and the standstill rule
//! make the right-hand side only piecewise smooth, so across a switch RK4 is locally of lower
//! order; the 1 ms step keeps that error far below the measurement noise.
//!
//! **Models.** `plant.model` chooses the vehicle: `"kinematic"` (default) is the model
//! above; `"single_track"` ([`single_track`]) adds lateral and yaw dynamics with a
//! magic-formula tyre per axle ([`tyre`]), on the very same actuators and powertrain
//! ([`PlantParams::actuator_rates`], [`PlantParams::actuator_force`]), and reports the
//! same 6-state.
//!
//! **Dead time.** `plant.steer_delay` and `plant.accel_delay` (`d_1, d_2`, default 0) are
//! pure transport delays on the two commands: the actuators receive
//! `u_applied(t) = [delta_in(t - d_1), alpha_in(t - d_2)]`. A command given to
//! [`Plant::advance`] at time `t_k` is held (zero-order hold) until the next call, so
//! `u_applied` is piecewise constant with switches at `t_k + d_i`; `advance` integrates up to
//! each switch inside its interval and restarts its RK4 substeps there (every segment is
//! cut into the fewest equal substeps not longer than `integration_dt`). So the delay is
//! exact for any `d_i`, multiple of `integration_dt` or not, to floating-point rounding;
//! when `d_i` is a multiple of the call interval the substeps are the undelayed ones. The
//! one rounding: a command whose release comes less than `integration_dt` after the
//! previous command in flight replaces that one (a command held for less than one
//! integration step is lost). Before the first command is released the actuators receive
//! the command that holds their initial state (`delta_in = delta(0)`, `alpha_in = a_r(0)`).
//! With both delays 0 the plant is bit for bit the undelayed one.
//!
//! [`Sensor`] adds independent Gaussian noise to each component of the 6-state.
//!
//! # Memory
//! [`Plant::new`] allocates the delay lines' ring buffers (`d_i / integration_dt + 2`
//! entries each); otherwise [`Plant`] and [`Sensor`] hold fixed-size data, and
//! [`Plant::advance`] and [`Sensor::measure`] allocate nothing.

mod delay;
pub mod single_track;
pub mod tyre;

use nalgebra::{SVector, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use mptrack::error::SettingsError;
use mptrack::error::{non_negative, positive};
use mptrack::model::{Input, State, idx};

use delay::DelayLine;
pub use single_track::{AxleForces, SingleTrackParams, SingleTrackState};

/// Standard gravity `g` [m/s^2] (ISO 80000-3).
pub const GRAVITY: f64 = 9.80665;

/// Largest measurement-noise standard deviation (m, rad, m/s, m/s^2): beyond any sensor,
/// and small enough that the noisy measurements stay finite.
pub const MAX_NOISE_STD: f64 = 100.0;

/// Largest drag per unit mass `0.5 rho C_d A / m` \[1/m\]. The drag term's stiffness is
/// `2 k v`; at `v = 150 m/s` (the cap of an initial speed) and the largest integration step
/// (1e-3 s) `2 k v dt = 1.5`, inside RK4's stability interval (2.78). The default sedan has
/// 2.4e-4. Found by fuzzing: `drag_coefficient = 1e100` made the plant state NaN.
pub const MAX_DRAG_PER_MASS: f64 = 5.0;

/// Largest `plant.mass` \[kg\] (a heavy truck has 4e4): found by fuzzing, a mass of
/// 1e308 overflowed the traction force `m a_trac` and made the plant state NaN.
pub const MAX_MASS: f64 = 1e6;

/// Largest stiffest-mode rate times the integration step of the single-track model
/// (`PlantParams::validate`); the defaults give about 0.2.
pub const MAX_STIFFNESS_STEP: f64 = 2.0;

/// Largest `plant.single_track.cg_height` \[m\] (found by fuzzing: 1e300 made the loads
/// overflow).
pub const MAX_CG_HEIGHT: f64 = 10.0;

/// Largest `plant.steer_lag`, `plant.accel_lag` \[1/s\]: `lambda dt <= 1` at the largest
/// integration step, inside RK4's stability interval (same finding).
pub const MAX_LAG: f64 = 1000.0;

/// Largest `plant.max_traction_accel`, `plant.max_brake_decel` \[m/s^2\] and rolling
/// deceleration `C_rr g` (same finding): ten times the optimizer's cap on `|alpha_in|`, so
/// that a limit can be set out of the way; with the drag cap, speeds and the drag's
/// stiffness stay bounded over the longest run.
pub const MAX_PLANT_ACCEL: f64 = 1000.0;

/// Smallest allowed internal integration step \[s\]: one second of simulation then takes
/// 100 000 RK4 steps.
pub const MIN_INTEGRATION_DT: f64 = 1e-5;

/// Largest allowed internal integration step \[s\].
pub const MAX_INTEGRATION_DT: f64 = 1e-3;

/// Largest allowed dead time `plant.steer_delay`, `plant.accel_delay` \[s\] (real steering
/// and powertrain controllers have 0.05-0.15 s; the cap bounds the delay buffers).
pub const MAX_DELAY: f64 = 1.0;

/// The vehicle model of the plant (`plant.model`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlantModel {
    /// The kinematic model of the module doc (eq. 2 with saturations and a force balance).
    #[default]
    Kinematic,
    /// The dynamic single-track model with tyres ([`single_track`]).
    SingleTrack,
}

/// A duration within this relative amount of a multiple of the internal step is not given an
/// extra substep (so that `0.02 / 1e-3` gives 20 substeps despite rounding).
const SUBSTEP_SLACK: f64 = 1e-9;

/// Internal plant state `z = [s, y, theta, delta, v, a_r]` (m, m, rad, rad, m/s, m/s^2);
/// `a_r` is the lagged acceleration request, not the actual acceleration.
pub type PlantState = SVector<f64, 6>;

/// Index of the actuator state `a_r` in [`PlantState`] (the other indices are those of
/// [`mptrack::model::idx`]).
pub const A_R: usize = 5;

/// Parameters of the test vehicle: a mid-size front-engine sedan.
///
/// Typical values are from T. D. Gillespie, *Fundamentals of Vehicle Dynamics* (SAE, 1992),
/// chs. 2-4 (rolling resistance, aerodynamic drag, braking) and W.-H. Hucho (ed.),
/// *Aerodynamics of Road Vehicles* (SAE, 4th ed., 1998) for `C_d` and `A`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantParams {
    /// Wheelbase `L` \[m\]. Default 2.8 (mid-size sedans are 2.7-2.9 m), equal to the
    /// prediction model's default.
    pub wheelbase: f64,
    /// Steering response coefficient `lambda_1` of the first-order steering actuator [1/s].
    /// Default 4.0, like the prediction model; set it differently to test model mismatch.
    pub steer_lag: f64,
    /// Largest road-wheel steering rate `delta_rate_max` [rad/s]. Default 0.6 (about 500 °/s
    /// at the hand wheel with a 15:1 steering ratio, a typical electric power steering limit).
    pub max_steer_rate: f64,
    /// Largest road-wheel steering angle `delta_max` \[rad\]; the command is clamped to
    /// `±delta_max`. Default 0.6 (about 34°). Must be below pi/2.
    pub max_steer: f64,
    /// Response coefficient `lambda_2` of the acceleration request `a_r` [1/s]. Default 2.5,
    /// like the prediction model.
    pub accel_lag: f64,
    /// Vehicle mass `m` including driver \[kg\]. Default 1600 (1450-1700 kg curb mass).
    pub mass: f64,
    /// Aerodynamic drag coefficient `C_d` [-]. Default 0.29 (current sedans: 0.25-0.32).
    pub drag_coefficient: f64,
    /// Frontal area `A` [m^2]. Default 2.2 (sedans: 2.0-2.3 m^2).
    pub frontal_area: f64,
    /// Air density `rho` [kg/m^3]. Default 1.225 (ISA sea level, 15 °C).
    pub air_density: f64,
    /// Rolling-resistance coefficient `C_rr` [-]. Default 0.012 (passenger tyres on asphalt:
    /// 0.010-0.015).
    pub rolling_resistance: f64,
    /// Largest power at the wheels `P_max` \[W\]. Default 120 000 (a 2.0-2.5 l engine of
    /// 130-150 kW less driveline losses). Gives a top speed of about 65 m/s (234 km/h).
    pub max_power: f64,
    /// Largest traction acceleration `a_trac` [m/s^2]: the traction force is limited to
    /// `m a_trac` (first gear and tyre grip of the driven axle). Default 4.0.
    pub max_traction_accel: f64,
    /// Largest braking deceleration `b_max` [m/s^2]: the braking force is limited to
    /// `m b_max`. Default 8.0 (about 0.8 g, an ABS stop on dry asphalt).
    pub max_brake_decel: f64,
    /// Speed `v_min` below which the power limit is evaluated at `v_min` [m/s], to keep
    /// `P_max / v` finite at standstill. Default 1.0; at the defaults the traction limit binds
    /// below `P_max / (m a_trac) = 18.75 m/s` anyway.
    pub power_min_speed: f64,
    /// Internal RK4 step \[s\]; [`Plant::advance`] uses the smallest number of equal substeps
    /// not longer than this. Default 1e-3; must be in (0, 1e-3].
    pub integration_dt: f64,
    /// Measurement noise of the [`Sensor`] (`plant.noise` in a scenario file).
    pub noise: NoiseParams,
    /// The vehicle model: `"kinematic"` (default) or `"single_track"`.
    pub model: PlantModel,
    /// Dead time `d_1` of the steering command \[s\], in [0, 1] (module doc). Default 0.
    pub steer_delay: f64,
    /// Dead time `d_2` of the acceleration command \[s\], in [0, 1]. Default 0.
    pub accel_delay: f64,
    /// Parameters of the single-track model (`[plant.single_track]`); validated always,
    /// used only with `model = "single_track"`.
    pub single_track: SingleTrackParams,
}

impl Default for PlantParams {
    fn default() -> Self {
        Self {
            wheelbase: 2.8,
            steer_lag: 4.0,
            max_steer_rate: 0.6,
            max_steer: 0.6,
            accel_lag: 2.5,
            mass: 1600.0,
            drag_coefficient: 0.29,
            frontal_area: 2.2,
            air_density: 1.225,
            rolling_resistance: 0.012,
            max_power: 120e3,
            max_traction_accel: 4.0,
            max_brake_decel: 8.0,
            power_min_speed: 1.0,
            integration_dt: 1e-3,
            noise: NoiseParams::default(),
            model: PlantModel::Kinematic,
            steer_delay: 0.0,
            accel_delay: 0.0,
            single_track: SingleTrackParams::default(),
        }
    }
}

impl PlantParams {
    /// Checks every parameter; the error names the field as `plant.<field>`.
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("plant.wheelbase", self.wheelbase)?;
        mptrack::error::in_range(
            "plant.wheelbase",
            self.wheelbase,
            0.0,
            mptrack::model::MAX_WHEELBASE,
        )?;
        positive("plant.steer_lag", self.steer_lag)?;
        positive("plant.max_steer_rate", self.max_steer_rate)?;
        positive("plant.max_steer", self.max_steer)?;
        if self.max_steer >= std::f64::consts::FRAC_PI_2 {
            return Err(SettingsError::new(
                "plant.max_steer",
                format!("must be below pi/2 rad, got {}", self.max_steer),
            ));
        }
        positive("plant.accel_lag", self.accel_lag)?;
        positive("plant.mass", self.mass)?;
        mptrack::error::in_range("plant.mass", self.mass, 0.0, MAX_MASS)?;
        non_negative("plant.drag_coefficient", self.drag_coefficient)?;
        non_negative("plant.frontal_area", self.frontal_area)?;
        non_negative("plant.air_density", self.air_density)?;
        non_negative("plant.rolling_resistance", self.rolling_resistance)?;
        positive("plant.max_power", self.max_power)?;
        positive("plant.max_traction_accel", self.max_traction_accel)?;
        positive("plant.max_brake_decel", self.max_brake_decel)?;
        positive("plant.power_min_speed", self.power_min_speed)?;
        for (field, lag) in [
            ("plant.steer_lag", self.steer_lag),
            ("plant.accel_lag", self.accel_lag),
        ] {
            mptrack::error::in_range(field, lag, 0.0, MAX_LAG)?;
        }
        for (field, a) in [
            ("plant.max_traction_accel", self.max_traction_accel),
            ("plant.max_brake_decel", self.max_brake_decel),
            (
                "plant.rolling_resistance",
                self.rolling_resistance * GRAVITY,
            ),
        ] {
            if a > MAX_PLANT_ACCEL {
                return Err(SettingsError::new(
                    field,
                    format!("gives {a} m/s^2, more than {MAX_PLANT_ACCEL} m/s^2"),
                ));
            }
        }
        let k = 0.5 * self.air_density * self.drag_coefficient * self.frontal_area / self.mass;
        if k > MAX_DRAG_PER_MASS {
            // Blame the mass when the same drag on the default car's mass would be fine (a
            // tiny mass, not a large drag coefficient, is what is out of range).
            let default_mass = Self::default().mass;
            let field = if k * self.mass / default_mass <= MAX_DRAG_PER_MASS {
                "plant.mass"
            } else {
                "plant.drag_coefficient"
            };
            return Err(SettingsError::new(
                field,
                format!(
                    "0.5 plant.air_density plant.drag_coefficient plant.frontal_area / plant.mass \
                     = {k} 1/m exceeds {MAX_DRAG_PER_MASS} 1/m (the drag would make the \
                     integration unstable; mass {} kg)",
                    self.mass
                ),
            ));
        }
        positive("plant.integration_dt", self.integration_dt)?;
        mptrack::error::in_range(
            "plant.integration_dt",
            self.integration_dt,
            MIN_INTEGRATION_DT,
            MAX_INTEGRATION_DT,
        )?;
        if self.integration_dt > MAX_INTEGRATION_DT {
            return Err(SettingsError::new(
                "plant.integration_dt",
                format!(
                    "must be at most {MAX_INTEGRATION_DT} s, got {}",
                    self.integration_dt
                ),
            ));
        }
        for (field, d) in [
            ("plant.steer_delay", self.steer_delay),
            ("plant.accel_delay", self.accel_delay),
        ] {
            non_negative(field, d)?;
            if d > MAX_DELAY {
                return Err(SettingsError::new(
                    field,
                    format!("must be at most {MAX_DELAY} s, got {d}"),
                ));
            }
        }
        self.single_track.validate(self.wheelbase)?;
        self.check_tyre_stiffness()?;
        self.noise.validate()
    }

    /// The single-track model's stiffest modes at `blend_speed_low` (static loads, the
    /// linear tyre): lateral `(C_f + C_r) / (m v)` and yaw `(C_f l_f^2 + C_r l_r^2) /
    /// (I_z v)` with `C_i = B_i C_i mu F_zi`, times `integration_dt`, at most
    /// [`MAX_STIFFNESS_STEP`] (RK4 is stable to 2.78 on a real mode). Found by fuzzing:
    /// `friction = 1e300` made the plant state NaN.
    fn check_tyre_stiffness(&self) -> Result<(), SettingsError> {
        let st = &self.single_track;
        let (l, lf) = (self.wheelbase, st.cg_to_front_axle);
        let lr = l - lf;
        let c_f = st.front_tyre.b * st.front_tyre.c * st.friction * self.mass * GRAVITY * lr / l;
        let c_r = st.rear_tyre.b * st.rear_tyre.c * st.friction * self.mass * GRAVITY * lf / l;
        let v = st.blend_speed_low;
        let lateral = (c_f + c_r) / (self.mass * v);
        let yaw = (c_f * lf * lf + c_r * lr * lr) / (st.yaw_inertia * v);
        let h = lateral.max(yaw) * self.integration_dt;
        if h.is_nan() || h > MAX_STIFFNESS_STEP {
            return Err(SettingsError::new(
                "plant.single_track",
                format!(
                    "the tyres' stiffest mode at blend_speed_low times integration_dt is {h:e}, \
                     more than {MAX_STIFFNESS_STEP} (the integration would be unstable): \
                     lower friction or the tyres' b, raise yaw_inertia or blend_speed_low"
                ),
            ));
        }
        Ok(())
    }

    /// Aerodynamic drag `F_aero(v) = 1/2 rho C_d A v^2` \[N\] for `v >= 0`.
    pub fn aero_force(&self, v: f64) -> f64 {
        0.5 * self.air_density * self.drag_coefficient * self.frontal_area * v * v
    }

    /// Rolling resistance `F_roll = C_rr m g` \[N\] while moving.
    pub fn rolling_force(&self) -> f64 {
        self.rolling_resistance * self.mass * GRAVITY
    }

    /// Powertrain or brake force `F(a_r, v)` \[N\] for the request `a_r` [m/s^2] at speed
    /// `v` [m/s], with the traction, power and brake limits applied.
    pub fn actuator_force(&self, a_r: f64, v: f64) -> f64 {
        let m = self.mass;
        if a_r >= 0.0 {
            let power_limit = self.max_power / v.max(self.power_min_speed);
            (m * a_r).min(m * self.max_traction_accel).min(power_limit)
        } else {
            (m * a_r).max(-m * self.max_brake_decel)
        }
    }

    /// Actual longitudinal acceleration `a = v'` [m/s^2] of the internal state `z`,
    /// including the standstill rule.
    pub fn acceleration(&self, z: &PlantState) -> f64 {
        let v = z[idx::V].max(0.0);
        self.net_accel(self.actuator_force(z[A_R], v), z[idx::V])
    }

    /// Longitudinal acceleration `(f - F_aero(v) - F_roll) / m` [m/s^2] for the force `f`
    /// \[N\] at the speed state `v` [m/s], with the standstill rule (`>= 0` while `v <= 0`).
    pub fn net_accel(&self, f: f64, v: f64) -> f64 {
        let v_pos = v.max(0.0);
        let a = (f - self.aero_force(v_pos) - self.rolling_force()) / self.mass;
        if v <= 0.0 { a.max(0.0) } else { a }
    }

    /// The actuator rates `(delta', a_r')` [rad/s, m/s^3] at steering angle `delta` and
    /// request `a_r` under the applied input `u`: the steering lag with its angle and rate
    /// limits, and the acceleration-request lag (module doc). Shared by both models.
    pub fn actuator_rates(&self, delta: f64, a_r: f64, u: &Input) -> (f64, f64) {
        let delta_cmd = u[idx::DELTA_IN].clamp(-self.max_steer, self.max_steer);
        let rate = self.max_steer_rate;
        (
            (self.steer_lag * (delta_cmd - delta)).clamp(-rate, rate),
            self.accel_lag * (u[idx::ALPHA_IN] - a_r),
        )
    }

    /// The right-hand side `z' = f(z, u)` of the kinematic model (module doc).
    fn derivative(&self, z: &PlantState, u: &Input) -> PlantState {
        let (theta, delta) = (z[idx::THETA], z[idx::DELTA]);
        let v = z[idx::V].max(0.0);
        let (st, ct) = theta.sin_cos();
        let (d_rate, a_rate) = self.actuator_rates(delta, z[A_R], u);
        PlantState::new(
            v * ct,
            v * st,
            v / self.wheelbase * delta.tan(),
            d_rate,
            self.acceleration(z),
            a_rate,
        )
    }
}

/// One classical RK4 step of length `h` of `z' = f(z)`.
fn rk4_step<const N: usize>(
    f: impl Fn(&SVector<f64, N>) -> SVector<f64, N>,
    z: &SVector<f64, N>,
    h: f64,
) -> SVector<f64, N> {
    let k1 = f(z);
    let k2 = f(&(z + k1 * (0.5 * h)));
    let k3 = f(&(z + k2 * (0.5 * h)));
    let k4 = f(&(z + k3 * h));
    z + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0)
}

/// The nonlinear test vehicle (module doc), advanced in time by [`Plant::advance`].
#[derive(Debug, Clone, PartialEq)]
pub struct Plant {
    params: PlantParams,
    /// `z`, the internal state (both models).
    z: PlantState,
    /// `[v_y, r]`, the single-track model's lateral states (m/s, rad/s); unused by the
    /// kinematic model.
    lateral: Vector2<f64>,
    /// Simulated time since construction \[s\].
    t: f64,
    /// Dead time of `delta_in`.
    steer_line: DelayLine,
    /// Dead time of `alpha_in`.
    accel_line: DelayLine,
}

impl Plant {
    /// A plant at time 0 in the 6-state `initial` (m, m, rad, rad, m/s, m/s^2).
    ///
    /// The actuator state is chosen so that the actual acceleration is `initial[alpha]`:
    /// `a_r = alpha + (F_aero(v) + F_roll) / m`. If that needs more than the powertrain or
    /// brakes can give at `v`, [`Plant::state`] reports the saturated acceleration instead. At
    /// `v = 0` an `alpha <= 0` means the car is held (`a_r = alpha`, reported `alpha = 0`).
    /// The single-track model starts on its kinematic lateral states (`r = v tan(delta) /
    /// L`, `v_y = l_r r`), so its initial `alpha` differs from `initial[alpha]` by the small
    /// tyre-drag and `r v_y` terms.
    ///
    /// Errors name the parameter (`plant.<field>`) or the initial component
    /// (`plant.initial.<name>`): every component must be finite, `v >= 0` and
    /// `|delta| <= max_steer`.
    ///
    /// # Memory
    /// Allocates the two delay lines (none when the delays are 0).
    pub fn new(params: PlantParams, initial: &State) -> Result<Self, SettingsError> {
        params.validate()?;
        for (i, name) in idx::NAMES.iter().enumerate() {
            if !initial[i].is_finite() {
                return Err(SettingsError::new(
                    format!("plant.initial.{name}"),
                    format!("must be finite, got {}", initial[i]),
                ));
            }
        }
        let v = initial[idx::V];
        if v < 0.0 {
            return Err(SettingsError::new(
                "plant.initial.v",
                format!("must be non-negative, got {v}"),
            ));
        }
        let delta = initial[idx::DELTA];
        if delta.abs() > params.max_steer {
            return Err(SettingsError::new(
                "plant.initial.delta",
                format!(
                    "|delta| must not exceed plant.max_steer = {}, got {delta}",
                    params.max_steer
                ),
            ));
        }
        let alpha = initial[idx::ALPHA];
        let a_r = if v == 0.0 && alpha <= 0.0 {
            alpha
        } else {
            alpha + (params.aero_force(v) + params.rolling_force()) / params.mass
        };
        let mut z = *initial;
        z[A_R] = a_r;
        let (v_y, r) = single_track::kinematic_lateral(&params, v, delta);
        let spacing = params.integration_dt;
        Ok(Self {
            params,
            z,
            lateral: Vector2::new(v_y, r),
            t: 0.0,
            steer_line: DelayLine::new(params.steer_delay, spacing, delta),
            accel_line: DelayLine::new(params.accel_delay, spacing, a_r),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// The true 6-state `[s, y, theta, delta, v, alpha]` of eq. 2's layout, with `alpha` the
    /// actual longitudinal acceleration `v'` [m/s^2] (not the actuator request). For the
    /// single-track model `s, y, theta` is the rear-axle pose and `v` the body-frame
    /// longitudinal speed ([`single_track`]).
    pub fn state(&self) -> State {
        let mut x = self.z;
        x[idx::ALPHA] = match self.params.model {
            PlantModel::Kinematic => self.params.acceleration(&self.z),
            PlantModel::SingleTrack => {
                single_track::derivative(&self.params, &self.single_track_state(), &self.applied())
                    [idx::V]
            }
        };
        x
    }

    /// The internal state `z = [s, y, theta, delta, v, a_r]` (both models).
    pub fn internal_state(&self) -> &PlantState {
        &self.z
    }

    /// The single-track state `[s, y, theta, delta, v, a_r, v_y, r]`; for the kinematic
    /// model `v_y, r` are the kinematic values `l_r r, v tan(delta) / L`.
    pub fn single_track_state(&self) -> SingleTrackState {
        let (v_y, r) = self.lateral_states();
        let z = &self.z;
        SingleTrackState::from([z[0], z[1], z[2], z[3], z[4], z[5], v_y, r])
    }

    /// `(v_y, r)`: body-frame lateral velocity of the CG [m/s] and yaw rate [rad/s].
    fn lateral_states(&self) -> (f64, f64) {
        match self.params.model {
            PlantModel::Kinematic => {
                single_track::kinematic_lateral(&self.params, self.z[idx::V], self.z[idx::DELTA])
            }
            PlantModel::SingleTrack => (self.lateral[0], self.lateral[1]),
        }
    }

    /// Yaw rate `r` \[rad/s\] (kinematic model: `v tan(delta) / L`).
    pub fn yaw_rate(&self) -> f64 {
        self.lateral_states().1
    }

    /// Body-frame lateral velocity `v_y` of the centre of gravity [m/s] (kinematic model:
    /// `l_r r` with `l_r` from `[plant.single_track]`).
    pub fn lateral_velocity(&self) -> f64 {
        self.lateral_states().0
    }

    /// Body-frame lateral velocity of the rear axle `v_yr = v_y - l_r r` [m/s]: the sideways
    /// slide that the paper's kinematic model leaves out (0 for the kinematic model).
    pub fn rear_lateral_velocity(&self) -> f64 {
        let (v_y, r) = self.lateral_states();
        v_y - (self.params.wheelbase - self.params.single_track.cg_to_front_axle) * r
    }

    /// Slip angles `(alpha_f, alpha_r)` \[rad\] and the rest of the tyre model's evaluation
    /// (single-track model at `v > 0`); `None` for the kinematic model or at standstill.
    pub fn axle_forces(&self) -> Option<AxleForces> {
        (self.params.model == PlantModel::SingleTrack && self.z[idx::V] > 0.0)
            .then(|| single_track::axle_forces(&self.params, &self.single_track_state()))
    }

    /// Lateral acceleration `a_y` of the vehicle \[m/s^2\], left positive, in the body frame
    /// (what an accelerometer at the centre of gravity reads). Kinematic model: the path
    /// curvature times the speed squared, `v^2 tan(delta) / L`. Single-track model: the
    /// lateral tyre forces over the mass, `(F_xf sin(delta) + F_yf cos(delta) + F_yr) / m`
    /// (`= v_y' + r v`, `v` the body-frame longitudinal speed), which departs from
    /// `v^2 tan(delta) / L` as the tyres slip.
    pub fn lateral_acceleration(&self) -> f64 {
        let (v, delta) = (self.z[idx::V], self.z[idx::DELTA]);
        match self.axle_forces() {
            Some(f) => (f.fx_f * delta.sin() + f.fy_f * delta.cos() + f.fy_r) / self.params.mass,
            None => v * v * delta.tan() / self.params.wheelbase,
        }
    }

    /// The input acting on the actuators now, after the dead times.
    pub fn applied(&self) -> Input {
        Input::new(self.steer_line.current(), self.accel_line.current())
    }

    /// Simulated time since construction \[s\].
    pub fn time(&self) -> f64 {
        self.t
    }

    /// Advances the plant by `duration` \[s\] with the command `u` held constant from now on
    /// (zero-order hold), delayed by the dead times (module doc). Each stretch of constant
    /// applied input is integrated in `ceil(length / integration_dt)` equal RK4 substeps;
    /// without dead time that is `ceil(duration / integration_dt)` substeps. A zero duration
    /// only records the command.
    ///
    /// # Panics
    /// If `duration` is negative or not finite.
    ///
    /// # Memory
    /// Allocates nothing.
    pub fn advance(&mut self, u: &Input, duration: f64) {
        assert!(
            duration.is_finite() && duration >= 0.0,
            "Plant::advance: duration must be finite and non-negative, got {duration}"
        );
        self.steer_line.push(self.t, u[idx::DELTA_IN]);
        self.accel_line.push(self.t, u[idx::ALPHA_IN]);
        if duration == 0.0 {
            return;
        }
        // Release times closer than this to a segment's start count as reached.
        let slack = SUBSTEP_SLACK * self.params.integration_dt;
        let mut elapsed = 0.0;
        loop {
            let now = self.t + elapsed;
            self.steer_line.release_until(now + slack);
            self.accel_line.release_until(now + slack);
            let remaining = duration - elapsed;
            let next = match (
                self.steer_line.next_release(),
                self.accel_line.next_release(),
            ) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            };
            match next.map(|t_r| t_r - now) {
                Some(seg) if seg < remaining - slack => {
                    self.integrate(seg);
                    elapsed += seg;
                }
                _ => {
                    self.integrate(remaining);
                    break;
                }
            }
        }
        self.t += duration;
    }

    /// Integrates `length > 0` \[s\] under the applied input, in equal RK4 substeps not
    /// longer than `integration_dt`, clamping `v >= 0` after each.
    fn integrate(&mut self, length: f64) {
        let ratio = length / self.params.integration_dt;
        let n = (ratio * (1.0 - SUBSTEP_SLACK)).ceil().max(1.0);
        let h = length / n;
        let u = self.applied();
        let p = &self.params;
        match p.model {
            PlantModel::Kinematic => {
                for _ in 0..n as u64 {
                    self.z = rk4_step(|z| p.derivative(z, &u), &self.z, h);
                    self.z[idx::V] = self.z[idx::V].max(0.0);
                }
            }
            PlantModel::SingleTrack => {
                let mut x = self.single_track_state();
                for _ in 0..n as u64 {
                    x = rk4_step(|x| single_track::derivative(p, x, &u), &x, h);
                    x[idx::V] = x[idx::V].max(0.0);
                }
                self.z = x.fixed_rows::<6>(0).into_owned();
                self.lateral = Vector2::new(x[single_track::V_Y], x[single_track::R]);
            }
        }
    }
}

/// Standard deviations of the measurement noise on each component of the 6-state.
///
/// Steering and acceleration noise are on by default (the paper's Sec. IV.B); pose and speed
/// noise are off by default (the paper mentions none; a localisation stack would add them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseParams {
    /// Std dev of the noise on `s` \[m\]. Default 0.
    pub s_std: f64,
    /// Std dev of the noise on `y` \[m\]. Default 0.
    pub y_std: f64,
    /// Std dev of the noise on `theta` \[rad\]. Default 0.
    pub theta_std: f64,
    /// Std dev of the noise on the road-wheel angle `delta` \[rad\]. Default 0.002 (0.11°): a
    /// hand-wheel encoder of about 0.1° resolution divided by a 15:1 steering ratio, plus
    /// the error of inferring the road-wheel angle through the compliant steering linkage.
    pub delta_std: f64,
    /// Std dev of the noise on `v` [m/s]. Default 0.
    pub v_std: f64,
    /// Std dev of the noise on the longitudinal acceleration `alpha` [m/s^2]. Default 0.1: an
    /// automotive MEMS accelerometer including body vibration and pitch, after the IMU's
    /// own anti-alias filter.
    pub alpha_std: f64,
}

impl Default for NoiseParams {
    fn default() -> Self {
        Self {
            s_std: 0.0,
            y_std: 0.0,
            theta_std: 0.0,
            delta_std: 0.002,
            v_std: 0.0,
            alpha_std: 0.1,
        }
    }
}

impl NoiseParams {
    /// The standard deviations in state order `[s, y, theta, delta, v, alpha]`.
    pub fn as_state(&self) -> State {
        State::new(
            self.s_std,
            self.y_std,
            self.theta_std,
            self.delta_std,
            self.v_std,
            self.alpha_std,
        )
    }

    /// Checks that every standard deviation is finite and non-negative; the error names the
    /// field as `plant.noise.<field>`.
    pub fn validate(&self) -> Result<(), SettingsError> {
        non_negative("plant.noise.s_std", self.s_std)?;
        non_negative("plant.noise.y_std", self.y_std)?;
        non_negative("plant.noise.theta_std", self.theta_std)?;
        non_negative("plant.noise.delta_std", self.delta_std)?;
        non_negative("plant.noise.v_std", self.v_std)?;
        non_negative("plant.noise.alpha_std", self.alpha_std)?;
        for (field, v) in [
            ("plant.noise.s_std", self.s_std),
            ("plant.noise.y_std", self.y_std),
            ("plant.noise.theta_std", self.theta_std),
            ("plant.noise.delta_std", self.delta_std),
            ("plant.noise.v_std", self.v_std),
            ("plant.noise.alpha_std", self.alpha_std),
        ] {
            mptrack::error::in_range(field, v, 0.0, MAX_NOISE_STD)?;
        }
        Ok(())
    }
}

/// A noisy sensor: `measure(x) = x + diag(sigma) w`, `w ~ N(0, I_6)` drawn from a
/// ChaCha8 generator seeded with a `u64`.
///
/// Every call draws exactly six standard normal numbers, in state order, whatever the
/// standard deviations are (a zero standard deviation consumes its draw and returns the
/// component exactly). So the sequence is deterministic for a seed, and the noise on one
/// component does not change when another component's setting changes.
#[derive(Debug, Clone)]
pub struct Sensor {
    /// `sigma`, standard deviations in state order.
    sigma: State,
    rng: ChaCha8Rng,
}

impl Sensor {
    /// A sensor with noise `noise` and generator seed `seed`.
    pub fn new(noise: NoiseParams, seed: u64) -> Result<Self, SettingsError> {
        noise.validate()?;
        Ok(Self {
            sigma: noise.as_state(),
            rng: ChaCha8Rng::seed_from_u64(seed),
        })
    }

    /// A noisy measurement of the 6-state `x`.
    ///
    /// # Memory
    /// Allocates nothing.
    pub fn measure(&mut self, x: &State) -> State {
        let mut y = *x;
        for i in 0..y.len() {
            let w: f64 = StandardNormal.sample(&mut self.rng);
            if self.sigma[i] > 0.0 {
                y[i] += self.sigma[i] * w;
            }
        }
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// RK4 on the linear lag with `lambda h = 2.5e-3` has a relative local error of
    /// `(lambda h)^5 / 120 ~ 1e-15`; what remains is rounding over ~1e4 additions to
    /// states of order 100 (`1e4 * 2.2e-16 * 100 ~ 2e-10`).
    const CLOSED_FORM_TOL: f64 = 1e-8;
    /// Across the switch of the rate limit only `delta''` jumps (by `lambda * rate`), so the
    /// one straddling step errs by about `h^3 lambda rate / 6 ~ 4e-10` rad.
    const RATE_LIMIT_TOL: f64 = 1e-8;
    /// The approach to top speed is a lag of time constant `m / |dF_net/dv| ~ 20 s`; after
    /// 400 s the 7 m/s initial gap has decayed to `7 e^-19.8 ~ 2e-8` m/s.
    const TOP_SPEED_TOL: f64 = 1e-6;
    /// Between 1 ms and 0.25 ms steps the RK4 global error `~ T h^4 lambda^5 |x|` is
    /// below 1e-10 on every state here; rounding over 4e4 steps on `s ~ 200 m` is up to
    /// ~ 1e-9 (random-walk accumulation makes it far less in practice).
    const STEP_REFINEMENT_TOL: f64 = 1e-8;
    /// Three standard deviations of a sample std dev of `n` normal draws: `3 / sqrt(2 (n-1))`
    /// relative.
    fn three_sigma_of_std(n: usize) -> f64 {
        3.0 / (2.0 * (n as f64 - 1.0)).sqrt()
    }

    fn no_resistance() -> PlantParams {
        PlantParams {
            drag_coefficient: 0.0,
            rolling_resistance: 0.0,
            max_power: 1e12,
            max_traction_accel: 1e3,
            max_brake_decel: 1e3,
            ..Default::default()
        }
    }

    fn run(p: &mut Plant, u: &Input, duration: f64, dt: f64) {
        let n = (duration / dt).round() as usize;
        for _ in 0..n {
            p.advance(u, dt);
        }
    }

    #[test]
    fn acceleration_follows_closed_form_lag_without_resistance() {
        let params = no_resistance();
        let (v0, a_in, lam) = (10.0, 1.5, params.accel_lag);
        let mut p = Plant::new(params, &State::new(0.0, 0.0, 0.0, 0.0, v0, 0.0)).unwrap();
        let u = Input::new(0.0, a_in);
        let t = 3.0;
        run(&mut p, &u, t, 0.02);
        let e = (-lam * t).exp();
        let a = a_in * (1.0 - e);
        let v = v0 + a_in * (t - (1.0 - e) / lam);
        let s = v0 * t + a_in * (t * t / 2.0 - t / lam + (1.0 - e) / (lam * lam));
        let x = p.state();
        assert!(
            (x[idx::ALPHA] - a).abs() < CLOSED_FORM_TOL,
            "{}",
            x[idx::ALPHA] - a
        );
        assert!((x[idx::V] - v).abs() < CLOSED_FORM_TOL, "{}", x[idx::V] - v);
        assert!((x[idx::S] - s).abs() < CLOSED_FORM_TOL, "{}", x[idx::S] - s);
        assert_eq!(x[idx::Y], 0.0);
        assert!((p.time() - t).abs() < CLOSED_FORM_TOL);
    }

    #[test]
    fn steering_follows_closed_form_lag_below_rate_limit() {
        let params = PlantParams::default();
        let lam = params.steer_lag;
        // lambda * 0.1 = 0.4 rad/s < 0.6 rad/s: the rate limit never binds.
        let d_in = 0.1;
        let mut p = Plant::new(params, &State::new(0.0, 0.0, 0.0, 0.0, 15.0, 0.0)).unwrap();
        let u = Input::new(d_in, 0.0);
        for k in 1..=50 {
            p.advance(&u, 0.02);
            let d = d_in * (1.0 - (-lam * 0.02 * k as f64).exp());
            assert!((p.state()[idx::DELTA] - d).abs() < CLOSED_FORM_TOL);
        }
    }

    #[test]
    fn steering_rate_limit_respected_under_step() {
        let params = PlantParams::default();
        let (lam, rate) = (params.steer_lag, params.max_steer_rate);
        let d_in = 0.5;
        // Rate-limited ramp until lambda (d_in - delta) = rate, then the exponential lag.
        let d_switch = d_in - rate / lam;
        let t_switch = d_switch / rate;
        let closed = |t: f64| {
            if t <= t_switch {
                rate * t
            } else {
                d_in - rate / lam * (-lam * (t - t_switch)).exp()
            }
        };
        let mut p = Plant::new(params, &State::new(0.0, 0.0, 0.0, 0.0, 10.0, 0.0)).unwrap();
        let u = Input::new(d_in, 0.0);
        let h = 1e-3;
        let mut prev = 0.0;
        for k in 1..=2000 {
            p.advance(&u, h);
            let d = p.state()[idx::DELTA];
            assert!(
                (d - prev) / h <= rate * (1.0 + 1e-9),
                "rate exceeded at step {k}"
            );
            assert!(
                (d - closed(k as f64 * h)).abs() < RATE_LIMIT_TOL,
                "step {k}"
            );
            prev = d;
        }
    }

    #[test]
    fn steering_angle_saturates_at_limit() {
        let params = PlantParams::default();
        let mut p = Plant::new(params, &State::new(0.0, 0.0, 0.0, 0.0, 5.0, 0.0)).unwrap();
        run(&mut p, &Input::new(-2.0, 0.0), 10.0, 0.02);
        let d = p.state()[idx::DELTA];
        // After the 1 s ramp, 9 s of lag at lambda = 4 leave e^-36 of the gap.
        assert!((d + params.max_steer).abs() < CLOSED_FORM_TOL, "{d}");
    }

    #[test]
    fn top_speed_solves_power_balance() {
        let params = PlantParams::default();
        let (m, p_max) = (params.mass, params.max_power);
        let k = 0.5 * params.air_density * params.drag_coefficient * params.frontal_area;
        let roll = params.rolling_resistance * m * 9.80665;
        // Bisection on g(v) = P/v - k v^2 - roll, decreasing in v.
        let (mut lo, mut hi) = (1.0_f64, 200.0_f64);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if p_max / mid - k * mid * mid - roll > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let v_top = 0.5 * (lo + hi);
        assert!(
            (60.0..75.0).contains(&v_top),
            "implausible top speed {v_top}"
        );
        let mut p = Plant::new(params, &State::new(0.0, 0.0, 0.0, 0.0, 60.0, 0.0)).unwrap();
        run(&mut p, &Input::new(0.0, 10.0), 400.0, 0.1);
        let x = p.state();
        assert!(
            (x[idx::V] - v_top).abs() < TOP_SPEED_TOL,
            "{} vs {v_top}",
            x[idx::V]
        );
        assert!(x[idx::ALPHA].abs() < TOP_SPEED_TOL);
    }

    #[test]
    fn coast_down_matches_closed_forms() {
        let params = PlantParams::default();
        let m = params.mass;
        let c_a = 0.5 * params.air_density * params.drag_coefficient * params.frontal_area / m;
        let c_r = params.rolling_resistance * 9.80665;
        let mut p = Plant::new(params, &State::new(0.0, 0.0, 0.0, 0.0, 30.0, 0.0)).unwrap();
        let u = Input::zeros();
        // Let the request a_r decay: e^{-2.5 * 12} ~ 1e-13 of its initial ~0.35 m/s^2.
        run(&mut p, &u, 12.0, 0.02);
        let v1 = p.state()[idx::V];
        let decel = |v: f64| c_a * v * v + c_r;
        assert!((p.state()[idx::ALPHA] + decel(v1)).abs() < CLOSED_FORM_TOL);
        // v' = -(c_r + c_a v^2) integrates to
        // v(t) = sqrt(c_r/c_a) tan(atan(v1 sqrt(c_a/c_r)) - sqrt(c_a c_r) t).
        let t = 20.0;
        run(&mut p, &u, t, 0.02);
        let w = (c_r / c_a).sqrt();
        let v = w * ((v1 / w).atan() - (c_a * c_r).sqrt() * t).tan();
        let x = p.state();
        assert!(
            (x[idx::V] - v).abs() < CLOSED_FORM_TOL,
            "{} vs {v}",
            x[idx::V]
        );
        assert!((x[idx::ALPHA] + decel(v)).abs() < CLOSED_FORM_TOL);
    }

    #[test]
    fn traction_and_power_limits_cap_the_force() {
        let params = PlantParams::default();
        let m = params.mass;
        let resist = |v: f64| {
            (0.5 * params.air_density * params.drag_coefficient * params.frontal_area * v * v
                + params.rolling_resistance * m * 9.80665)
                / m
        };
        // Low speed: traction-limited (P/v > m a_trac below 18.75 m/s).
        let mut p = Plant::new(params, &State::new(0.0, 0.0, 0.0, 0.0, 2.0, 0.0)).unwrap();
        run(&mut p, &Input::new(0.0, 10.0), 1.5, 0.02);
        let x = p.state();
        assert!(x[idx::V] < 18.0 && p.internal_state()[A_R] > 4.0);
        let a = params.max_traction_accel - resist(x[idx::V]);
        assert!((x[idx::ALPHA] - a).abs() < CLOSED_FORM_TOL);
        // High speed: power-limited.
        let mut p = Plant::new(params, &State::new(0.0, 0.0, 0.0, 0.0, 30.0, 0.0)).unwrap();
        run(&mut p, &Input::new(0.0, 10.0), 1.5, 0.02);
        let x = p.state();
        let a = params.max_power / x[idx::V] / m - resist(x[idx::V]);
        assert!((x[idx::ALPHA] - a).abs() < CLOSED_FORM_TOL);
    }

    #[test]
    fn braking_stops_and_stays_stopped() {
        let params = PlantParams::default();
        let mut p = Plant::new(params, &State::new(0.0, 0.0, 0.0, 0.0, 5.0, 0.0)).unwrap();
        let u = Input::new(0.0, -20.0);
        let mut s_stop = None;
        for _ in 0..300 {
            p.advance(&u, 0.02);
            let x = p.state();
            assert!(x[idx::V] >= 0.0);
            // Brake limit plus resistances bound the deceleration.
            assert!(x[idx::ALPHA] >= -params.max_brake_decel - 0.2);
            if x[idx::V] == 0.0 {
                assert_eq!(x[idx::ALPHA], 0.0);
                match s_stop {
                    None => s_stop = Some(x[idx::S]),
                    Some(s) => assert_eq!(x[idx::S], s),
                }
            }
        }
        assert!(s_stop.is_some(), "did not stop");
    }

    #[test]
    fn initial_alpha_is_reported_back() {
        let x0 = State::new(1.0, 2.0, 0.3, 0.05, 20.0, -0.7);
        let p = Plant::new(PlantParams::default(), &x0).unwrap();
        assert!((p.state() - x0).amax() < CLOSED_FORM_TOL);
        let held = Plant::new(PlantParams::default(), &State::zeros()).unwrap();
        assert_eq!(held.state(), State::zeros());
    }

    #[test]
    fn rk4_1ms_agrees_with_quarter_ms_on_smooth_maneuver() {
        // Steering well below the rate limit and acceleration below every saturation:
        // the right-hand side is smooth along the whole maneuver.
        let coarse = PlantParams::default();
        let fine = PlantParams {
            integration_dt: 0.25e-3,
            ..coarse
        };
        let x0 = State::new(0.0, 0.0, 0.0, 0.0, 20.0, 0.0);
        let mut a = Plant::new(coarse, &x0).unwrap();
        let mut b = Plant::new(fine, &x0).unwrap();
        for k in 0..500 {
            let t = k as f64 * 0.02;
            let u = Input::new(
                0.03 * (0.4 * std::f64::consts::PI * t).sin(),
                0.8 * (0.2 * std::f64::consts::PI * t).cos(),
            );
            a.advance(&u, 0.02);
            b.advance(&u, 0.02);
        }
        let d = (a.state() - b.state()).amax();
        assert!(d < STEP_REFINEMENT_TOL, "{d}");
    }

    #[test]
    fn validate_names_the_field() {
        let p = PlantParams {
            integration_dt: 2e-3,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().field, "plant.integration_dt");
        let p = PlantParams {
            noise: NoiseParams {
                delta_std: -1.0,
                ..Default::default()
            },
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().field, "plant.noise.delta_std");
        let e = Plant::new(
            PlantParams::default(),
            &State::new(0.0, 0.0, 0.0, 0.0, -1.0, 0.0),
        )
        .unwrap_err();
        assert_eq!(e.field, "plant.initial.v");
    }

    #[test]
    fn params_deserialize_with_defaults_and_reject_unknown_fields() {
        let p: PlantParams = toml::from_str("mass = 1800.0\n[noise]\nalpha_std = 0.2\n").unwrap();
        assert_eq!(p.mass, 1800.0);
        assert_eq!(p.noise.alpha_std, 0.2);
        assert_eq!(p.noise.delta_std, NoiseParams::default().delta_std);
        assert_eq!(p.wheelbase, PlantParams::default().wheelbase);
        assert!(toml::from_str::<PlantParams>("masss = 1.0").is_err());
    }

    /// Two delayed runs whose release times fall inside a call interval cut their RK4
    /// segments at `t_s + d` computed in floating point; the segment lengths differ from the
    /// split run's by ~1e-16 s, which moves states of speed <= 15 m/s by ~1e-14 m per
    /// segment. 1e-9 leaves room for the accumulation over the run.
    const DELAY_ROUNDING_TOL: f64 = 1e-9;

    fn with_model(model: PlantModel) -> PlantParams {
        PlantParams {
            model,
            ..Default::default()
        }
    }

    #[test]
    fn zero_delay_is_the_plain_zero_order_hold_rk4() {
        // The loop of the undelayed plant, written out: ceil(dt / h) RK4 steps of the
        // kinematic right-hand side with the command held.
        let params = PlantParams::default();
        let x0 = State::new(0.0, 0.0, 0.0, 0.0, 12.0, 0.0);
        let mut p = Plant::new(params, &x0).unwrap();
        let mut z = *p.internal_state();
        for k in 0..300 {
            let t = k as f64 * 0.02;
            let u = Input::new(0.05 * (1.3 * t).sin(), 1.5 * (0.7 * t).cos());
            p.advance(&u, 0.02);
            for _ in 0..20 {
                z = rk4_step(|z| params.derivative(z, &u), &z, 0.02 / 20.0);
                z[idx::V] = z[idx::V].max(0.0);
            }
            assert_eq!(*p.internal_state(), z, "step {k}");
        }
    }

    #[test]
    fn a_delayed_step_appears_exactly_delay_later() {
        let dt = 0.02;
        let t_step = 1.0;
        // 0.1 s: a multiple of the call interval; 0.033 s: of integration_dt only;
        // 0.0333 s: of neither.
        for model in [PlantModel::Kinematic, PlantModel::SingleTrack] {
            for channel in [idx::DELTA_IN, idx::ALPHA_IN] {
                for d in [0.1, 0.033, 0.0333] {
                    let mut delayed = with_model(model);
                    if channel == idx::DELTA_IN {
                        delayed.steer_delay = d;
                    } else {
                        delayed.accel_delay = d;
                    }
                    let x0 = State::new(0.0, 0.0, 0.0, 0.0, 15.0, 0.0);
                    let mut a = Plant::new(delayed, &x0).unwrap();
                    let mut b = Plant::new(with_model(model), &x0).unwrap();
                    // Before the step: the command that holds the initial actuator state.
                    let hold = a.applied();
                    assert_eq!(hold, Input::new(0.0, b.internal_state()[A_R]));
                    let mut stepped = hold;
                    stepped[channel] += if channel == idx::DELTA_IN { 0.05 } else { 1.0 };
                    let n = (2.0 / dt) as usize;
                    let k_step = (t_step / dt) as usize;
                    for k in 0..n {
                        let t = k as f64 * dt;
                        a.advance(if k < k_step { &hold } else { &stepped }, dt);
                        // b gets the step at t_step + d, splitting its interval there.
                        let t_b = t_step + d;
                        if t + dt <= t_b + 1e-12 {
                            b.advance(&hold, dt);
                        } else if t >= t_b - 1e-12 {
                            b.advance(&stepped, dt);
                        } else {
                            b.advance(&hold, t_b - t);
                            b.advance(&stepped, t + dt - t_b);
                        }
                        let (za, zb) = (a.single_track_state(), b.single_track_state());
                        if (d / dt - (d / dt).round()).abs() < 1e-9 {
                            assert_eq!(za, zb, "{model:?} channel {channel} d {d} step {k}");
                        } else {
                            let e = (za - zb).amax();
                            assert!(e < DELAY_ROUNDING_TOL, "{model:?} {channel} {d} {k}: {e}");
                        }
                        // Nothing moves the actuator before the release.
                        if t + dt <= t_step + d {
                            assert_eq!(a.applied(), hold);
                        }
                    }
                    assert_eq!(a.applied(), stepped);
                }
            }
        }
    }

    #[test]
    fn delays_are_validated() {
        for (steer, accel, field) in [
            (1.5, 0.0, "plant.steer_delay"),
            (-0.1, 0.0, "plant.steer_delay"),
            (0.0, f64::NAN, "plant.accel_delay"),
            (0.0, MAX_DELAY + 1e-9, "plant.accel_delay"),
        ] {
            let p = PlantParams {
                steer_delay: steer,
                accel_delay: accel,
                ..Default::default()
            };
            assert_eq!(p.validate().unwrap_err().field, field);
        }
        let p = PlantParams {
            steer_delay: MAX_DELAY,
            accel_delay: 0.15,
            ..Default::default()
        };
        assert!(p.validate().is_ok());
    }

    #[test]
    fn single_track_params_are_validated_and_parsed() {
        let mut p = PlantParams::default();
        p.single_track.cg_to_front_axle = p.wheelbase;
        assert_eq!(
            p.validate().unwrap_err().field,
            "plant.single_track.cg_to_front_axle"
        );
        let mut p = PlantParams::default();
        p.single_track.blend_speed_high = p.single_track.blend_speed_low;
        assert_eq!(
            p.validate().unwrap_err().field,
            "plant.single_track.blend_speed_high"
        );
        let mut p = PlantParams::default();
        p.single_track.rear_tyre.c = 0.0;
        assert_eq!(
            p.validate().unwrap_err().field,
            "plant.single_track.rear_tyre.c"
        );
        let text = "model = \"single_track\"\nsteer_delay = 0.1\n[single_track]\n\
                    friction = 0.5\n[single_track.front_tyre]\nb = 10.0\n";
        let p: PlantParams = toml::from_str(text).unwrap();
        assert_eq!(p.model, PlantModel::SingleTrack);
        assert_eq!(p.steer_delay, 0.1);
        assert_eq!(p.single_track.friction, 0.5);
        assert_eq!(p.single_track.front_tyre.b, 10.0);
        assert_eq!(p.single_track.rear_tyre, tyre::MagicFormula::default());
        assert!(toml::from_str::<PlantParams>("model = \"dynamic\"").is_err());
        assert!(toml::from_str::<PlantParams>("[single_track]\nmu = 1.0").is_err());
        assert!(toml::from_str::<PlantParams>("[single_track.rear_tyre]\nd = 1.0").is_err());
    }

    #[test]
    fn sensor_is_deterministic_per_seed() {
        let x = State::new(1.0, 2.0, 0.1, 0.02, 10.0, 0.5);
        let mut a = Sensor::new(NoiseParams::default(), 7).unwrap();
        let mut b = Sensor::new(NoiseParams::default(), 7).unwrap();
        let mut c = Sensor::new(NoiseParams::default(), 8).unwrap();
        let mut differs = false;
        for _ in 0..100 {
            let (ya, yb, yc) = (a.measure(&x), b.measure(&x), c.measure(&x));
            assert_eq!(ya, yb);
            differs |= ya != yc;
            // Zero-noise components pass through exactly.
            for i in [idx::S, idx::Y, idx::THETA, idx::V] {
                assert_eq!(ya[i], x[i]);
            }
        }
        assert!(differs);
    }

    #[test]
    fn sensor_noise_has_the_set_std() {
        let noise = NoiseParams::default();
        let mut sensor = Sensor::new(noise, 42).unwrap();
        let x = State::new(0.0, 0.0, 0.0, 0.1, 20.0, -0.3);
        let n = 20_000;
        let (mut sum, mut sum2) = (State::zeros(), State::zeros());
        for _ in 0..n {
            let e = sensor.measure(&x) - x;
            sum += e;
            sum2 += e.component_mul(&e);
        }
        let nf = n as f64;
        for (i, sigma) in [(idx::DELTA, noise.delta_std), (idx::ALPHA, noise.alpha_std)] {
            let mean = sum[i] / nf;
            let std = ((sum2[i] - nf * mean * mean) / (nf - 1.0)).sqrt();
            assert!(
                (std / sigma - 1.0).abs() < three_sigma_of_std(n),
                "component {i}: {std} vs {sigma}"
            );
            // The mean of n draws has std sigma / sqrt(n).
            assert!(mean.abs() < 3.0 * sigma / nf.sqrt());
        }
    }
}
