//! The closed loop of Sec. IV.B: controller, nonlinear plant, noisy sensor; its log and
//! metrics.
//!
//! Each feedback step `k` (`t_k = t_0 + k dt_fb`): the sensor measures the plant, the
//! controller computes the command from the measurement, and the plant integrates under a
//! zero-order hold of the command over `dt_fb`. The log records the plant, the filtered
//! and nominal states, the reference, the inputs and the plant's path-frame errors against
//! the reference.

use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::faults::{FaultCounts, FaultSettings, FaultState};
use crate::plant::{Plant, PlantParams, Sensor};
use mptrack::baseline::{Baseline, BaselineSettings, Setup};
use mptrack::control::{
    Controller, ControllerConfig, ControllerSettings, FeedbackFeedforward, StepOutput, StepStatus,
};
use mptrack::error::{Error, SettingsError};
use mptrack::estimate::FilterParams;
use mptrack::lqr::LqrSettings;
use mptrack::model::{Input, KinematicParams, NX, State, idx};
use mptrack::optimizer::OptimizerSettings;
use mptrack::reference::{PathErrors, Reference};

/// `[simulation]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationSettings {
    /// Duration of the closed-loop run \[s\]. Default 15 (the paper's first 15 s).
    pub duration: f64,
    /// Seed of the measurement noise (ChaCha8). Default 1.
    pub seed: u64,
    /// Initial plant state `[s, y, theta, delta, v, alpha]`; default: the reference at its
    /// start with `delta = alpha = 0`.
    #[serde(default, deserialize_with = "mptrack::serde_len::option_array")]
    pub initial_state: Option<[f64; NX]>,
}

impl Default for SimulationSettings {
    fn default() -> Self {
        Self {
            duration: 15.0,
            seed: 1,
            initial_state: None,
        }
    }
}

impl SimulationSettings {
    /// Checks the fields; errors name `simulation.<field>`.
    pub fn validate(&self) -> Result<(), SettingsError> {
        mptrack::error::positive("simulation.duration", self.duration)?;
        mptrack::error::in_range("simulation.duration", self.duration, 0.0, MAX_DURATION)?;
        if let Some(x) = self.initial_state {
            for (i, lim) in INITIAL_STATE_LIMITS.iter().enumerate() {
                mptrack::error::in_range(
                    format!("simulation.initial_state[{i}]"),
                    x[i],
                    -lim,
                    *lim,
                )?;
            }
        }
        Ok(())
    }
}

/// Longest simulated run \[s\] (an hour).
pub const MAX_DURATION: f64 = 3600.0;

/// Most feedback steps of one run: the log holds one row of ~0.5 kB per step (250 MB at
/// the cap).
pub const MAX_STEPS: usize = 500_000;

/// `|x_i|` bounds of a given initial state `[s, y, theta, delta, v, alpha]`: 1000 km,
/// 1000 km, 100 rad, pi/2 rad, 150 m/s, 100 m/s^2.
pub const INITIAL_STATE_LIMITS: [f64; NX] =
    [1e6, 1e6, 100.0, std::f64::consts::FRAC_PI_2, 150.0, 100.0];

/// One feedback step of the log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogRow {
    /// Time \[s\].
    pub t: f64,
    /// Plant state (alpha: the actual acceleration).
    pub plant: State,
    /// Filtered state.
    pub est: State,
    /// Nominal state.
    pub nom: State,
    /// Reference state.
    pub reference: State,
    /// Feedforward input.
    pub u_ff: Input,
    /// Feedback input.
    pub u_fb: Input,
    /// Applied (saturated) input.
    pub u_cmd: Input,
    /// Plant errors against the reference in its path frame.
    pub err: PathErrors,
    /// Whether the command was clipped.
    pub saturated: bool,
    /// What the controller did in this step, with its cause.
    pub status: StepStatus,
    /// The trajectory optimization's report, if a QP was solved in this step.
    pub qp: Option<QpReport>,
    /// Whether the optimizer's initial state was reset to the measured state.
    pub reset: bool,
}

