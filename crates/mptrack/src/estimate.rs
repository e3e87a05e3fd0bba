//! The filtering block of Fig. 1: from the noisy measured 6-state to the state the feedback
//! controller uses.
//!
//! Only the actuator states `delta` \[rad\] and `alpha` [m/s^2] are filtered (they carry the
//! measurement noise of Sec. IV.B); the pose `s, y, theta` and the speed `v` pass through
//! unchanged in every mode, so that filtering never delays the tracking errors the TVLQR acts
//! on.
//!
//! **Kalman** ([`FilterKind::Kalman`]): two independent scalar filters, one per actuator
//! state, each on the first-order lag of eq. 2d/2f driven by the known command. With
//! `lambda` the model's response coefficient and `dt` the feedback step, the lag
//! `x' = lambda (u - x) + sigma_w w(t)` (white noise `w` of unit intensity) is discretized
//! exactly under a zero-order hold of `u`:
//!
//! ```text
//! x(k+1) = a x(k) + (1 - a) u(k) + w(k),   a = exp(-lambda dt),
//!          w(k) ~ N(0, q),                 q = sigma_w^2 (1 - a^2) / (2 lambda)
//! z(k)   = x(k) + v(k),                    v(k) ~ N(0, r),  r = sigma_v^2
//!
//! predict:  x- = a x + (1 - a) u,          P- = a^2 P + q
//! update:   K = P- / (P- + r),   x = x- + K (z - x-),   P = (1 - K) P-
//! ```
//!
//! (The exact `exp(-lambda dt)` rather than eq. 3's Euler `1 - lambda dt`: it is the true
//! transition of the lag for any `dt`; at `dt = 0.02 s` and `lambda = 4` they differ by
//! `(lambda dt)^2 / 2 = 0.3 %`.) The process noise `sigma_w` stands for what the lag model
//! misses: on the test vehicle the rate limit of the steering and, on `alpha`, drag, rolling
//! resistance and powertrain saturation (`alpha` there is the actual acceleration, which
//! differs from the lagged command by up to ~0.3 m/s^2 at highway speed).
//!
//! # The steering lag identified
//! A real steering's lag differs from the model's by ±30 % with speed and load, and the
//! scalar filter, which trusts the model (`K ≈ 0.08`), then lags the true steering angle:
//! with a steering 30 % slower its estimate runs ahead of the measurement by the model's
//! error, and the TVLQR acts on a steering angle the car does not have (docs/robustness.md,
//! section 8). With `filter.steer_lag_std = sigma_l > 0` the steering filter
//! is an extended Kalman filter on `[delta, lambda_1]` that identifies the coefficient on
//! line ([`LagKalman`]):
//!
//! ```text
//! delta(k+1)    = a delta(k) + (1 - a) u(k) + w(k),   a = exp(-lambda_1(k) dt)
//! lambda_1(k+1) = lambda_1(k) + w_l(k),               w_l(k) ~ N(0, sigma_l^2 dt)
//! F = [[a, dt a (u - delta)], [0, 1]]
//! ```
//!
//! `lambda_1` is seen only while the steering moves (`u != delta`); at rest its variance
//! grows by `sigma_l^2 dt` a step and the estimate stays where it was. It starts at
//! `vehicle.steer_lag` with a prior std dev of 30 % ([`LAG_PRIOR_FRACTION`]) and is kept
//! within a factor [`LAG_RANGE`] of it. An untold dead time looks to the filter like a
//! slower lag, and the identified coefficient absorbs part of it. [`Filter::steer_lag`]
//! reports the value.
//!
//! It is off by default (`sigma_l = 0`): the scalar filter's trust in the model is also what
//! holds an untold dead time. Its estimate follows the model's response to the commands as
//! sent, so it runs ahead of a delayed steering by about the delay, a phase lead the loop
//! needs past its delay margin. The identifying filter follows the true, delayed steering
//! and takes that lead away: with 100 ms untold, ISO 3888-1 on the kinematic plant goes from
//! 0.069 m to 3.2 m (35 resets) at `sigma_l = 0.1`, while a 30 % slower steering gains
//! (0.0175 to 0.0073 m; docs/robustness.md, section 8).
//!
//! **Low-pass** ([`FilterKind::Lowpass`]): `tau y' = z - y` per actuator state, discretized
//! exactly with the measurement held over the step: `y(k) = y(k-1) + (1 - exp(-dt/tau))
//! (z(k) - y(k-1))`, so a step in `z` gives `y(k) = 1 - exp(-k dt / tau)` exactly.
//!
//! **None**: the measurement is returned unchanged.
//!
//! # The first step
//! [`Filter::reset`] initializes from the given state (`P = r`). The first
//! [`Filter::update`] does the same in the low-pass and no-filter modes and returns the
//! measurement. In the Kalman mode it takes the actuators to have been at rest at the
//! command acting (the controller's previous inputs) with the filter's steady-state
//! variance `P-` (the root of the scalar DARE), and updates that prior with the
//! measurement: `x = u + K (z - u)`, `K = P- / (P- + r)`. A measurement more than
//! [`REST_GATE`] innovation std devs from `u` rejects the prior (the actuator was not at
//! rest there), and the estimate starts at the measurement. So the first plan does not start
//! from one raw sample of the acceleration sensor (std dev 0.1 m/s^2), which put its first
//! command `lambda_2 |alpha_in - alpha|` of jerk off (docs/robustness.md, section 8).
//!
//! # Memory
//! [`Filter`] holds scalars only; [`Filter::update`] allocates nothing.

