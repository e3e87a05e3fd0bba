//! The pipeline of a closed-loop run that `run`, `compare` and `sweep` share: the scenario's
//! settings with the command line's overrides and its reference ([`prepare`]), then the
//! closed loop, checked before it starts ([`simulate`]).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use mptrack::model::idx;
use mptrack::qp::SolverKind;
use mptrack::reference::Reference;
use mptrack_sim::planner::Plan;
use mptrack_sim::safety::SafetyMetrics;
use mptrack_sim::sim::{ClosedLoop, ClosedLoopSettings, SimResult};

use crate::io;
use crate::scenario_file::{self, LoadedScenario};

/// A closed-loop run ready to go: settings and reference.
pub struct Prepared {
    /// Settings.
    pub settings: ClosedLoopSettings,
    /// Reference (before extension).
    pub reference: Reference,
    /// The motion plan, when the reference comes from the planner.
    pub plan: Option<Plan>,
}

/// What the command line overrides of a scenario's run.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// Seed override.
    pub seed: Option<u64>,
    /// Backend override.
    pub solver: Option<SolverKind>,
    /// Reference CSV overriding the scenario's.
    pub reference: Option<PathBuf>,
}

/// Applies the overrides and loads the reference.
pub fn prepare(ls: &LoadedScenario, o: &Overrides) -> Result<Prepared> {
    let mut settings = ls.scenario.closed_loop_settings();
    if let Some(seed) = o.seed {
        settings.simulation.seed = seed;
    }
    if let Some(s) = o.solver {
        settings.optimizer.solver = s;
    }
    if o.reference.is_none()
        && let Some(plan) = ls.scenario.plan()
    {
        let plan = plan.with_context(|| format!("motion planner on {}", ls.origin))?;
        return Ok(Prepared {
            settings,
            reference: plan.reference.clone(),
            plan: Some(plan),
        });
    }
    let reference = scenario_file::load_reference(ls, o.reference.as_deref())?;
    Ok(Prepared {
        settings,
        reference,
        plan: None,
    })
}

/// `reference_plan.csv`: the planner's reference, `t, s, y, theta, v`.
pub fn write_plan(path: &Path, plan: &Plan) -> Result<()> {
    let r = &plan.reference;
    io::write_csv(
        path,
        &["t", "s", "y", "theta", "v"],
        r.times()
            .iter()
            .zip(r.states())
            .map(|(t, x)| vec![*t, x[idx::S], x[idx::Y], x[idx::THETA], x[idx::V]]),
    )
}

/// Safety metrics of the actual trajectory, when the scenario has a road.
pub fn safety(ls: &LoadedScenario, res: &SimResult) -> Option<SafetyMetrics> {
    ls.scenario.safety(&res.log)
}

/// The optimizer's setup at the reference's start, before the run: weights that do not
/// make the QP strictly convex are an error naming them (else every solve of the run fails
/// for that one cause). Only for the schemes that optimize; a window that cannot be built
/// here is left to the run, which reports it step by step.
fn check_optimizer_setup(
    s: &ClosedLoopSettings,
    reference: &Reference,
    t0: f64,
) -> Result<(), mptrack::Error> {
    use mptrack::control::Scheme;
    use mptrack::optimizer::{TrajectoryOptimizer, WorkingFrame};
    if !matches!(s.controller.scheme, Scheme::Full | Scheme::Feedforward) {
        return Ok(());
    }
    let frame = WorkingFrame::new(s.optimizer.frame, reference)?;
    let x0 = s
        .simulation
        .initial_state
        .map(mptrack::model::State::from)
        .unwrap_or_else(|| reference.rest_state(t0));
    let mut opt = TrajectoryOptimizer::new(s.optimizer.clone(), s.vehicle)?;
    if opt
        .build(
            frame.reference(),
            t0,
            &frame.to_local(&x0),
            &s.previous_inputs,
        )
        .is_err()
    {
        return Ok(());
    }
    opt.check_strict_convexity()
}

/// Runs one closed loop with a progress bar (if `show`), returning the loop and result.
pub fn simulate(p: &Prepared, origin: &str, show: bool) -> Result<(ClosedLoop, SimResult)> {
    let mut cl = ClosedLoop::new(&p.settings, &p.reference)
        .with_context(|| format!("setting up the closed loop of {origin}"))?;
    check_optimizer_setup(&p.settings, &cl.reference, cl.t0)
        .with_context(|| format!("setting up the trajectory optimization of {origin}"))?;
    if cl.extended && show {
        eprintln!(
            "warning: the reference of {origin} ends at t = {:.2} s, before the run plus one horizon; \
             it was extended at constant speed and heading",
            p.reference.t_end()
        );
    }
    let bar = if show {
        let b = ProgressBar::new(1000);
        b.set_style(
            ProgressStyle::with_template(
                "{spinner} closed loop [{bar:40}] {percent:>3}% {elapsed_precise}",
            )
            .expect("static template")
            .progress_chars("=> "),
        );
        b
    } else {
        ProgressBar::hidden()
    };
    let res = cl.run(&mut |f| bar.set_position((f * 1000.0) as u64));
    bar.finish_and_clear();
    Ok((cl, res))
}