/// What a QP solve of one step reported, without its wall-clock time (that is in
/// [`SimResult::solve_time_us`], so that logs of the same seed stay bit-identical).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpReport {
    /// Outcome.
    pub status: mptrack::qp::SolveStatus,
    /// Solver iterations.
    pub iterations: usize,
    /// Objective at the returned point.
    pub objective: f64,
}

/// Number of columns of a log row ([`LOG_COLUMNS`]).
pub const LOG_WIDTH: usize = 35;

/// The columns of `log.csv`, in the order of [`LogRow::values`]: time \[s\]; the plant,
/// filtered, nominal and reference states (`s, y, theta, delta, v, alpha`, no prefix and
/// prefixes `est_`, `nom_`, `ref_`); the feedforward, feedback and applied inputs
/// (`delta_*` \[rad\], `alpha_*` [m/s^2]); the plant's path-frame errors against the
/// reference (`e_lon`, `e_lat` \[m\], `e_heading` \[rad\], `e_speed` [m/s]).
pub const LOG_COLUMNS: [&str; LOG_WIDTH] = [
    "t",
    "s",
    "y",
    "theta",
    "delta",
    "v",
    "alpha",
    "est_s",
    "est_y",
    "est_theta",
    "est_delta",
    "est_v",
    "est_alpha",
    "nom_s",
    "nom_y",
    "nom_theta",
    "nom_delta",
    "nom_v",
    "nom_alpha",
    "ref_s",
    "ref_y",
    "ref_theta",
    "ref_delta",
    "ref_v",
    "ref_alpha",
    "delta_ff",
    "alpha_ff",
    "delta_fb",
    "alpha_fb",
    "delta_cmd",
    "alpha_cmd",
    "e_lon",
    "e_lat",
    "e_heading",
    "e_speed",
];

impl LogRow {
    /// The row's values in the order of [`LOG_COLUMNS`].
    pub fn values(&self) -> [f64; LOG_WIDTH] {
        let mut v = [0.0; LOG_WIDTH];
        v[0] = self.t;
        for (j, x) in [&self.plant, &self.est, &self.nom, &self.reference]
            .iter()
            .enumerate()
        {
            v[1 + NX * j..1 + NX * (j + 1)].copy_from_slice(x.as_slice());
        }
        let u = 1 + 4 * NX;
        v[u..u + 6].copy_from_slice(&[
            self.u_ff[0],
            self.u_ff[1],
            self.u_fb[0],
            self.u_fb[1],
            self.u_cmd[0],
            self.u_cmd[1],
        ]);
        v[u + 6..].copy_from_slice(&[self.err.lon, self.err.lat, self.err.heading, self.err.speed]);
        v
    }
}

/// Summary statistics of a sample of durations \[us\].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct TimeStats {
    /// Mean \[us\].
    pub mean: f64,
    /// Median \[us\].
    pub p50: f64,
    /// 99th percentile \[us\].
    pub p99: f64,
    /// Largest \[us\].
    pub max: f64,
}

impl TimeStats {
    /// Statistics of `samples` \[us\] (zeros for an empty sample).
    pub fn of(samples: &[f64]) -> Self {
        if samples.is_empty() {
            return Self::default();
        }
        let mut s = samples.to_vec();
        s.sort_by(f64::total_cmp);
        Self {
            mean: s.iter().sum::<f64>() / s.len() as f64,
            p50: percentile(&s, 0.5),
            p99: percentile(&s, 0.99),
            max: s[s.len() - 1],
        }
    }
}

/// Percentile `p` in \[0, 1\] of sorted samples, by nearest rank (NaN when empty).
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = (p * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// The four tracking errors.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct ErrorStats {
    /// Longitudinal \[m\].
    pub lon: f64,
    /// Lateral \[m\].
    pub lat: f64,
    /// Heading \[rad\].
    pub heading: f64,
    /// Speed [m/s].
    pub speed: f64,
}

/// QP statistics over a run.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct QpStats {
    /// Optimizer solves.
    pub solves: usize,
    /// Solves that did not return `Solved`.
    pub failures: usize,
    /// Largest iteration count.
    pub iterations_max: usize,
    /// Build + solve times of the trajectory optimization \[us\].
    pub solve_time_us: TimeStats,
}