use serde::{Deserialize, Serialize};

use crate::error::SettingsError;
use crate::error::{non_negative, positive};
use crate::model::{Input, State, idx};

/// Which filter the filtering block runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum FilterKind {
    /// Two scalar Kalman filters on the lag model of eq. 2d/2f (module doc).
    #[default]
    Kalman,
    /// First-order low-pass filters of time constant `lowpass_tau`.
    Lowpass,
    /// No filtering: the measurement is used as it is.
    None,
}

/// Settings of the filtering block.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterParams {
    /// The filter. Default [`FilterKind::Kalman`].
    pub kind: FilterKind,
    /// Time constant `tau` of the low-pass filter \[s\]. Default 0.05 (cut-off
    /// `1 / (2 pi tau) ≈ 3.2 Hz`, above the ~0.6 Hz bandwidth of the steering lag).
    pub lowpass_tau: f64,
    /// Process noise `sigma_w` of the steering lag [rad/sqrt(s)]. Default 0.002: the plant's
    /// steering follows the same first-order lag as the model (up to its rate limit), so
    /// the model is trusted; with the default measurement noise and `dt = 0.02 s` the steady
    /// gain is `K ≈ 0.08` and the estimate's std dev about 0.28 of the measurement's. That
    /// halves the noise the TVLQR's steering-error gain passes to the command compared with
    /// 0.005 (`K ≈ 0.24`), at the same tracking error on the shipped scenarios.
    pub delta_process_std: f64,
    /// Process noise `sigma_w` of the acceleration lag [m/s^2/sqrt(s)]. Default 0.3: the
    /// actual acceleration departs from the lag model by drag and rolling resistance; at
    /// `dt = 0.02 s`, `K ≈ 0.31`, so a constant 0.2 m/s^2 model error biases the estimate
    /// by only ~0.02 m/s^2.
    pub alpha_process_std: f64,
    /// Random-walk intensity `sigma_l` of the steering lag's response coefficient
    /// `lambda_1` [1/s/sqrt(s)] in the Kalman mode; 0 (the default) keeps `lambda_1` at
    /// `vehicle.steer_lag` (the scalar filter). With `sigma_l > 0` the steering filter
    /// identifies `lambda_1` on line (module doc, "The steering lag identified"); 0.5 lets
    /// the coefficient wander by `0.5 sqrt(4) = 1 1/s` over 4 s of steering, a quarter of
    /// the default `lambda_1 = 4`, the ±30 % a real steering's lag varies by. It is off by
    /// default because it costs untold dead time its margin (module doc).
    pub steer_lag_std: f64,
    /// Measurement noise `sigma_v` on `delta` \[rad\]. Default 0.002, the default
    /// `mptrack_sim::plant::NoiseParams::delta_std`.
    pub delta_measurement_std: f64,
    /// Measurement noise `sigma_v` on `alpha` [m/s^2]. Default 0.1, the default
    /// `mptrack_sim::plant::NoiseParams::alpha_std`.
    pub alpha_measurement_std: f64,
}

impl Default for FilterParams {
    fn default() -> Self {
        Self {
            kind: FilterKind::Kalman,
            lowpass_tau: 0.05,
            delta_process_std: 0.002,
            alpha_process_std: 0.3,
            steer_lag_std: 0.0,
            delta_measurement_std: 0.002,
            alpha_measurement_std: 0.1,
        }
    }
}

impl FilterParams {
    /// Checks every setting (all are checked whatever `kind` is); the error names the field
    /// as `filter.<field>`.
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("filter.lowpass_tau", self.lowpass_tau)?;
        non_negative("filter.delta_process_std", self.delta_process_std)?;
        non_negative("filter.alpha_process_std", self.alpha_process_std)?;
        crate::error::in_range("filter.steer_lag_std", self.steer_lag_std, 0.0, MAX_LAG_STD)?;
        positive("filter.delta_measurement_std", self.delta_measurement_std)?;
        positive("filter.alpha_measurement_std", self.alpha_measurement_std)?;
        // The measurement variance is the Kalman gain's denominator when the prior variance
        // vanishes: it must not underflow (fuzz finding 15: 8.7e-322 squared to 0, and a
        // zero process noise made the gain 0/0).
        for (field, v) in [
            ("filter.delta_measurement_std", self.delta_measurement_std),
            ("filter.alpha_measurement_std", self.alpha_measurement_std),
        ] {
            crate::error::in_range(field, v, MIN_MEASUREMENT_STD, MAX_STD)?;
        }
        // Standard deviations beyond this make the filter's variances overflow to inf.
        for (field, v) in [
            ("filter.delta_process_std", self.delta_process_std),
            ("filter.alpha_process_std", self.alpha_process_std),
            ("filter.delta_measurement_std", self.delta_measurement_std),
            ("filter.alpha_measurement_std", self.alpha_measurement_std),
        ] {
            crate::error::in_range(field, v, 0.0, MAX_STD)?;
        }
        Ok(())
    }
}

