//! Fault injection (`[faults]` in a scenario file): what a real car's controller meets and
//! must survive.
//!
//! | fault | key | what happens | the controller's fallback |
//! |---|---|---|---|
//! | solver failure | `solver_failure_every = k`, `solver_failure_probability = p` | every k-th trajectory optimization (from the first), or each with probability `p` (ChaCha8 seeded by `simulation.seed`), is treated as failed | `StepStatus::InjectedFailure`: the previous nominal stays in force, then the raw reference |
//! | late solve | `[controller] solve_deadline_us` (with `solve_time_us` to make every solve take that long on an injected clock) | a solve past the deadline is not used | `StepStatus::DeadlineMissed`, as above |
//! | sensor dropout | `[faults.dropout] start, duration, mode = "nan" \| "stale"` | the measurement is NaN, or frozen at its last value, for `duration` s | NaN: `StepStatus::MeasurementRejected`, the command is held; stale: the controller tracks on the frozen state |
//! | stuck actuator | `[faults.stuck] start, duration` | the plant receives the command of `start` for `duration` s, whatever is sent | none needed: the feedback sees the error and catches up afterwards |
//! | measurement spike | `[faults.spike] time, offset = [6 numbers]` | `offset` is added to one measurement | the Kalman filter (on `delta`, `alpha`) and one 0.02 s step of feedback absorb it |
//!
//! Each is counted in `metrics.json` under `faults`.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardUniform};
use serde::{Deserialize, Serialize};

use mptrack::SettingsError;
use mptrack::control::{Clock, SolveFaults};
use mptrack::error::{in_range, non_negative};
use mptrack::model::{Input, NX, State};

/// A window of time `[start, start + duration)` \[s\].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Window {
    /// Start \[s\], on the run's clock.
    pub start: f64,
    /// Length \[s\], >= 0.
    pub duration: f64,
}

impl Window {
    fn contains(&self, t: f64) -> bool {
        t >= self.start && t < self.start + self.duration
    }

    fn validate(&self, field: &str) -> Result<(), SettingsError> {
        in_range(format!("{field}.start"), self.start, -1e6, 1e6)?;
        in_range(format!("{field}.duration"), self.duration, 0.0, 1e6)
    }
}

/// What a dropped-out sensor delivers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DropoutMode {
    /// Every component NaN.
    #[default]
    Nan,
    /// The last measurement before the dropout, again and again.
    Stale,
}

/// `[faults.dropout]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dropout {
    /// Start \[s\].
    pub start: f64,
    /// Length \[s\].
    pub duration: f64,
    /// `"nan"` (default) or `"stale"`.
    #[serde(default)]
    pub mode: DropoutMode,
}

/// `[faults.spike]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spike {
    /// Time of the spiked measurement (the first step at or after it) \[s\].
    pub time: f64,
    /// Added to `[s, y, theta, delta, v, alpha]` (m, m, rad, rad, m/s, m/s^2).
    #[serde(deserialize_with = "mptrack::serde_len::array")]
    pub offset: [f64; NX],
}

/// `[faults]`: all off by default.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultSettings {
    /// Every k-th trajectory optimization fails (0 = never). Default 0.
    pub solver_failure_every: u64,
    /// Each trajectory optimization fails with this probability, in [0, 1]. Default 0.
    pub solver_failure_probability: f64,
    /// Replace the wall clock of the solve deadline by one on which every trajectory
    /// optimization takes this long \[us\] (deterministic deadline tests). Default none.
    pub solve_time_us: Option<f64>,
    /// Sensor dropout.
    pub dropout: Option<Dropout>,
    /// Stuck actuator.
    pub stuck: Option<Window>,
    /// Measurement spike.
    pub spike: Option<Spike>,
}