/// TVLQR statistics over a run.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct LqrStats {
    /// Backward passes.
    pub updates: usize,
    /// Pass times \[us\].
    pub time_us: TimeStats,
}

/// Stability margins of the TVLQR's steering loop over a run (`mptrack::margins`: the first
/// stage of the gains in force, on the design model), sampled at the first TVLQR pass of
/// each second of the run ([`MARGIN_INTERVAL`]). All zero when nothing was sampled (a
/// baseline, the feedforward alone).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct MarginStats {
    /// Passes sampled.
    pub samples: usize,
    /// Samples whose loop gain never reaches 1 (no crossover: unbounded margins); they do
    /// not enter the extremes below.
    pub without_crossover: usize,
    /// Smallest delay margin \[s\]: the dead time at the steering input the loop tolerates.
    pub min_delay_margin: f64,
    /// Smallest phase margin \[deg\].
    pub min_phase_margin_deg: f64,
    /// Largest gain crossover \[rad/s\].
    pub max_crossover: f64,
}

/// Run time between two margin samples \[s\].
pub const MARGIN_INTERVAL: f64 = 1.0;

impl MarginStats {
    fn add(&mut self, m: &mptrack::margins::Margins) {
        self.samples += 1;
        match m.crossover {
            None => self.without_crossover += 1,
            Some(wc) => {
                let first = self.samples - self.without_crossover == 1;
                let pm = m.phase_margin.to_degrees();
                if first {
                    (
                        self.min_delay_margin,
                        self.min_phase_margin_deg,
                        self.max_crossover,
                    ) = (m.delay_margin, pm, wc);
                } else {
                    self.min_delay_margin = self.min_delay_margin.min(m.delay_margin);
                    self.min_phase_margin_deg = self.min_phase_margin_deg.min(pm);
                    self.max_crossover = self.max_crossover.max(wc);
                }
            }
        }
    }
}

/// Metrics of a closed-loop run (`metrics.json`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Metrics {
    /// RMS of the path-frame errors.
    pub rms: ErrorStats,
    /// Largest absolute path-frame errors.
    pub max: ErrorStats,
    /// RMS of the plant's errors against the nominal trajectory (in the nominal's path
    /// frame): how well the feedback tracks what the optimizer planned.
    pub rms_to_nominal: ErrorStats,
    /// Largest absolute errors against the nominal.
    pub max_to_nominal: ErrorStats,
    /// Optimizer statistics.
    pub qp: QpStats,
    /// TVLQR statistics.
    pub lqr: LqrStats,
    /// Stability margins of the TVLQR's steering loop.
    pub margins: MarginStats,
    /// Largest `|a_y|` of the plant [m/s^2] ([`Plant::lateral_acceleration`]: `v^2 tan(delta)
    /// / L` on the kinematic plant, the tyre forces over the mass on the single-track one).
    pub max_abs_lateral_accel: f64,
    /// Largest `|d alpha / dt|` of the plant [m/s^3].
    pub max_abs_jerk: f64,
    /// Largest `|d delta / dt|` of the plant [rad/s].
    pub max_abs_steer_rate: f64,
    /// Feedback steps whose command `u_ff + u_fb` was clipped to the input limits.
    pub input_limit_violations: usize,
    /// Optimizer-state resets to the measured state.
    pub resets: usize,
    /// Simulated time over wall-clock time.
    pub realtime_factor: f64,
    /// What the fault injection did (`[faults]`; all zero without it).
    pub faults: FaultCounts,
}

/// A finished run.
#[derive(Debug, Clone, PartialEq)]
pub struct SimResult {
    /// One row per feedback step.
    pub log: Vec<LogRow>,
    /// Metrics.
    pub metrics: Metrics,
    /// Build + solve time of the trajectory optimization \[us\] per log row, `None` in
    /// the rows where no QP was solved (wall clock: differs between runs).
    pub solve_time_us: Vec<Option<f64>>,
    /// Wall-clock time of the run.
    pub wall_time: Duration,
}