/// A scalar Kalman filter on `x(k+1) = a x(k) + (1 - a) u(k) + w(k)`, `z(k) = x(k) + v(k)`
/// (module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScalarKalman {
    /// `a`, the transition coefficient.
    a: f64,
    /// `q`, the process noise variance per step.
    q: f64,
    /// `r`, the measurement noise variance.
    r: f64,
    /// `x`, the posterior estimate.
    x: f64,
    /// `P`, the posterior error variance.
    p: f64,
}

impl ScalarKalman {
    /// The filter for the lag `x' = lambda (u - x) + sigma_w w` sampled every `dt` \[s\] with
    /// measurement noise std dev `sigma_v`, initialized at `x = 0`, `P = r`.
    pub fn for_lag(lambda: f64, dt: f64, sigma_w: f64, sigma_v: f64) -> Self {
        let a = (-lambda * dt).exp();
        let q = sigma_w * sigma_w * (1.0 - a * a) / (2.0 * lambda);
        let r = sigma_v * sigma_v;
        Self {
            a,
            q,
            r,
            x: 0.0,
            p: r,
        }
    }

    /// Re-initializes at `x = z`, `P = r`.
    pub fn init(&mut self, z: f64) {
        self.x = z;
        self.p = self.r;
    }

    /// The steady-state prior variance `P-`: the positive root of the scalar DARE
    /// `P-^2 + (r (1 - a^2) - q) P- - q r = 0`.
    pub fn steady_prior(&self) -> f64 {
        steady_prior(self.a, self.q, self.r)
    }

    /// Initializes from the first measurement `z` with the actuator at rest at its command
    /// `u` (module doc, "The first step"); returns the estimate.
    pub fn init_at_rest(&mut self, z: f64, u: f64) -> f64 {
        match at_rest(z, u, self.steady_prior(), self.r) {
            Some((x, p)) => {
                self.x = x;
                self.p = p;
            }
            None => self.init(z),
        }
        self.x
    }

    /// Predicts over one step with the command `u` held, then updates with the measurement
    /// `z`; returns the posterior estimate.
    pub fn step(&mut self, z: f64, u: f64) -> f64 {
        let x_pred = self.a * self.x + (1.0 - self.a) * u;
        let p_pred = self.a * self.a * self.p + self.q;
        let k = p_pred / (p_pred + self.r);
        self.x = x_pred + k * (z - x_pred);
        self.p = (1.0 - k) * p_pred;
        self.x
    }

    /// The posterior estimate `x`.
    pub fn estimate(&self) -> f64 {
        self.x
    }

    /// The posterior error variance `P`.
    pub fn variance(&self) -> f64 {
        self.p
    }

    /// The transition coefficient `a = exp(-lambda dt)`.
    pub fn a(&self) -> f64 {
        self.a
    }

    /// The process noise variance per step `q`.
    pub fn q(&self) -> f64 {
        self.q
    }

    /// The measurement noise variance `r`.
    pub fn r(&self) -> f64 {
        self.r
    }
}

/// The positive root of `P^2 + (r (1 - a^2) - q) P - q r = 0`, the steady prior variance
/// of the scalar filter `x(k+1) = a x(k) + ... + w`, `w ~ N(0, q)`, `z = x + v`, `v ~ N(0, r)`.
fn steady_prior(a: f64, q: f64, r: f64) -> f64 {
    let c = r * (1.0 - a * a) - q;
    0.5 * (-c + (c * c + 4.0 * q * r).sqrt())
}

/// A first measurement further from the prior than this many of its innovation's standard
/// deviations rejects the prior (the actuator was not at rest at its command).
pub const REST_GATE: f64 = 3.0;

/// The Kalman update of the prior `x- = u`, `P-` with the measurement `z` (noise variance
/// `r`): `(x, P)`, or `None` when `z` fails the [`REST_GATE`].
fn at_rest(z: f64, u: f64, p_prior: f64, r: f64) -> Option<(f64, f64)> {
    let s = p_prior + r;
    let innovation = z - u;
    (innovation * innovation <= REST_GATE * REST_GATE * s).then(|| {
        let k = p_prior / s;
        (u + k * innovation, (1.0 - k) * p_prior)
    })
}

/// The steering filter with its lag identified: an extended Kalman filter on
/// `[delta, lambda_1]` (module doc, "The steering lag identified").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LagKalman {
    /// The model's `lambda_1` \[1/s\]: the prior, and the centre of the clamp.
    lambda_model: f64,
    /// Feedback step `dt` \[s\].
    dt: f64,
    /// `sigma_w`, the process noise of the lag [rad/sqrt(s)].
    sigma_w: f64,
    /// `q_l = sigma_l^2 dt`, the random walk of `lambda_1` per step [1/s^2].
    q_l: f64,
    /// `r`, the measurement noise variance [rad^2].
    r: f64,
    /// The estimates `delta` \[rad\] and `lambda_1` \[1/s\].
    x: f64,
    lambda: f64,
    /// The posterior covariance `[[p11, p12], [p12, p22]]`.
    p11: f64,
    p12: f64,
    p22: f64,
}

