//! The Python package `mptrack`: a thin layer over the Rust crates.
//!
//! It converts and validates Python values (`convert`) and calls the library; all logic
//! stays in Rust. Bad input raises `ValueError` naming the argument or the TOML field; a
//! solver that fails is a status, never an exception. `optimize` and `run` release the GIL.
//! Everything taken from the simulation world goes through `world`.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use mptrack::baseline::{Baseline, BaselineSettings, Setup};
use mptrack::control::{Controller as _, ControllerConfig, FeedbackFeedforward, StepStatus};
use mptrack::model::{Input, NX, State, idx};
use mptrack::optimizer::{TrajectoryOptimizer, WorkingFrame};
use mptrack::qp::SolverKind;
use mptrack::reference::Reference;
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::PyDict;
use serde::Deserialize;

mod convert;
mod world;

use convert::{lib_error, value_error};

/// The sections of a controller configuration.
const CONTROLLER_SECTIONS: [&str; 5] = ["vehicle", "optimizer", "feedback", "controller", "filter"];

/// Reads `config=` into the controller's settings and checks each section
/// (`ControllerConfig::validate_sections`: what `optimize` needs).
fn controller_config(obj: Option<&Bound<'_, PyAny>>) -> PyResult<ControllerConfig> {
    controller_config_from(&convert::config_source(obj, "config")?)
}

/// [`controller_config`] from a configuration already read.
fn controller_config_from(source: &convert::ConfigSource) -> PyResult<ControllerConfig> {
    let c: ControllerConfig = convert::settings(source, &CONTROLLER_SECTIONS)?;
    c.validate_sections().map_err(|e| lib_error("config", e))?;
    Ok(c)
}

/// The `[baseline]` section of a configuration: the baselines' settings.
#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct BaselineSection {
    baseline: BaselineSettings,
}

/// The QP backend named by `solver=` (`None` keeps the configuration's).
fn solver_kind(solver: Option<&str>) -> PyResult<Option<SolverKind>> {
    let Some(name) = solver else {
        return Ok(None);
    };
    toml::Value::String(name.to_string())
        .try_into::<SolverKind>()
        .map(Some)
        .map_err(|_| {
            value_error(format!(
                "solver: must be \"own\", \"clarabel\" or \"riccati\", got {name:?}"
            ))
        })
}

/// The members of the Python `mptrack.StepStatus`, in the order of [`StepStatus::NAMES`].
static STEP_STATUS_MEMBERS: PyOnceLock<Vec<Py<PyAny>>> = PyOnceLock::new();

/// `status` as its `mptrack.StepStatus` member (looked up once per process).
fn step_status<'py>(py: Python<'py>, status: &StepStatus) -> PyResult<Bound<'py, PyAny>> {
    let members = STEP_STATUS_MEMBERS.get_or_try_init(py, || -> PyResult<_> {
        let class = py.import("mptrack._status")?.getattr("StepStatus")?;
        StepStatus::NAMES
            .iter()
            .map(|name| class.call1((*name,)).map(Bound::unbind))
            .collect()
    })?;
    let i = StepStatus::NAMES
        .iter()
        .position(|name| *name == status.as_str())
        .expect("StepStatus::NAMES holds every status");
    Ok(members[i].bind(py).clone())
}

/// The control law of a `Controller`: the paper's scheme (`controller.scheme` `"full"`,
/// `"feedforward"`, `"feedback"`) or a baseline (`"pure_pursuit"`, `"stanley"`,
/// `"lateral_mpc"`).
enum Law {
    Tracking(Box<FeedbackFeedforward>),
    Baseline(Box<Baseline>),
}