/// Runs the closed loop for `duration` seconds from the plant's current state, starting
/// at time `t0` \[s\] of the reference.
/// `progress(fraction)` is called now and then for a progress display.
#[allow(clippy::too_many_arguments)] // the loop's parts are independent inputs
pub fn run(
    controller: &mut dyn Controller,
    plant: &mut Plant,
    sensor: &mut Sensor,
    faults: &mut FaultState,
    reference: &Reference,
    t0: f64,
    duration: f64,
    progress: &mut dyn FnMut(f64),
) -> SimResult {
    let dt = controller.dt();
    let steps = (duration / dt + 1e-9).floor() as usize;
    let mut log = Vec::with_capacity(steps);
    let mut solve_us = Vec::new();
    let mut lqr_us = Vec::new();
    let mut step_solve_us = Vec::with_capacity(steps);
    let mut m = Metrics::default();
    let mut next_margin_t = f64::NEG_INFINITY;
    let mut analysis = Duration::ZERO;
    let start = Instant::now();
    for k in 0..steps {
        let t = t0 + k as f64 * dt;
        let Tick {
            plant: x,
            out,
            lateral_acceleration,
            ..
        } = tick(controller, plant, sensor, faults, t, dt);
        if let Some(info) = out.solve {
            m.qp.solves += 1;
            if info.status != mptrack::qp::SolveStatus::Solved {
                m.qp.failures += 1;
            }
            m.qp.iterations_max = m.qp.iterations_max.max(info.iterations);
            solve_us.push(info.solve_time.as_secs_f64() * 1e6);
        } else if out.status.is_optimizer_failure() {
            // The optimizer rejected its input before building a QP (reference too short):
            // an attempted trajectory optimization that failed.
            m.qp.solves += 1;
            m.qp.failures += 1;
        }
        step_solve_us.push(out.solve.map(|i| i.solve_time.as_secs_f64() * 1e6));
        if let Some(d) = out.lqr_time {
            lqr_us.push(d.as_secs_f64() * 1e6);
            if t >= next_margin_t {
                // An analysis of the run, not part of the loop: kept out of its wall time.
                let started = Instant::now();
                if let Some(mg) = controller.steering_margins() {
                    m.margins.add(&mg);
                }
                next_margin_t = t + MARGIN_INTERVAL;
                analysis += started.elapsed();
            }
        }
        m.resets += usize::from(out.reset);
        match out.status {
            StepStatus::InjectedFailure { .. } => faults.counts.solver_failures += 1,
            StepStatus::DeadlineMissed { .. } => faults.counts.deadline_misses += 1,
            _ => {}
        }
        m.input_limit_violations += usize::from(out.saturated);
        m.max_abs_lateral_accel = m.max_abs_lateral_accel.max(lateral_acceleration.abs());
        let r = reference.sample(t);
        log.push(LogRow {
            t,
            plant: x,
            est: out.x_est,
            nom: out.x_nom,
            reference: r,
            u_ff: out.u_ff,
            u_fb: out.u_fb,
            u_cmd: out.u_cmd,
            err: mptrack::reference::path_errors(&r, &x),
            saturated: out.saturated,
            status: out.status,
            qp: out.solve.map(|i| QpReport {
                status: i.status,
                iterations: i.iterations,
                objective: i.objective,
            }),
            reset: out.reset,
        });
        if k % 50 == 0 {
            progress(k as f64 / steps as f64);
        }
    }
    progress(1.0);
    let wall = start.elapsed().saturating_sub(analysis);
    // Error statistics.
    let n = log.len().max(1) as f64;
    let mut sq = ErrorStats::default();
    let mut sq_nom = ErrorStats::default();
    let acc = |sq: &mut ErrorStats, mx: &mut ErrorStats, e: &PathErrors| {
        sq.lon += e.lon * e.lon;
        sq.lat += e.lat * e.lat;
        sq.heading += e.heading * e.heading;
        sq.speed += e.speed * e.speed;
        mx.lon = mx.lon.max(e.lon.abs());
        mx.lat = mx.lat.max(e.lat.abs());
        mx.heading = mx.heading.max(e.heading.abs());
        mx.speed = mx.speed.max(e.speed.abs());
    };
    for row in &log {
        acc(&mut sq, &mut m.max, &row.err);
        let e_nom = mptrack::reference::path_errors(&row.nom, &row.plant);
        acc(&mut sq_nom, &mut m.max_to_nominal, &e_nom);
    }
    let rms = |sq: &ErrorStats| ErrorStats {
        lon: (sq.lon / n).sqrt(),
        lat: (sq.lat / n).sqrt(),
        heading: (sq.heading / n).sqrt(),
        speed: (sq.speed / n).sqrt(),
    };
    m.rms = rms(&sq);
    m.rms_to_nominal = rms(&sq_nom);
    for w in log.windows(2) {
        let (a, b) = (&w[0].plant, &w[1].plant);
        m.max_abs_jerk = m
            .max_abs_jerk
            .max(((b[idx::ALPHA] - a[idx::ALPHA]) / dt).abs());
        m.max_abs_steer_rate = m
            .max_abs_steer_rate
            .max(((b[idx::DELTA] - a[idx::DELTA]) / dt).abs());
    }
    m.qp.solve_time_us = TimeStats::of(&solve_us);
    m.lqr.updates = lqr_us.len();
    m.lqr.time_us = TimeStats::of(&lqr_us);
    m.realtime_factor = duration / wall.as_secs_f64().max(1e-12);
    m.faults = faults.counts;
    SimResult {
        log,
        metrics: m,
        solve_time_us: step_solve_us,
        wall_time: wall,
    }
}