/// The identified `lambda_1` stays within this factor of the model's either way: the EKF
/// linearizes in `lambda_1`, and a coefficient 3x off is no longer a lag the model's
/// structure explains (a rate limit, a dead time).
pub const LAG_RANGE: f64 = 3.0;

/// The prior standard deviation of `lambda_1`, as a fraction of the model's value: the
/// ±30 % a real steering's lag varies by with speed and load.
pub const LAG_PRIOR_FRACTION: f64 = 0.3;

/// Largest `filter.steer_lag_std` [1/s/sqrt(s)]: a random walk this fast lets `lambda_1`
/// cross its whole [`LAG_RANGE`] within a step, which identifies nothing.
pub const MAX_LAG_STD: f64 = 100.0;

impl LagKalman {
    /// The filter for the lag of the model coefficient `lambda` \[1/s\] sampled every `dt`
    /// \[s\]; `sigma_w`, `sigma_v` as for [`ScalarKalman::for_lag`], `sigma_l` the random
    /// walk of `lambda_1` [1/s/sqrt(s)]. Initialized at `delta = 0`, `lambda_1 = lambda`.
    pub fn new(lambda: f64, dt: f64, sigma_w: f64, sigma_v: f64, sigma_l: f64) -> Self {
        let r = sigma_v * sigma_v;
        let prior = LAG_PRIOR_FRACTION * lambda;
        Self {
            lambda_model: lambda,
            dt,
            sigma_w,
            q_l: sigma_l * sigma_l * dt,
            r,
            x: 0.0,
            lambda,
            p11: r,
            p12: 0.0,
            p22: prior * prior,
        }
    }

    /// Re-initializes `delta = z`, `P11 = r`; the identified `lambda_1` and its variance
    /// are kept (the steering has not changed), their correlation with `delta` dropped.
    pub fn init(&mut self, z: f64) {
        self.x = z;
        self.p11 = self.r;
        self.p12 = 0.0;
    }

    /// [`ScalarKalman::init_at_rest`] for `delta`, with the model's `lambda_1`; the
    /// coefficient and its variance are kept.
    pub fn init_at_rest(&mut self, z: f64, u: f64) -> f64 {
        let a = (-self.lambda_model * self.dt).exp();
        let q = self.sigma_w * self.sigma_w * (1.0 - a * a) / (2.0 * self.lambda_model);
        match at_rest(z, u, steady_prior(a, q, self.r), self.r) {
            Some((x, p)) => {
                self.x = x;
                self.p11 = p;
                self.p12 = 0.0;
            }
            None => self.init(z),
        }
        self.x
    }

    /// Predicts over one step with the command `u` held, then updates with the measurement
    /// `z`; returns the posterior `delta`.
    ///
    /// ```text
    /// a = exp(-lambda dt),   delta- = a delta + (1 - a) u,   lambda- = lambda
    /// F = [[a, dt a (u - delta)], [0, 1]],   Q = diag(q(lambda), sigma_l^2 dt)
    /// P- = F P F' + Q,   K = P- H' / (P-_11 + r),  H = [1, 0]
    /// ```
    pub fn step(&mut self, z: f64, u: f64) -> f64 {
        let l = self.lambda;
        let a = (-l * self.dt).exp();
        let x_pred = a * self.x + (1.0 - a) * u;
        let f12 = self.dt * a * (u - self.x);
        let q_x = self.sigma_w * self.sigma_w * (1.0 - a * a) / (2.0 * l);
        // P- = F P F' + Q with F = [[a, f12], [0, 1]].
        let p11 = a * a * self.p11 + 2.0 * a * f12 * self.p12 + f12 * f12 * self.p22 + q_x;
        let p12 = a * self.p12 + f12 * self.p22;
        let p22 = self.p22 + self.q_l;
        let s = p11 + self.r;
        let (k1, k2) = (p11 / s, p12 / s);
        let innovation = z - x_pred;
        self.x = x_pred + k1 * innovation;
        self.lambda = (l + k2 * innovation)
            .clamp(self.lambda_model / LAG_RANGE, self.lambda_model * LAG_RANGE);
        self.p11 = (1.0 - k1) * p11;
        self.p12 = (1.0 - k1) * p12;
        self.p22 = p22 - k2 * p12;
        self.x
    }

    /// The posterior `delta` \[rad\].
    pub fn estimate(&self) -> f64 {
        self.x
    }

    /// The identified `lambda_1` \[1/s\].
    pub fn lambda(&self) -> f64 {
        self.lambda
    }

    /// The posterior variances of `delta` [rad^2] and `lambda_1` [1/s^2].
    pub fn variances(&self) -> (f64, f64) {
        (self.p11, self.p22)
    }
}

