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
//! **Low-pass** ([`FilterKind::Lowpass`]): `tau y' = z - y` per actuator state, discretized
//! exactly with the measurement held over the step: `y(k) = y(k-1) + (1 - exp(-dt/tau))
//! (z(k) - y(k-1))`, so a step in `z` gives `y(k) = 1 - exp(-k dt / tau)` exactly.
//!
//! **None**: the measurement is returned unchanged.
//!
//! The first [`Filter::update`] (and [`Filter::reset`]) initializes from the given state
//! (`P = r`) and returns it unchanged.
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

/// The filtering block (module doc), called once per feedback step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Filter {
    params: FilterParams,
    /// Feedback step `dt` \[s\].
    dt: f64,
    /// `1 - exp(-dt / tau)`, the low-pass gain per step.
    lowpass_gain: f64,
    /// Kalman filter of `delta`.
    delta: ScalarKalman,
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
        self.alpha.init(x[idx::ALPHA]);
        self.x_hat = *x;
        self.initialized = true;
    }

    /// The filtered 6-state from the measurement `measured` taken at the end of a feedback
    /// step, during which the command `u_cmd` was held (the input applied over the step
    /// that just ended, *not* the one about to be computed). The first call initializes from
    /// `measured` and returns it unchanged.
    ///
    /// # Memory
    /// Allocates nothing.
    pub fn update(&mut self, measured: &State, u_cmd: &Input) -> State {
        if !self.initialized {
            self.reset(measured);
            return *measured;
        }
        let mut x = *measured;
        match self.params.kind {
            FilterKind::Kalman => {
                x[idx::DELTA] = self.delta.step(measured[idx::DELTA], u_cmd[idx::DELTA_IN]);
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
        let mut f = filter(FilterKind::Kalman);
        let x = State::new(0.0, 0.0, 0.0, 0.01, 10.0, 0.2);
        for _ in 0..2000 {
            f.update(&x, &Input::new(0.01, 0.2));
        }
        let pd = dare_posterior(STEER_LAG, p.delta_process_std, p.delta_measurement_std);
        let pa = dare_posterior(ACCEL_LAG, p.alpha_process_std, p.alpha_measurement_std);
        let vd = f.delta_filter().variance();
        let va = f.alpha_filter().variance();
        assert!((vd / pd - 1.0).abs() < RICCATI_REL_TOL, "{vd} vs {pd}");
        assert!((va / pa - 1.0).abs() < RICCATI_REL_TOL, "{va} vs {pa}");
    }

    #[test]
    fn kalman_error_variance_matches_riccati_on_a_simulated_lag() {
        let p = FilterParams::default();
        let mut f = filter(FilterKind::Kalman);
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