/// One step of a closed loop, what [`ClosedLoop::step`] reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    /// Time of the step \[s\].
    pub t: f64,
    /// The plant's state at `t`, before the step's command acts.
    pub plant: State,
    /// What the controller did.
    pub out: StepOutput,
    /// The plant's lateral acceleration at `t` \[m/s^2\].
    pub lateral_acceleration: f64,
    /// Wall time of the controller's step alone (not the sensor, the faults or the plant).
    pub controller_time: Duration,
}

/// One step of the loop at time `t`: the sensor measures the plant (through the
/// measurement faults), the controller steps, and the plant advances by `dt` under the
/// command (through the actuation faults). The one loop body of [`run`] and
/// [`ClosedLoop::step`].
fn tick(
    controller: &mut dyn Controller,
    plant: &mut Plant,
    sensor: &mut Sensor,
    faults: &mut FaultState,
    t: f64,
    dt: f64,
) -> Tick {
    let x = plant.state();
    let y = faults.measurement(t, sensor.measure(&x));
    let started = Instant::now();
    let out = controller.step(t, &y);
    let controller_time = started.elapsed();
    let lateral_acceleration = plant.lateral_acceleration();
    plant.advance(&faults.actuation(t, out.u_cmd), dt);
    Tick {
        t,
        plant: x,
        out,
        lateral_acceleration,
        controller_time,
    }
}

/// The controller of a closed loop, chosen by `[controller] scheme`.
#[derive(Debug)]
pub enum LoopController {
    /// The paper's feedback-feedforward scheme (`full`, `feedforward`, `feedback`).
    Tracking(Box<FeedbackFeedforward>),
    /// A baseline (`pure_pursuit`, `stanley`, `lateral_mpc`).
    Baseline(Box<Baseline>),
}

impl LoopController {
    /// The feedback-feedforward scheme, if that is what runs.
    pub fn tracking(&self) -> Option<&FeedbackFeedforward> {
        match self {
            LoopController::Tracking(c) => Some(c),
            LoopController::Baseline(_) => None,
        }
    }

    /// The baseline, if one runs.
    pub fn baseline(&self) -> Option<&Baseline> {
        match self {
            LoopController::Tracking(_) => None,
            LoopController::Baseline(b) => Some(b),
        }
    }
}

impl Controller for LoopController {
    fn step(&mut self, t: f64, y: &State) -> StepOutput {
        match self {
            LoopController::Tracking(c) => c.step(t, y),
            LoopController::Baseline(c) => c.step(t, y),
        }
    }