/// The filtering block (module doc), called once per feedback step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Filter {
    params: FilterParams,
    /// Feedback step `dt` \[s\].
    dt: f64,
    /// `1 - exp(-dt / tau)`, the low-pass gain per step.
    lowpass_gain: f64,
    /// Kalman filter of `delta` (with `filter.steer_lag_std = 0`).
    delta: ScalarKalman,
    /// Kalman filter of `delta` identifying `lambda_1` (with `filter.steer_lag_std > 0`).
    delta_lag: Option<LagKalman>,
    /// Kalman filter of `alpha`.
    alpha: ScalarKalman,
    /// The last output.
    x_hat: State,
    initialized: bool,
}

impl Filter {
    /// A filter for the feedback step `dt` \[s\], with the prediction model's response
    /// coefficients `steer_lag = lambda_1` and `accel_lag = lambda_2` [1/s]
    /// ([`crate::model::KinematicParams`]).
    ///
    /// Errors name the field: `filter.<field>`, `vehicle.steer_lag`, `vehicle.accel_lag` or
    /// `filter.dt`.
    pub fn new(
        params: FilterParams,
        steer_lag: f64,
        accel_lag: f64,
        dt: f64,
    ) -> Result<Self, SettingsError> {
        params.validate()?;
        positive("vehicle.steer_lag", steer_lag)?;
        positive("vehicle.accel_lag", accel_lag)?;
        positive("filter.dt", dt)?;
        Ok(Self {
            params,
            dt,
            lowpass_gain: 1.0 - (-dt / params.lowpass_tau).exp(),
            delta: ScalarKalman::for_lag(
                steer_lag,
                dt,
                params.delta_process_std,
                params.delta_measurement_std,
            ),
            delta_lag: (params.steer_lag_std > 0.0).then(|| {
                LagKalman::new(
                    steer_lag,
                    dt,
                    params.delta_process_std,
                    params.delta_measurement_std,
                    params.steer_lag_std,
                )
            }),
            alpha: ScalarKalman::for_lag(
                accel_lag,
                dt,
                params.alpha_process_std,
                params.alpha_measurement_std,
            ),
            x_hat: State::zeros(),
            initialized: false,
        })
    }

    /// The settings.
    pub fn params(&self) -> &FilterParams {
        &self.params
    }

    /// The feedback step `dt` \[s\].
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The Kalman filter of `delta` (advanced only in [`FilterKind::Kalman`] mode).
    pub fn delta_filter(&self) -> &ScalarKalman {
        &self.delta
    }

    /// The steering filter identifying `lambda_1` (`filter.steer_lag_std > 0`; advanced
    /// only in [`FilterKind::Kalman`] mode).
    pub fn delta_lag_filter(&self) -> Option<&LagKalman> {
        self.delta_lag.as_ref()
    }

    /// The steering lag's response coefficient `lambda_1` \[1/s\] the steering filter
    /// holds: identified with `filter.steer_lag_std > 0` in the Kalman mode, else the
    /// model's.
    pub fn steer_lag(&self) -> f64 {
        match (&self.delta_lag, self.params.kind) {
            (Some(f), FilterKind::Kalman) => f.lambda(),
            _ => -(self.delta.a().ln()) / self.dt,
        }
    }

    /// The Kalman filter of `alpha` (advanced only in [`FilterKind::Kalman`] mode).
    pub fn alpha_filter(&self) -> &ScalarKalman {
        &self.alpha
    }

    /// The last output, `None` before the first update or reset.
    pub fn estimate(&self) -> Option<State> {
        self.initialized.then_some(self.x_hat)
    }

    /// Re-initializes from `x` (as if `x` were the first measurement).
    pub fn reset(&mut self, x: &State) {
        self.delta.init(x[idx::DELTA]);
        if let Some(f) = &mut self.delta_lag {
            f.init(x[idx::DELTA]);
        }
        self.alpha.init(x[idx::ALPHA]);
        self.x_hat = *x;
        self.initialized = true;
    }

    /// The filtered 6-state from the measurement `measured` taken at the end of a feedback
    /// step, during which the command `u_cmd` was held (the input applied over the step
    /// that just ended, *not* the one about to be computed). The first call initializes
    /// (module doc, "The first step").
    ///
    /// # Memory
    /// Allocates nothing.
    pub fn update(&mut self, measured: &State, u_cmd: &Input) -> State {
        if !self.initialized {
            self.reset(measured);
            if self.params.kind == FilterKind::Kalman {
                let (z, u) = (measured[idx::DELTA], u_cmd[idx::DELTA_IN]);
                self.x_hat[idx::DELTA] = match &mut self.delta_lag {
                    Some(f) => f.init_at_rest(z, u),
                    None => self.delta.init_at_rest(z, u),
                };
                self.x_hat[idx::ALPHA] = self
                    .alpha
                    .init_at_rest(measured[idx::ALPHA], u_cmd[idx::ALPHA_IN]);
            }
            return self.x_hat;
        }
        let mut x = *measured;
        match self.params.kind {
            FilterKind::Kalman => {
                let (z, u) = (measured[idx::DELTA], u_cmd[idx::DELTA_IN]);
                x[idx::DELTA] = match &mut self.delta_lag {
                    Some(f) => f.step(z, u),
                    None => self.delta.step(z, u),
                };
                x[idx::ALPHA] = self.alpha.step(measured[idx::ALPHA], u_cmd[idx::ALPHA_IN]);
            }
            FilterKind::Lowpass => {
                for i in [idx::DELTA, idx::ALPHA] {
                    x[i] = self.x_hat[i] + self.lowpass_gain * (measured[i] - self.x_hat[i]);
                }
            }
            FilterKind::None => {}
        }
        self.x_hat = x;
        x
    }
}