/// The streaming feedback-feedforward controller (Fig. 1 of the paper), or a baseline.
///
/// `Controller(config=None, previous_inputs=None)`: `config` is `None` (the paper's
/// defaults), a dict of TOML sections (`{"optimizer": {"horizon": 30}}`) or the path of a
/// TOML file (a scenario file works: the `[vehicle]`, `[optimizer]`, `[feedback]`,
/// `[controller]`, `[filter]` and `[baseline]` sections are read, the others ignored).
/// `controller.scheme` chooses the law: the paper's scheme or a baseline (pure pursuit,
/// Stanley, the lateral MPC, as `mptrack run` runs them).
/// `previous_inputs` are `u(t-1), u(t-2), ...` as `(M, 2)` rows `[delta_in, alpha_in]`.
/// Call `set_reference` before the first `step`.
#[pyclass(module = "mptrack")]
struct Controller {
    config: ControllerConfig,
    baseline: BaselineSettings,
    previous_inputs: Vec<Input>,
    inner: Mutex<Option<Law>>,
}

#[pymethods]
impl Controller {
    #[new]
    #[pyo3(signature = (config=None, previous_inputs=None))]
    fn new(
        config: Option<&Bound<'_, PyAny>>,
        previous_inputs: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let source = convert::config_source(config, "config")?;
        let config = controller_config_from(&source)?;
        let BaselineSection { baseline } = convert::settings(&source, &["baseline"])?;
        baseline.validate().map_err(|e| lib_error("config", e))?;
        let previous_inputs = match previous_inputs {
            Some(p) if !p.is_none() => convert::inputs(p, "previous_inputs")?,
            _ => Vec::new(),
        };
        // The checks across sections too (feedback.dt divides optimizer.dt, the headroom
        // leaves a box, ...): a configuration that passes makes a Rust controller.
        config.validate().map_err(|e| lib_error("config", e))?;
        Ok(Self {
            config,
            baseline,
            previous_inputs,
            inner: Mutex::new(None),
        })
    }

    /// The feedback interval `feedback.dt` [s]: call `step` this often.
    #[getter]
    fn dt(&self) -> f64 {
        self.config.feedback.dt
    }

    /// The optimizer interval `optimizer.dt` [s]: the optimizer runs this often.
    #[getter]
    fn optimizer_dt(&self) -> f64 {
        self.config.optimizer.dt
    }