    fn dt(&self) -> f64 {
        match self {
            LoopController::Tracking(c) => c.dt(),
            LoopController::Baseline(c) => c.dt(),
        }
    }

    fn steering_margins(&self) -> Option<mptrack::margins::Margins> {
        match self {
            LoopController::Tracking(c) => c.steering_margins(),
            LoopController::Baseline(c) => c.steering_margins(),
        }
    }
}

/// Everything a closed-loop run needs, assembled from settings.
pub struct ClosedLoop {
    /// The controller.
    pub controller: LoopController,
    /// The plant.
    pub plant: Plant,
    /// The sensor.
    pub sensor: Sensor,
    /// The reference, extended to cover the run plus one horizon.
    pub reference: Reference,
    /// Whether the reference had to be extended at constant speed and heading.
    pub extended: bool,
    /// Start time \[s\] (the reference's first time).
    pub t0: f64,
    /// Run duration \[s\].
    pub duration: f64,
    /// The sensor and actuator faults of `[faults]`.
    pub faults: FaultState,
}

/// The settings of a closed-loop run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ClosedLoopSettings {
    /// Prediction model.
    pub vehicle: KinematicParams,
    /// Optimizer.
    pub optimizer: OptimizerSettings,
    /// TVLQR.
    pub feedback: LqrSettings,
    /// Scheme.
    pub controller: ControllerSettings,
    /// The baseline controllers (used when the scheme is one of them).
    pub baseline: BaselineSettings,
    /// Plant.
    pub plant: PlantParams,
    /// Filter.
    pub filter: FilterParams,
    /// Run.
    pub simulation: SimulationSettings,
    /// `u(t-1), ...` at the start.
    pub previous_inputs: Vec<Input>,
    /// Fault injection.
    pub faults: FaultSettings,
}

impl ClosedLoopSettings {
    /// The controller's own settings bundle.
    pub fn controller_config(&self) -> ControllerConfig {
        ControllerConfig {
            vehicle: self.vehicle,
            optimizer: self.optimizer.clone(),
            feedback: self.feedback.clone(),
            controller: self.controller,
            filter: self.filter,
        }
    }
}

impl ClosedLoop {
    /// Assembles the loop. A reference shorter than the run plus one optimizer horizon is
    /// extended at constant speed and heading (`extended` tells).
    pub fn new(s: &ClosedLoopSettings, reference: &Reference) -> Result<Self, Error> {
        s.simulation.validate()?;
        s.plant.validate()?;
        // Validate before the reference is extended on the optimizer's grid (a zero or
        // absurd `optimizer.dt` must be a named error, not an endless extension).
        let config = s.controller_config();
        config.validate()?;
        s.faults.validate()?;
        let steps = s.simulation.duration / s.feedback.dt;
        // The loop runs floor(duration / dt) steps (`run`): none would log nothing.
        if (steps + 1e-9).floor() < 1.0 {
            return Err(SettingsError::new(
                "simulation.duration",
                format!(
                    "{} s is shorter than one feedback step (feedback.dt = {} s): the run would \
                     compute nothing",
                    s.simulation.duration, s.feedback.dt
                ),
            )
            .with_value(s.simulation.duration)
            .into());
        }
        if steps > MAX_STEPS as f64 {
            return Err(SettingsError::new(
                "simulation.duration",
                format!(
                    "{} s at feedback.dt = {} s is {steps:.0} steps, more than {MAX_STEPS}",
                    s.simulation.duration, s.feedback.dt
                ),
            )
            .into());
        }
        let t0 = reference.t_start();
        let horizon = s
            .optimizer
            .horizon_time()
            .max(s.feedback.dt * s.feedback.horizon_steps(s.optimizer.horizon_time()) as f64)
            .max(s.baseline.lateral_mpc.dt * s.baseline.lateral_mpc.horizon as f64);
        let t_need = t0 + s.simulation.duration + horizon + s.optimizer.dt;
        let extended = t_need > reference.t_end();
        let reference = reference.extended_to(t_need, s.optimizer.dt)?;
        let x0 = match s.simulation.initial_state {
            Some(x) => State::from(x),
            None => reference.rest_state(t0),
        };
        let plant = Plant::new(s.plant, &x0)?;
        let sensor = Sensor::new(s.plant.noise, s.simulation.seed)?;
        let controller = match s.controller.scheme.baseline() {
            None => {
                let mut c =
                    FeedbackFeedforward::new(&config, reference.clone(), &s.previous_inputs)?;
                if let Some(f) = s.faults.solve_faults(s.simulation.seed) {
                    c = c.with_solve_faults(f);
                }
                if let Some(clock) = s.faults.clock() {
                    c = c.with_clock(clock);
                }
                LoopController::Tracking(Box::new(c))
            }
            Some(kind) => {
                s.feedback.validate()?;
                LoopController::Baseline(Box::new(Baseline::new(
                    kind,
                    &s.baseline,
                    &Setup::new(&config),
                    reference.clone(),
                )?))
            }
        };
        Ok(Self {
            controller,
            plant,
            sensor,
            reference,
            extended,
            t0,
            duration: s.simulation.duration,
            faults: FaultState::new(s.faults),
        })
    }