/// Largest standard deviation of the filter's noise models (rad or m/s^2): far above any
/// actuator's range, and small enough that the variances stay finite.
pub const MAX_STD: f64 = 100.0;

/// Smallest standard deviation of a measurement noise model (rad or m/s^2): far below any
/// sensor's, and its square (1e-18) far from underflow.
pub const MIN_MEASUREMENT_STD: f64 = 1e-9;

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    const DT: f64 = 0.02;
    const STEER_LAG: f64 = 4.0;
    const ACCEL_LAG: f64 = 2.5;

    /// `P` converges geometrically with ratio `((1 - K) a)^2 < 0.6` per step; after 2000
    /// steps only rounding (a few ulps of the recursion) is left.
    const RICCATI_REL_TOL: f64 = 1e-12;
    /// The low-pass recursion is exact in closed form; 100 steps round by ~100 ulps of 1.
    const LOWPASS_TOL: f64 = 1e-13;
    /// The error sequence is AR(1) with correlation `rho = (1 - K) a < 0.72`; the sample
    /// variance of `n = 20000` has relative std `sqrt(2 (1 + rho^2) / (n (1 - rho^2))) <
    /// 0.02`, so 0.1 is five of those.
    const SAMPLE_VAR_REL_TOL: f64 = 0.1;

    fn filter(kind: FilterKind) -> Filter {
        let p = FilterParams {
            kind,
            ..Default::default()
        };
        Filter::new(p, STEER_LAG, ACCEL_LAG, DT).unwrap()
    }

    /// The Kalman mode with the scalar steering filter (`lambda_1` not identified).
    fn scalar_filter() -> Filter {
        let p = FilterParams {
            steer_lag_std: 0.0,
            ..Default::default()
        };
        Filter::new(p, STEER_LAG, ACCEL_LAG, DT).unwrap()
    }

    /// `sigma_l` of the identifying filter's tests [1/s/sqrt(s)].
    const SIGMA_L: f64 = 0.5;

    /// The Kalman mode identifying `lambda_1` with `sigma_l = SIGMA_L`.
    fn lag_filter() -> Filter {
        let p = FilterParams {
            steer_lag_std: SIGMA_L,
            ..Default::default()
        };
        Filter::new(p, STEER_LAG, ACCEL_LAG, DT).unwrap()
    }

    /// Posterior steady-state variance of the scalar filter from the closed-form root of
    /// the scalar DARE `P- = a^2 P- r / (P- + r) + q`.
    fn dare_posterior(lambda: f64, sigma_w: f64, sigma_v: f64) -> f64 {
        let a = (-lambda * DT).exp();
        let q = sigma_w.powi(2) * (1.0 - a * a) / (2.0 * lambda);
        let r = sigma_v.powi(2);
        // P-^2 + (r (1 - a^2) - q) P- - q r = 0, positive root.
        let c = r * (1.0 - a * a) - q;
        let p_prior = 0.5 * (-c + (c * c + 4.0 * q * r).sqrt());
        p_prior * r / (p_prior + r)
    }

    #[test]
    fn kalman_steady_state_variance_solves_scalar_dare() {
        let p = FilterParams::default();
        let pd = dare_posterior(STEER_LAG, p.delta_process_std, p.delta_measurement_std);
        let pa = dare_posterior(ACCEL_LAG, p.alpha_process_std, p.alpha_measurement_std);
        // At rest (u = delta) the lag's coefficient does not enter the prediction
        // (F_12 = dt a (u - delta) = 0), so the identifying filter's delta variance obeys
        // the same scalar DARE, and lambda_1 stays the model's exactly.
        let (mut f, mut g) = (scalar_filter(), lag_filter());
        let x = State::new(0.0, 0.0, 0.0, 0.01, 10.0, 0.2);
        for _ in 0..2000 {
            f.update(&x, &Input::new(0.01, 0.2));
            g.update(&x, &Input::new(0.01, 0.2));
        }
        let vd = f.delta_filter().variance();
        let va = f.alpha_filter().variance();
        let vg = g.delta_lag_filter().unwrap().variances().0;
        assert!((vd / pd - 1.0).abs() < RICCATI_REL_TOL, "{vd} vs {pd}");
        assert!((va / pa - 1.0).abs() < RICCATI_REL_TOL, "{va} vs {pa}");
        assert!((vg / pd - 1.0).abs() < RICCATI_REL_TOL, "{vg} vs {pd}");
        assert_eq!(g.steer_lag(), STEER_LAG);
        assert!((f.steer_lag() / STEER_LAG - 1.0).abs() < 1e-12);
    }

    /// A steering `factor` times slower than the model (`lambda_true = lambda / factor`),
    /// driven by steps of +-0.03 rad every second and measured with the default noise:
    /// the identified coefficient after `seconds`, and its posterior std dev.
    fn identify(factor: f64, seconds: f64, seed: u64) -> (f64, f64) {
        let mut f = lag_filter();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let sv = FilterParams::default().delta_measurement_std;
        let a = (-STEER_LAG / factor * DT).exp();
        let mut x = State::new(0.0, 0.0, 0.0, 0.0, 20.0, 0.0);
        let mut u = Input::zeros();
        for k in 0..(seconds / DT) as usize {
            let mut z = x;
            z[idx::DELTA] += sv * Distribution::<f64>::sample(&StandardNormal, &mut rng);
            f.update(&z, &u);
            u[0] = if (k / 50) % 2 == 0 { 0.03 } else { -0.03 };
            x[idx::DELTA] = a * x[idx::DELTA] + (1.0 - a) * u[0];
        }
        let lag = f.delta_lag_filter().unwrap();
        (lag.lambda(), lag.variances().1.sqrt())
    }

    #[test]
    fn the_steering_filter_identifies_a_slower_or_faster_lag() {
        // The random walk of SIGMA_L = 0.5 1/s/sqrt(s) keeps the posterior std dev near
        // sqrt(sigma_l^2 T_mem) ~ 0.4 1/s (the filter forgets over a few seconds, as it
        // must to follow a lag that changes with speed and load), so the filter's own
        // 2 sigma is the consistency bound. The identification must also tell a 30 % slower
        // or faster steering from the model's: within a third of that, 10 % of the truth.
        for (factor, seed) in [(1.3, 1), (0.7, 2), (1.0, 3)] {
            let truth = STEER_LAG / factor;
            let (lambda, sd) = identify(factor, 30.0, seed);
            let err = (lambda - truth).abs();
            assert!(
                err < 2.0 * sd && err < 0.1 * truth,
                "factor {factor}: identified {lambda}, truth {truth}, std {sd}"
            );
        }
    }

    #[test]
    fn the_identified_lag_stays_within_its_range() {
        // A steering 10x slower than the model is beyond what a lag mismatch explains:
        // the coefficient stops at the range's edge, and the estimate stays finite.
        let (lambda, sd) = identify(10.0, 30.0, 4);
        assert!(lambda >= STEER_LAG / LAG_RANGE && lambda.is_finite() && sd.is_finite());
        assert!(lambda < STEER_LAG / 1.5, "{lambda}");
    }

    #[test]
    fn kalman_error_variance_matches_riccati_on_a_simulated_lag() {
        let p = FilterParams::default();
        let mut f = scalar_filter();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut normal = || -> f64 { StandardNormal.sample(&mut rng) };
        // Truth: the exact discretization of the lags with the process noise the filter
        // assumes, independently written here.
        let lags = [STEER_LAG, ACCEL_LAG];
        let sw = [p.delta_process_std, p.alpha_process_std];
        let sv = [p.delta_measurement_std, p.alpha_measurement_std];
        let a = lags.map(|l| (-l * DT).exp());
        let qs = [0, 1].map(|j| sw[j] * (1.0 - a[j] * a[j]).sqrt() / (2.0 * lags[j]).sqrt());
        let chan = [idx::DELTA, idx::ALPHA];
        let mut x = State::new(5.0, 1.0, 0.1, 0.0, 12.0, 0.0);
        let n = 20_000;
        let (mut raw, mut filt) = ([0.0; 2], [0.0; 2]);
        let mut u = Input::zeros();
        for k in 0..=n {
            let mut z = x;
            for j in 0..2 {
                z[chan[j]] += sv[j] * normal();
            }
            let xh = f.update(&z, &u);
            for i in [idx::S, idx::Y, idx::THETA, idx::V] {
                assert_eq!(xh[i], z[i]);
            }
            if k > 100 {
                for j in 0..2 {
                    raw[j] += (z[chan[j]] - x[chan[j]]).powi(2);
                    filt[j] += (xh[chan[j]] - x[chan[j]]).powi(2);
                }
            }
            let t = k as f64 * DT;
            u = Input::new(0.05 * (0.5 * t).sin(), 1.5 * (0.3 * t).cos());
            for j in 0..2 {
                x[chan[j]] = a[j] * x[chan[j]] + (1.0 - a[j]) * u[j] + qs[j] * normal();
            }
        }
        let m = (n - 100) as f64;
        for j in 0..2 {
            let (raw_var, filt_var) = (raw[j] / m, filt[j] / m);
            let expected = dare_posterior(lags[j], sw[j], sv[j]);
            assert!(filt_var < raw_var, "channel {j}: {filt_var} >= {raw_var}");
            assert!(
                (filt_var / expected - 1.0).abs() < SAMPLE_VAR_REL_TOL,
                "channel {j}: {filt_var} vs {expected}"
            );
        }
    }

    #[test]
    fn lowpass_step_matches_closed_form() {
        let tau = FilterParams::default().lowpass_tau;
        let mut f = filter(FilterKind::Lowpass);
        f.update(&State::zeros(), &Input::zeros());
        let step = State::new(1.0, 2.0, 3.0, 1.0, 4.0, 1.0);
        for k in 1..=100 {
            let y = f.update(&step, &Input::zeros());
            let expected = 1.0 - (-(k as f64) * DT / tau).exp();
            assert!((y[idx::DELTA] - expected).abs() < LOWPASS_TOL, "k = {k}");
            assert!((y[idx::ALPHA] - expected).abs() < LOWPASS_TOL, "k = {k}");
            assert_eq!(
                [y[idx::S], y[idx::Y], y[idx::THETA], y[idx::V]],
                [1.0, 2.0, 3.0, 4.0]
            );
        }
    }

    #[test]
    fn none_passes_through_and_first_call_initializes() {
        let z1 = State::new(1.0, 2.0, 0.1, 0.02, 10.0, 0.5);
        let z2 = State::new(1.2, 2.0, 0.1, 0.03, 10.1, 0.7);
        let mut f = filter(FilterKind::None);
        assert_eq!(f.estimate(), None);
        assert_eq!(f.update(&z1, &Input::zeros()), z1);
        assert_eq!(f.update(&z2, &Input::zeros()), z2);
        for kind in [FilterKind::Kalman, FilterKind::Lowpass] {
            let mut f = filter(kind);
            assert_eq!(f.update(&z1, &Input::new(0.3, -2.0)), z1);
            assert_ne!(f.update(&z2, &Input::zeros()), z2);
            f.reset(&z2);
            assert_eq!(f.estimate(), Some(z2));
            assert_eq!(
                f.delta_filter().variance(),
                FilterParams::default().delta_measurement_std.powi(2)
            );
        }
    }

    #[test]
    fn the_first_kalman_step_updates_the_rest_prior_or_rejects_it() {
        let p = FilterParams::default();
        // The steady prior of the scalar DARE, from the posterior computed independently:
        // P = P- r / (P- + r)  <=>  P- = P r / (r - P).
        let prior = |lambda: f64, sw: f64, sv: f64| {
            let post = dare_posterior(lambda, sw, sv);
            post * sv * sv / (sv * sv - post)
        };
        let (pd, pa) = (
            prior(STEER_LAG, p.delta_process_std, p.delta_measurement_std),
            prior(ACCEL_LAG, p.alpha_process_std, p.alpha_measurement_std),
        );
        let (rd, ra) = (
            p.delta_measurement_std.powi(2),
            p.alpha_measurement_std.powi(2),
        );
        let u = Input::new(0.01, 0.2);
        // Within the gate: one noise sigma off the command on both channels.
        let z = State::new(1.0, 2.0, 0.1, 0.01 + 0.002, 10.0, 0.2 - 0.1);
        for mut f in [scalar_filter(), lag_filter()] {
            let x = f.update(&z, &u);
            let want_d = 0.01 + pd / (pd + rd) * 0.002;
            let want_a = 0.2 - pa / (pa + ra) * 0.1;
            assert!(
                (x[idx::DELTA] - want_d).abs() < 1e-15,
                "{} vs {want_d}",
                x[idx::DELTA]
            );
            assert!(
                (x[idx::ALPHA] - want_a).abs() < 1e-15,
                "{} vs {want_a}",
                x[idx::ALPHA]
            );
            for i in [idx::S, idx::Y, idx::THETA, idx::V] {
                assert_eq!(x[i], z[i]);
            }
        }
        // Beyond the gate (a car already steering 0.05 rad): the measurement.
        let z = State::new(1.0, 2.0, 0.1, 0.05, 10.0, 0.2);
        for mut f in [scalar_filter(), lag_filter()] {
            let x = f.update(&z, &u);
            assert_eq!(x[idx::DELTA], 0.05);
            assert!((x[idx::ALPHA] - 0.2).abs() < 1e-15);
        }
    }

    #[test]
    fn validate_names_the_field() {
        let p = FilterParams {
            lowpass_tau: 0.0,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().field, "filter.lowpass_tau");
        let p = FilterParams {
            alpha_measurement_std: 0.0,
            ..Default::default()
        };
        assert_eq!(
            p.validate().unwrap_err().field,
            "filter.alpha_measurement_std"
        );
        let e = Filter::new(FilterParams::default(), STEER_LAG, ACCEL_LAG, -1.0).unwrap_err();
        assert_eq!(e.field, "filter.dt");
    }

    #[test]
    fn params_deserialize() {
        let p: FilterParams = toml::from_str("kind = \"lowpass\"\nlowpass_tau = 0.1\n").unwrap();
        assert_eq!(p.kind, FilterKind::Lowpass);
        assert_eq!(p.lowpass_tau, 0.1);
        assert_eq!(
            p.delta_process_std,
            FilterParams::default().delta_process_std
        );
        let p: FilterParams = toml::from_str("kind = \"none\"").unwrap();
        assert_eq!(p.kind, FilterKind::None);
        assert_eq!(
            toml::from_str::<FilterParams>("").unwrap(),
            FilterParams::default()
        );
        assert!(toml::from_str::<FilterParams>("tau = 0.1").is_err());
    }
}