    /// Replaces the reference (world coordinates), e.g. when the planner publishes a new
    /// trajectory. `ref` is a `(K, 5)` array with columns `t, s, y, theta, v` or a `(K, 7)`
    /// array with columns `t, s, y, theta, delta, v, alpha` (time, then the state in its
    /// order); times strictly increasing [s, m, m, rad, rad, m/s, m/s^2]. It takes effect at
    /// the next optimizer instant (the first call sets it at once). The reference must cover
    /// the time the controller runs plus one horizon, or the steps report
    /// `"reference_too_short"`. A baseline takes its reference once: a second call raises
    /// `ValueError`.
    #[pyo3(name = "set_reference", signature = (r#ref))]
    fn set_reference(&self, r#ref: &Bound<'_, PyAny>) -> PyResult<()> {
        let reference = convert::reference(r#ref, "ref")?;
        let mut inner = self.inner.lock().expect("controller lock");
        match inner.as_mut() {
            Some(Law::Tracking(c)) => c.set_reference(reference).map_err(|e| lib_error("ref", e)),
            Some(Law::Baseline(_)) => Err(value_error(format!(
                "ref: controller.scheme = \"{}\" is a baseline, which takes its reference once \
                 (in the first set_reference); make a new Controller for a new reference",
                self.config.controller.scheme.as_str()
            ))),
            None => {
                let law = match self.config.controller.scheme.baseline() {
                    None => Law::Tracking(Box::new(
                        FeedbackFeedforward::new(&self.config, reference, &self.previous_inputs)
                            .map_err(|e| lib_error("ref", e))?,
                    )),
                    Some(kind) => Law::Baseline(Box::new(
                        Baseline::new(kind, &self.baseline, &Setup::new(&self.config), reference)
                            .map_err(|e| lib_error("ref", e))?,
                    )),
                };
                *inner = Some(law);
                Ok(())
            }
        }
    }

    /// One feedback step at time `t` [s] (not earlier than the previous step's) with the
    /// measured state `x = [s, y, theta, delta, v, alpha]`, filtered by the built-in
    /// `[filter]`. Returns a `StepOutput`; its `command` is what to apply until the next
    /// step. A measurement that is not finite is rejected with a status (the previous
    /// command is held), as is a time that goes backwards. A time that is not finite (NaN,
    /// an infinity) is a `ValueError` naming `t`: it is no time at all, not one going
    /// backwards (the controller is left as it was).
    fn step(&self, t: f64, x: &Bound<'_, PyAny>) -> PyResult<StepOutput> {
        finite_time(t)?;
        let y = convert::state_any(x, "x")?;
        let mut inner = self.inner.lock().expect("controller lock");
        Ok(StepOutput(match law(&mut inner)? {
            Law::Tracking(c) => c.step(t, &y),
            Law::Baseline(b) => b.step(t, &y),
        }))
    }

    /// Like `step`, with the caller's own state estimate `x_est` (world coordinates)
    /// instead of the built-in filter: the estimator seam (the paper's scheme only; a
    /// baseline raises `ValueError`).
    fn step_with_estimate(&self, t: f64, x_est: &Bound<'_, PyAny>) -> PyResult<StepOutput> {
        finite_time(t)?;
        let x = convert::state_any(x_est, "x_est")?;
        let mut inner = self.inner.lock().expect("controller lock");
        match law(&mut inner)? {
            Law::Tracking(c) => Ok(StepOutput(c.step_with_estimate(t, &x))),
            Law::Baseline(_) => Err(value_error(format!(
                "x_est: controller.scheme = \"{}\" is a baseline, which filters the measurement \
                 itself: call step",
                self.config.controller.scheme.as_str()
            ))),
        }
    }

    /// The error of the last optimizer call that returned one (for example the reference
    /// too short), as text; `None` after a call that built its QP (and for a baseline).
    #[getter]
    fn last_error(&self) -> Option<String> {
        let inner = self.inner.lock().expect("controller lock");
        match inner.as_ref() {
            Some(Law::Tracking(c)) => c.last_error().map(|e| e.to_string()),
            _ => None,
        }
    }

    /// Optimizer solves so far that did not return `"solved"` (0 for a baseline).
    #[getter]
    fn failures(&self) -> usize {
        let inner = self.inner.lock().expect("controller lock");
        match inner.as_ref() {
            Some(Law::Tracking(c)) => c.failures(),
            _ => 0,
        }
    }

    fn __repr__(&self) -> String {
        format!(
            "Controller(scheme={:?}, dt={}, optimizer_dt={}, horizon={})",
            self.config.controller.scheme.as_str(),
            self.config.feedback.dt,
            self.config.optimizer.dt,
            self.config.optimizer.horizon
        )
    }
}

/// The law of a controller that has its reference, else the error that says to set one.
fn law(inner: &mut Option<Law>) -> PyResult<&mut Law> {
    inner
        .as_mut()
        .ok_or_else(|| value_error("ref: no reference yet: call set_reference(ref) before step"))
}

/// What the controller did in one step. Arrays are float64 copies.
#[pyclass(module = "mptrack", frozen)]
struct StepOutput(mptrack::StepOutput);

fn status_detail(s: &StepStatus) -> Option<String> {
    match s {
        StepStatus::KeptNominal { solve } | StepStatus::ReferenceFallback { solve } => {
            Some(format!("the QP returned {}", solve.as_str()))
        }
        StepStatus::ReferenceTooShort { short_by, fallback } => Some(format!(
            "the reference ends {short_by:.3} s before the horizon{}",
            if *fallback {
                "; tracking the raw reference"
            } else {
                ""
            }
        )),
        StepStatus::OptimizerError { fallback } => Some(format!(
            "the optimizer rejected its input{}",
            if *fallback {
                "; tracking the raw reference"
            } else {
                ""
            }
        )),
        StepStatus::TimeWentBackwards { previous } => Some(format!(
            "t is earlier than the previous step's {previous} s (or not finite); the previous \
             command is held"
        )),
        StepStatus::MeasurementRejected => {
            Some("the measurement is not finite; the previous command is held".into())
        }
        _ => None,
    }
}

#[pymethods]
impl StepOutput {
    /// What happened, a `mptrack.StepStatus` (a `str`): `"tracking"`, `"solved"`,
    /// `"kept_nominal"`, `"reference_fallback"`, `"reference_too_short"`,
    /// `"optimizer_error"`, `"deadline_missed"`, `"injected_failure"`, `"reference_loaded"`,
    /// `"measurement_rejected"` or `"time_went_backwards"`.
    #[getter]
    fn status<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        step_status(py, &self.0.status)
    }