    /// Number of steps of the run, `floor(duration / dt)` (as [`ClosedLoop::run`] runs).
    pub fn steps(&self) -> usize {
        (self.duration / self.controller.dt() + 1e-9).floor() as usize
    }

    /// Step `k` of the run (time `t0 + k dt`) for a caller's own loop (benchmarks,
    /// profiling): the same step as [`ClosedLoop::run`]'s, without its log and metrics.
    /// Call it for `k = 0, 1, ..., steps() - 1` in order.
    pub fn step(&mut self, k: usize) -> Tick {
        let dt = self.controller.dt();
        let t = self.t0 + k as f64 * dt;
        tick(
            &mut self.controller,
            &mut self.plant,
            &mut self.sensor,
            &mut self.faults,
            t,
            dt,
        )
    }

    /// Runs the loop.
    pub fn run(&mut self, progress: &mut dyn FnMut(f64)) -> SimResult {
        run(
            &mut self.controller,
            &mut self.plant,
            &mut self.sensor,
            &mut self.faults,
            &self.reference,
            self.t0,
            self.duration,
            progress,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The state columns are the state names with their prefixes, in state order.
    #[test]
    fn log_columns_follow_the_state_layout() {
        for (j, pre) in ["", "est_", "nom_", "ref_"].iter().enumerate() {
            for (i, n) in idx::NAMES.iter().enumerate() {
                assert_eq!(LOG_COLUMNS[1 + NX * j + i], format!("{pre}{n}"));
            }
        }
    }

    /// Every field lands in its named column.
    #[test]
    fn log_values_follow_the_columns() {
        let st = |o: f64| State::from_fn(|i, _| o + i as f64);
        let row = LogRow {
            t: 0.5,
            plant: st(10.0),
            est: st(20.0),
            nom: st(30.0),
            reference: st(40.0),
            u_ff: Input::new(1.0, 2.0),
            u_fb: Input::new(3.0, 4.0),
            u_cmd: Input::new(5.0, 6.0),
            err: PathErrors {
                lon: 7.0,
                lat: 8.0,
                heading: 9.0,
                speed: 10.0,
            },
            saturated: false,
            status: StepStatus::Solved,
            qp: None,
            reset: false,
        };
        let v = row.values();
        let at = |name: &str| v[LOG_COLUMNS.iter().position(|c| *c == name).unwrap()];
        assert_eq!(at("t"), 0.5);
        assert_eq!(at("alpha"), 15.0);
        assert_eq!(at("est_s"), 20.0);
        assert_eq!(at("nom_theta"), 32.0);
        assert_eq!(at("ref_v"), 44.0);
        assert_eq!(at("alpha_ff"), 2.0);
        assert_eq!(at("delta_fb"), 3.0);
        assert_eq!(at("alpha_cmd"), 6.0);
        assert_eq!(at("e_lon"), 7.0);
        assert_eq!(at("e_speed"), 10.0);
    }
}