impl FaultSettings {
    /// Checks every field; errors name `faults.<field>`.
    pub fn validate(&self) -> Result<(), SettingsError> {
        in_range(
            "faults.solver_failure_probability",
            self.solver_failure_probability,
            0.0,
            1.0,
        )?;
        if let Some(us) = self.solve_time_us {
            non_negative("faults.solve_time_us", us)?;
        }
        if let Some(d) = &self.dropout {
            Window {
                start: d.start,
                duration: d.duration,
            }
            .validate("faults.dropout")?;
        }
        if let Some(w) = &self.stuck {
            w.validate("faults.stuck")?;
        }
        if let Some(s) = &self.spike {
            in_range("faults.spike.time", s.time, -1e6, 1e6)?;
            for (i, v) in s.offset.iter().enumerate() {
                in_range(format!("faults.spike.offset[{i}]"), *v, -1e6, 1e6)?;
            }
        }
        Ok(())
    }

    /// Whether any fault is configured.
    pub fn any(&self) -> bool {
        *self != FaultSettings::default()
    }

    /// The controller's solver-failure predicate, if any (`seed`: the run's seed).
    pub fn solve_faults(&self, seed: u64) -> Option<SolveFaults> {
        let (every, p) = (self.solver_failure_every, self.solver_failure_probability);
        if every == 0 && p == 0.0 {
            return None;
        }
        // A stream of its own, so that the sensor noise does not change with it.
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_FA17);
        Some(Box::new(move |k| {
            let draw: f64 = StandardUniform.sample(&mut rng);
            (every > 0 && k % every == every - 1) || draw < p
        }))
    }

    /// The injected clock, if `solve_time_us` is set: each trajectory optimization reads it
    /// before and after its solve, and every read advances it by the solve time (so the two
    /// reads are `solve_time_us` apart, to rounding).
    pub fn clock(&self) -> Option<Clock> {
        let us = self.solve_time_us?;
        let mut reads: u64 = 0;
        Some(Box::new(move || {
            reads += 1;
            // Whole multiples of the step: the difference of two reads is exact.
            reads as f64 * us * 1e-6
        }))
    }
}

/// Counts of what was injected, `metrics.json`'s `faults`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FaultCounts {
    /// Trajectory optimizations failed on purpose.
    pub solver_failures: usize,
    /// Solves past `controller.solve_deadline_us`.
    pub deadline_misses: usize,
    /// Feedback steps with a dropped-out measurement.
    pub dropout_steps: usize,
    /// Feedback steps with the actuator stuck.
    pub stuck_steps: usize,
    /// Spiked measurements.
    pub spikes: usize,
}

/// The state of the sensor and actuator faults during one run.
#[derive(Debug, Clone)]
pub struct FaultState {
    settings: FaultSettings,
    last_measurement: Option<State>,
    stuck_command: Option<Input>,
    spiked: bool,
    /// What was injected so far.
    pub counts: FaultCounts,
}

impl FaultState {
    /// No fault has happened yet.
    pub fn new(settings: FaultSettings) -> Self {
        Self {
            settings,
            last_measurement: None,
            stuck_command: None,
            spiked: false,
            counts: FaultCounts::default(),
        }
    }

    /// The measurement the controller receives at `t` instead of `y`.
    pub fn measurement(&mut self, t: f64, y: State) -> State {
        let mut out = y;
        if let Some(s) = &self.settings.spike
            && !self.spiked
            && t >= s.time
        {
            out += State::from(s.offset);
            self.spiked = true;
            self.counts.spikes += 1;
        }
        if let Some(d) = &self.settings.dropout
            && t >= d.start
            && t < d.start + d.duration
        {
            self.counts.dropout_steps += 1;
            return match d.mode {
                DropoutMode::Nan => State::repeat(f64::NAN),
                DropoutMode::Stale => self.last_measurement.unwrap_or(out),
            };
        }
        self.last_measurement = Some(out);
        out
    }

    /// The command the plant receives at `t` when `u` is sent.
    pub fn actuation(&mut self, t: f64, u: Input) -> Input {
        match &self.settings.stuck {
            Some(w) if w.contains(t) => {
                self.counts.stuck_steps += 1;
                *self.stuck_command.get_or_insert(u)
            }
            _ => {
                self.stuck_command = None;
                u
            }
        }
    }
}