    /// The cause of a status other than tracking or solved, in words; else `None`.
    #[getter]
    fn detail(&self) -> Option<String> {
        status_detail(&self.0.status)
    }

    /// By how much the reference falls short of the horizon [s] (`"reference_too_short"`).
    #[getter]
    fn short_by(&self) -> Option<f64> {
        match self.0.status {
            StepStatus::ReferenceTooShort { short_by, .. } => Some(short_by),
            _ => None,
        }
    }

    /// The QP's status when the optimizer ran a solve in this step
    /// (`"solved"`, `"max_iterations"`, `"infeasible"`, `"numerical_error"`), else `None`.
    #[getter]
    fn solve_status(&self) -> Option<&'static str> {
        self.0.solve.map(|i| i.status.as_str())
    }

    /// Build + solve time of the trajectory optimization that ran in this step \[us\]
    /// (wall clock), else `None`: the QP's share of a step's time.
    #[getter]
    fn solve_us(&self) -> Option<f64> {
        self.0.solve.map(|i| i.solve_time.as_secs_f64() * 1e6)
    }

    /// The command `[delta_in, alpha_in]` [rad, m/s^2], saturated to the input limits.
    #[getter]
    fn command<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vector(py, self.0.u_cmd.as_slice())
    }

    /// The feedforward part `[delta_in, alpha_in]`.
    #[getter]
    fn feedforward<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vector(py, self.0.u_ff.as_slice())
    }

    /// The feedback part `[delta_in, alpha_in]` (before saturation).
    #[getter]
    fn feedback<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vector(py, self.0.u_fb.as_slice())
    }

    /// The nominal state at this step `[s, y, theta, delta, v, alpha]` (world).
    #[getter]
    fn nominal<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vector(py, self.0.x_nom.as_slice())
    }

    /// The filtered state (or the given estimate).
    #[getter]
    fn estimate<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vector(py, self.0.x_est.as_slice())
    }

    /// Whether the command was clipped to the input limits.
    #[getter]
    fn saturated(&self) -> bool {
        self.0.saturated
    }

    /// Whether the optimizer's initial state was reset to the measured state.
    #[getter]
    fn reset(&self) -> bool {
        self.0.reset
    }

    fn __repr__(&self) -> String {
        format!(
            "StepOutput(status={:?}, command=[{}, {}])",
            self.0.status.as_str(),
            self.0.u_cmd[0],
            self.0.u_cmd[1]
        )
    }
}

/// The result of one trajectory optimization (world coordinates).
#[pyclass(module = "mptrack", frozen)]
struct Solution {
    times: Vec<f64>,
    reference: Vec<State>,
    nominal: Vec<State>,
    feedforward: Vec<Input>,
    status: &'static str,
    objective: f64,
    iterations: usize,
    solve_time: f64,
    solver: &'static str,
}

#[pymethods]
impl Solution {
    /// `U_ff*`, `(N, 2)`: `[delta_in, alpha_in]` held over `[t_k, t_k+1)`.
    #[getter]
    fn feedforward<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        convert::matrix(py, self.feedforward.iter().map(|u| [u[0], u[1]]))
    }

    /// The nominal trajectory `tau`, `(N + 1, 6)`, from `x(t0)`.
    #[getter]
    fn nominal<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        convert::matrix(py, convert::state_rows(&self.nominal))
    }

    /// The reference window `tau_hat`, `(N + 1, 6)`.
    #[getter]
    fn reference<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        convert::matrix(py, convert::state_rows(&self.reference))
    }

    /// The times `t0 + k dt`, `(N + 1,)` [s].
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vector(py, &self.times)
    }

    /// The QP's status: `"solved"`, `"max_iterations"`, `"infeasible"` or
    /// `"numerical_error"`. Only with `"solved"` are the arrays the optimum.
    #[getter]
    fn status(&self) -> &'static str {
        self.status
    }

    /// The QP objective at the returned point.
    #[getter]
    fn objective(&self) -> f64 {
        self.objective
    }

    /// Solver iterations.
    #[getter]
    fn iterations(&self) -> usize {
        self.iterations
    }

    /// Build + solve time [s].
    #[getter]
    fn solve_time(&self) -> f64 {
        self.solve_time
    }

    /// The QP backend that solved it.
    #[getter]
    fn solver(&self) -> &'static str {
        self.solver
    }

    fn __repr__(&self) -> String {
        format!(
            "Solution(status={:?}, objective={}, iterations={}, N={})",
            self.status,
            self.objective,
            self.iterations,
            self.feedforward.len()
        )
    }
}

/// One trajectory optimization (Sec. III.A), posed in world coordinates.
///
/// `ref`: the reference as in `Controller.set_reference`; `x0`: `x(t0)`; `config`: as in
/// `Controller` (the `[vehicle]` and `[optimizer]` sections are used); `previous_inputs`:
/// `u(t-1), ...` as `(M, 2)` rows (default zeros); `t0`: start of the window [s] (`None`:
/// the reference's first time); `solver`: `"riccati"` (default), `"own"` or `"clarabel"` (`None`:
/// the config's).
/// The GIL is released while it runs. A QP that does not solve is a `status`, not an
/// exception; bad input (a reference that does not cover `[t0, t0 + N dt]`) is a
/// `ValueError`.
#[pyfunction]
#[pyo3(signature = (r#ref, x0, config=None, previous_inputs=None, t0=Some(0.0), solver=Some("riccati")))]
fn optimize(
    py: Python<'_>,
    r#ref: &Bound<'_, PyAny>,
    x0: &Bound<'_, PyAny>,
    config: Option<&Bound<'_, PyAny>>,
    previous_inputs: Option<&Bound<'_, PyAny>>,
    t0: Option<f64>,
    solver: Option<&str>,
) -> PyResult<Solution> {
    let reference = convert::reference(r#ref, "ref")?;
    let x0 = convert::state(x0, "x0")?;
    let mut c = controller_config(config)?;
    if let Some(s) = solver_kind(solver)? {
        c.optimizer.solver = s;
    }
    let u_prev = match previous_inputs {
        Some(p) if !p.is_none() => convert::inputs(p, "previous_inputs")?,
        _ => Vec::new(),
    };
    let t0 = t0.unwrap_or_else(|| reference.t_start());
    if !t0.is_finite() {
        return Err(value_error(format!("t0: must be finite, got {t0}")));
    }
    py.detach(move || -> Result<Solution, String> {
        let settings = c.optimizer;
        let frame =
            WorkingFrame::new(settings.frame, &reference).map_err(|e| format!("ref: {e}"))?;
        let x0 = frame.to_local(&x0);
        let (n, dt) = (settings.horizon, settings.dt);
        let mut opt =
            TrajectoryOptimizer::new(settings, c.vehicle).map_err(|e| format!("config: {e}"))?;
        opt.build(frame.reference(), t0, &x0, &u_prev)
            .map_err(|e| format!("ref: {e} (optimizer.horizon = {n}, optimizer.dt = {dt})"))?;
        opt.check_strict_convexity()
            .map_err(|e| format!("config: {e}"))?;
        let started = std::time::Instant::now();
        let info = opt
            .solve(frame.reference(), t0, &x0, &u_prev)
            .map_err(|e| format!("ref: {e}"))?;
        let solve_time = started.elapsed().as_secs_f64();
        let to_world = |xs: &[State]| xs.iter().map(|x| frame.to_world(x)).collect::<Vec<_>>();
        Ok(Solution {
            times: (0..=n).map(|k| t0 + k as f64 * dt).collect(),
            reference: to_world(opt.reference_window()),
            nominal: to_world(opt.nominal()),
            feedforward: opt.feedforward().to_vec(),
            status: info.status.as_str(),
            objective: opt.objective(),
            iterations: info.iterations,
            solve_time,
            solver: opt.solver_name(),
        })
    })
    .map_err(value_error)
}

/// A scenario file (or the built-in evasive lane change) with its folder.
fn load_scenario_file(
    scenario: Option<&Bound<'_, PyAny>>,
) -> PyResult<(world::Scenario, PathBuf, String)> {
    match scenario.filter(|s| !s.is_none()) {
        None => Ok((
            world::Scenario::evasive_lane_change(),
            PathBuf::from("."),
            "built-in evasive lane change".into(),
        )),
        Some(obj) => {
            let path: PathBuf = obj.extract().map_err(|_| {
                value_error("scenario: must be None (the built-in evasive lane change) or the path of a TOML file")
            })?;
            let text = convert::read_file(&path, "scenario")?;
            let sc = world::Scenario::from_toml_str(&text)
                .map_err(|e| value_error(format!("scenario: {}: {e}", path.display())))?;
            let base = path
                .parent()
                .map(Path::to_path_buf)
                .unwrap_or_else(|| PathBuf::from("."));
            Ok((sc, base, path.display().to_string()))
        }
    }
}

/// The scenario's reference, as `mptrack run` loads it: the CSV (relative to the file), the
/// segments, or the motion planner's plan.
/// A file that cannot be read is an `OSError` (see [`convert::read_file`]), anything else a
/// `ValueError`.
fn scenario_reference(sc: &world::Scenario, base: &Path, origin: &str) -> PyResult<Reference> {
    match sc.reference_source() {
        Some(world::ReferenceSource::Csv(rel)) => {
            let p = base.join(rel);
            let text = std::fs::read_to_string(&p).map_err(|e| {
                convert::io_error(&p, &format!("scenario: {origin}: reference.csv"), &e)
            })?;
            world::reference_from_csv(&text).map_err(|e| {
                value_error(format!(
                    "scenario: {origin}: reference.csv {}: {e}",
                    p.display()
                ))
            })
        }
        Some(world::ReferenceSource::Segments(..)) => sc
            .segment_reference()
            .expect("segments source")
            .map_err(|e| value_error(format!("scenario: {origin}: reference.segments: {e}"))),
        None => match sc.plan() {
            Some(plan) => plan
                .map(|p| p.reference)
                .map_err(|e| value_error(format!("scenario: {origin}: motion planner: {e}"))),
            None => Err(value_error(format!(
                "scenario: {origin} has no [reference] section (nor [road] and [host] for the planner)"
            ))),
        },
    }
}

/// The closed-loop settings of a scenario with the `seed` and `solver` overrides.
fn run_settings(
    sc: &world::Scenario,
    seed: Option<u64>,
    solver: Option<&str>,
) -> PyResult<world::ClosedLoopSettings> {
    let mut s = sc.closed_loop_settings();
    if let Some(seed) = seed {
        s.simulation.seed = seed;
    }
    if let Some(k) = solver_kind(solver)? {
        s.optimizer.solver = k;
    }
    Ok(s)
}

/// `t` of a step: finite, else a `ValueError` naming it and its value.
fn finite_time(t: f64) -> PyResult<()> {
    if t.is_finite() {
        Ok(())
    } else {
        Err(value_error(format!(
            "t: must be finite, got {t} (a time that is not a number is rejected, not taken \
             for a time going backwards)"
        )))
    }
}

/// Runs a closed loop like `mptrack run` (without writing files).
///
/// `scenario`: the path of a scenario TOML file, or `None` for the built-in evasive lane
/// change; `seed`: the noise seed (`None`: the scenario's); `solver`: `"riccati"` (default), `"own"`
/// or `"clarabel"` (`None`: the scenario's). Returns `(log, metrics)`: `log` maps each
/// column of `log.csv` to a float64 array (one value per feedback step), `metrics` equals
/// `metrics.json` (timings aside). The GIL is released while it runs.
#[pyfunction]
#[pyo3(signature = (scenario=None, seed=Some(1), solver=Some("riccati")))]
fn run<'py>(
    py: Python<'py>,
    scenario: Option<&Bound<'py, PyAny>>,
    seed: Option<u64>,
    solver: Option<&str>,
) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyAny>)> {
    let (sc, base, origin) = load_scenario_file(scenario)?;
    let settings = run_settings(&sc, seed, solver)?;
    let (res, metrics) = py.detach(move || -> PyResult<_> {
        let reference = scenario_reference(&sc, &base, &origin)?;
        let mut cl = world::ClosedLoop::new(&settings, &reference)
            .map_err(|e| value_error(format!("scenario: {origin}: {e}")))?;
        let res: world::SimResult = cl.run(&mut |_| {});
        // What metrics.json holds: the metrics, safety and the outcome.
        let summary = world::RunSummary::new(&sc, &res);
        let metrics = serde_json::to_value(summary).map_err(|e| value_error(e.to_string()))?;
        Ok((res, metrics))
    })?;
    let rows: Vec<_> = res.log.iter().map(|r| r.values()).collect();
    let log = PyDict::new(py);
    for (j, name) in world::LOG_COLUMNS.iter().enumerate() {
        let col: Vec<f64> = rows.iter().map(|r| r[j]).collect();
        log.set_item(*name, PyArray1::from_vec(py, col))?;
    }
    Ok((log, convert::json_to_py(py, &metrics)?))
}

/// What `run` starts from, to rebuild its loop in Python with `Controller` and `Plant`.
///
/// Returns a dict: `"reference"` `(K, 7)` (`t, s, y, theta, delta, v, alpha`, extended at
/// constant speed and heading to cover the run plus one horizon, as `run` does),
/// `"initial_state"` `(6,)`, `"previous_inputs"` `(M, 2)`, `"t0"` [s], `"duration"` [s],
/// `"dt"` (the feedback step) [s] and `"seed"`. `scenario`, `seed`: as in `run`.
#[pyfunction]
#[pyo3(signature = (scenario=None, seed=Some(1)))]
fn load_scenario<'py>(
    py: Python<'py>,
    scenario: Option<&Bound<'py, PyAny>>,
    seed: Option<u64>,
) -> PyResult<Bound<'py, PyDict>> {
    let (sc, base, origin) = load_scenario_file(scenario)?;
    let settings = run_settings(&sc, seed, None)?;
    let (cl, settings) = py.detach(move || -> PyResult<_> {
        let reference = scenario_reference(&sc, &base, &origin)?;
        let cl = world::ClosedLoop::new(&settings, &reference)
            .map_err(|e| value_error(format!("scenario: {origin}: {e}")))?;
        Ok((
            (cl.reference.clone(), cl.t0, cl.duration, cl.plant.state()),
            settings,
        ))
    })?;
    let (reference, t0, duration, _) = cl;
    // The plant's initial state as `ClosedLoop::new` chose it.
    let x0 = match settings.simulation.initial_state {
        Some(x) => State::from(x),
        None => reference.rest_state(t0),
    };
    let d = PyDict::new(py);
    let rows = reference
        .times()
        .iter()
        .zip(reference.states())
        .map(|(t, x)| {
            let mut r = [0.0; 1 + NX];
            r[0] = *t;
            r[1..].copy_from_slice(x.as_slice());
            r
        });
    d.set_item(
        "reference",
        convert::matrix(py, rows.collect::<Vec<_>>().into_iter()),
    )?;
    d.set_item("initial_state", convert::vector(py, x0.as_slice()))?;
    d.set_item(
        "previous_inputs",
        convert::matrix(py, settings.previous_inputs.iter().map(|u| [u[0], u[1]])),
    )?;
    d.set_item("t0", t0)?;
    d.set_item("duration", duration)?;
    d.set_item("dt", settings.feedback.dt)?;
    d.set_item("seed", settings.simulation.seed)?;
    Ok(d)
}

/// `[plant]` and `[simulation]` of a configuration.
#[derive(Debug, Default, Deserialize)]
#[serde(default)]
struct PlantConfig {
    plant: world::PlantParams,
    simulation: world::SimulationSettings,
}

/// The project's nonlinear test vehicle with its noisy sensor.
///
/// `Plant(config=None, initial_state=None, seed=None)`: `config` as in `Controller` (the
/// `[plant]` section, with `[plant.noise]`, and `[simulation]` are read); `initial_state`
/// `[s, y, theta, delta, v, alpha]` (default `[simulation] initial_state`, else at rest at
/// the origin); `seed` of the measurement noise (default `[simulation] seed`, 1).
#[pyclass(module = "mptrack")]
struct Plant {
    plant: Mutex<(world::Plant, world::Sensor)>,
}

#[pymethods]
impl Plant {
    #[new]
    #[pyo3(signature = (config=None, initial_state=None, seed=None))]
    fn new(
        config: Option<&Bound<'_, PyAny>>,
        initial_state: Option<&Bound<'_, PyAny>>,
        seed: Option<u64>,
    ) -> PyResult<Self> {
        let source = convert::config_source(config, "config")?;
        let c: PlantConfig = convert::settings(&source, &["plant", "simulation"])?;
        c.simulation
            .validate()
            .map_err(|e| lib_error("config", e))?;
        let x0 = match initial_state {
            Some(x) if !x.is_none() => convert::state(x, "initial_state")?,
            _ => c
                .simulation
                .initial_state
                .map(State::from)
                .unwrap_or_else(State::zeros),
        };
        let arg = if initial_state.is_some_and(|x| !x.is_none()) {
            "initial_state"
        } else {
            "config"
        };
        let plant = world::Plant::new(c.plant, &x0).map_err(|e| lib_error(arg, e))?;
        let sensor = world::Sensor::new(c.plant.noise, seed.unwrap_or(c.simulation.seed))
            .map_err(|e| lib_error("config", e))?;
        Ok(Self {
            plant: Mutex::new((plant, sensor)),
        })
    }

    /// Applies `command = [delta_in, alpha_in]` [rad, m/s^2] for `dt` [s] (zero-order hold)
    /// and returns the new state.
    fn step<'py>(
        &self,
        py: Python<'py>,
        command: &Bound<'py, PyAny>,
        dt: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let u = convert::input(command, "command")?;
        if !(dt.is_finite() && dt >= 0.0) {
            return Err(value_error(format!(
                "dt: must be finite and non-negative, got {dt}"
            )));
        }
        let mut p = self.plant.lock().expect("plant lock");
        p.0.advance(&u, dt);
        Ok(convert::vector(py, p.0.state().as_slice()))
    }

    /// The true state `[s, y, theta, delta, v, alpha]` (`alpha`: the actual acceleration).
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let p = self.plant.lock().expect("plant lock");
        convert::vector(py, p.0.state().as_slice())
    }

    /// Time since construction [s].
    #[getter]
    fn time(&self) -> f64 {
        self.plant.lock().expect("plant lock").0.time()
    }

    /// A noisy measurement of the state (`[plant.noise]`; six draws per call).
    fn measure<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let mut p = self.plant.lock().expect("plant lock");
        let x = p.0.state();
        convert::vector(py, p.1.measure(&x).as_slice())
    }
}

/// The state components, in order.
#[pyfunction]
fn state_names() -> Vec<&'static str> {
    idx::NAMES.to_vec()
}

#[pymodule]
fn _mptrack(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Controller>()?;
    m.add_class::<StepOutput>()?;
    m.add_class::<Solution>()?;
    m.add_class::<Plant>()?;
    m.add_function(wrap_pyfunction!(optimize, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(load_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(state_names, m)?)?;
    m.add("LOG_COLUMNS", world::LOG_COLUMNS.to_vec())?;
    // The Rust statuses, that `mptrack.StepStatus` is tested against.
    m.add("STEP_STATUSES", StepStatus::NAMES.to_vec())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
