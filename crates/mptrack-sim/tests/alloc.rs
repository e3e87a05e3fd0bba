//! Allocation counting: setup allocates, `solve()` and the control step allocate nothing (the
//! `# Memory` sections of the controller's docs; docs/performance.md).
//!
//! A counting global allocator wraps [`System`]. Counting is armed per thread, only around
//! the call being measured, so the test harness's own threads (and other tests running in
//! parallel) never enter the count.
//!
//! Set `MPTRACK_ALLOC_BACKTRACE=1` to print a backtrace at every counted allocation (to
//! find where one comes from):
//!
//! ```text
//! MPTRACK_ALLOC_BACKTRACE=1 cargo test -p mptrack-sim --test alloc -- --nocapture
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use mptrack::linearize::Linearization;
use mptrack::model::{Input, NX, State, idx};
use mptrack::optimizer::{OptimizerSettings, StateConstraint, TrajectoryOptimizer};
use mptrack::qp::gi::GoldfarbIdnani;
use mptrack::qp::{ActiveSet, QpSolver, SolveStatus, SolverKind};
use mptrack::reference::Reference;
use mptrack_sim::scenario::Scenario;

/// The counting allocator.
struct Counting;

/// Allocations (alloc, alloc_zeroed, realloc) made by armed threads, all threads together
/// (reported for information; the assertions use the per-thread count).
static TOTAL: AtomicUsize = AtomicUsize::new(0);
/// Print a backtrace at each counted allocation (`MPTRACK_ALLOC_BACKTRACE=1`).
static BACKTRACE: AtomicBool = AtomicBool::new(false);

thread_local! {
    /// Whether this thread's allocations are counted.
    static ARMED: Cell<bool> = const { Cell::new(false) };
    /// This thread's count while armed.
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

fn note(size: usize) {
    // `try_with`: the thread-locals may already be gone while a thread shuts down.
    if !ARMED.try_with(Cell::get).unwrap_or(false) {
        return;
    }
    COUNT.with(|c| c.set(c.get() + 1));
    TOTAL.fetch_add(1, Ordering::Relaxed);
    if BACKTRACE.load(Ordering::Relaxed) {
        // Disarm while capturing and printing, which allocate themselves.
        ARMED.with(|a| a.set(false));
        let bt = std::backtrace::Backtrace::force_capture();
        eprintln!("counted allocation of {size} bytes at:\n{bt}");
        ARMED.with(|a| a.set(true));
    }
}

// SAFETY: every method forwards to `System` with the caller's arguments unchanged; the
// bookkeeping in `note` touches only atomics and const-initialised thread-locals (no
// allocation) unless the backtrace flag is set, in which case it disarms itself first.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: forwarded contract.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: forwarded contract.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        // SAFETY: forwarded contract.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // Not counted: a free needs an earlier (counted or setup) allocation.
        // SAFETY: forwarded contract.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Runs `f` with counting armed on this thread; returns the number of allocations it made.
fn allocations<R>(f: impl FnOnce() -> R) -> (usize, R) {
    BACKTRACE.store(
        std::env::var_os("MPTRACK_ALLOC_BACKTRACE").is_some_and(|v| v == "1"),
        Ordering::Relaxed,
    );
    COUNT.with(|c| c.set(0));
    ARMED.with(|a| a.set(true));
    let r = std::hint::black_box(f());
    ARMED.with(|a| a.set(false));
    (COUNT.with(Cell::get), r)
}

/// The paper scenario's reference, initial state and previous inputs, with `edit` applied
/// to the optimizer settings.
fn paper(edit: impl FnOnce(&mut OptimizerSettings)) -> (Scenario, Reference, State, Vec<Input>) {
    let mut sc = Scenario::paper_trajectory_optimization();
    edit(&mut sc.optimizer);
    let reference = sc.segment_reference().expect("segments").unwrap();
    let x0 = sc.initial_state(&reference, 0.0);
    let u_prev = sc.previous_inputs();
    (sc, reference, x0, u_prev)
}

/// A named change to the paper's optimizer settings.
type Variant = (String, Box<dyn Fn(&mut OptimizerSettings)>);

/// The settings variants checked: they exercise bounds only, state rows, rate rows, the
/// affine Jacobian stages and a higher difference order.
fn variants() -> Vec<Variant> {
    vec![
        ("paper".into(), Box::new(|_: &mut OptimizerSettings| {})),
        (
            "y <= 3".into(),
            Box::new(|s: &mut OptimizerSettings| {
                let mut g = [0.0; NX];
                g[idx::Y] = 1.0;
                s.state_constraints = vec![StateConstraint {
                    g,
                    h: 3.0,
                    soft: false,
                    weight: None,
                }];
            }),
        ),
        (
            "rate limits".into(),
            Box::new(|s: &mut OptimizerSettings| {
                s.steer_rate_limits = Some([-0.2, 0.2]);
                s.accel_rate_limits = Some([-3.0, 3.0]);
            }),
        ),
        (
            "jacobian".into(),
            Box::new(|s: &mut OptimizerSettings| s.linearization = Linearization::Jacobian),
        ),
        (
            "M = 3".into(),
            Box::new(|s: &mut OptimizerSettings| s.difference_weights = vec![[1.0, 1.0]; 3]),
        ),
    ]
}

/// [`variants`] on the Riccati backend (`optimizer.solver = "riccati"`), plus a soft row
/// (the slack block after U).
fn optimizer_variants() -> Vec<Variant> {
    let mut out = variants();
    for (name, edit) in variants() {
        let riccati: Variant = (
            format!("riccati, {name}"),
            Box::new(move |s: &mut OptimizerSettings| {
                edit(s);
                s.solver = SolverKind::Riccati;
            }),
        );
        out.push(riccati);
    }
    out.push((
        "riccati, soft y <= 3".into(),
        Box::new(|s: &mut OptimizerSettings| {
            let mut g = [0.0; NX];
            g[idx::Y] = 1.0;
            s.state_constraints = vec![StateConstraint {
                g,
                h: 3.0,
                soft: true,
                weight: None,
            }];
            s.solver = SolverKind::Riccati;
        }),
    ));
    out
}

/// The counter itself: a zero from the tests below means something only if it sees
/// allocations when there are some.
#[test]
fn counter_sees_allocations() {
    let (n, v) = allocations(|| vec![0u8; 64]);
    assert_eq!(v.len(), 64);
    assert_eq!(n, 1);
    let (n, _) = allocations(|| 1 + 1);
    assert_eq!(n, 0);
}

#[test]
fn goldfarb_idnani_solve_allocates_nothing() {
    for (name, edit) in variants() {
        let (sc, reference, x0, u_prev) = paper(edit);
        let mut opt = TrajectoryOptimizer::new(sc.optimizer.clone(), sc.vehicle).unwrap();
        opt.build(&reference, 0.0, &x0, &u_prev).unwrap();
        // The dense solver needs P, which the default (riccati) backend does not form.
        opt.form_hessian();
        let qp = opt.qp().clone();
        // Setup: the solver and the warm-start guesses.
        let mut gi = GoldfarbIdnani::new(qp.n(), qp.m());
        let mut exact = ActiveSet {
            bounds: vec![0; qp.n()],
            rows: vec![0; qp.m()],
        };
        let perturbed = ActiveSet {
            bounds: (0..qp.n()).map(|i| [0, 1, -1][i % 3]).collect(),
            rows: vec![1; qp.m()],
        };

        let (n_first, info) = allocations(|| gi.solve(&qp, None));
        assert_eq!(info.status, SolveStatus::Solved, "{name}");
        assert_eq!(
            n_first, 0,
            "{name}: first cold GoldfarbIdnani::solve after new"
        );
        gi.active_set(&mut exact);
        let (n_cold, _) = allocations(|| gi.solve(&qp, None));
        assert_eq!(n_cold, 0, "{name}: cold GoldfarbIdnani::solve");
        let (n_warm, info) = allocations(|| gi.solve(&qp, Some(&exact)));
        assert_eq!(info.status, SolveStatus::Solved, "{name}");
        assert_eq!(
            n_warm, 0,
            "{name}: warm GoldfarbIdnani::solve (exact guess)"
        );
        let (n_pert, info) = allocations(|| gi.solve(&qp, Some(&perturbed)));
        assert_eq!(info.status, SolveStatus::Solved, "{name}");
        assert_eq!(
            n_pert, 0,
            "{name}: warm GoldfarbIdnani::solve (perturbed guess)"
        );
    }
}

#[test]
fn optimizer_build_and_steady_state_solves_allocate_nothing() {
    for (name, edit) in optimizer_variants() {
        let (sc, reference, x0, u_prev) = paper(edit);
        let mut opt = TrajectoryOptimizer::new(sc.optimizer.clone(), sc.vehicle).unwrap();
        let (n_build, r) = allocations(|| opt.build(&reference, 0.0, &x0, &u_prev));
        r.unwrap();
        assert_eq!(n_build, 0, "{name}: TrajectoryOptimizer::build");
        // One solve to leave setup behind (see `optimizer_first_solve_allocates_nothing`).
        opt.solve(&reference, 0.0, &x0, &u_prev).unwrap();

        opt.reset_warm_start();
        let (n_cold, r) = allocations(|| opt.solve(&reference, 0.0, &x0, &u_prev));
        assert_eq!(r.unwrap().status, SolveStatus::Solved, "{name}");
        assert_eq!(n_cold, 0, "{name}: cold TrajectoryOptimizer::solve");

        // Same t: the previous active set, unshifted.
        let (n_warm, r) = allocations(|| opt.solve(&reference, 0.0, &x0, &u_prev));
        assert_eq!(r.unwrap().status, SolveStatus::Solved, "{name}");
        assert_eq!(n_warm, 0, "{name}: warm TrajectoryOptimizer::solve");

        // One stage later: the shifted active set. The paper reference covers [0, 5] s and
        // N dt = 5 s, so extend it first (setup).
        let longer = reference.extended_to(6.0, 0.1).unwrap();
        opt.solve(&longer, 0.0, &x0, &u_prev).unwrap();
        let x1 = opt.nominal()[1];
        let u1 = [opt.feedforward()[0], u_prev[0], u_prev[0], u_prev[0]];
        let (n_shift, r) = allocations(|| opt.solve(&longer, 0.1, &x1, &u1));
        assert_eq!(r.unwrap().status, SolveStatus::Solved, "{name}");
        assert_eq!(
            n_shift, 0,
            "{name}: warm TrajectoryOptimizer::solve, shifted by one stage"
        );
    }
}

/// The first solve after `new` is part of "solve", not of setup: the `# Memory` doc of
/// the optimizer says `new` allocates and `solve` does not.
#[test]
fn optimizer_first_solve_allocates_nothing() {
    let mut counts = Vec::new();
    for (name, edit) in optimizer_variants() {
        let (sc, reference, x0, u_prev) = paper(edit);
        let mut opt = TrajectoryOptimizer::new(sc.optimizer.clone(), sc.vehicle).unwrap();
        let (n, r) = allocations(|| opt.solve(&reference, 0.0, &x0, &u_prev));
        assert_eq!(r.unwrap().status, SolveStatus::Solved, "{name}");
        counts.push((name, n));
    }
    assert!(
        counts.iter().all(|c| c.1 == 0),
        "allocations in the first TrajectoryOptimizer::solve after new: {counts:?}"
    );
}

/// Clarabel allocates inside every solve by design (its `# Memory` doc); this only reports
/// how much, so the number can be quoted.
#[test]
fn clarabel_allocations_are_reported() {
    let (mut sc, reference, x0, u_prev) = paper(|_| {});
    sc.optimizer.solver = SolverKind::Clarabel;
    let mut opt = TrajectoryOptimizer::new(sc.optimizer.clone(), sc.vehicle).unwrap();
    opt.solve(&reference, 0.0, &x0, &u_prev).unwrap();
    let (n, r) = allocations(|| opt.solve(&reference, 0.0, &x0, &u_prev));
    assert_eq!(r.unwrap().status, SolveStatus::Solved);
    eprintln!(
        "clarabel backend: {n} allocations per TrajectoryOptimizer::solve on the paper test \
         ({} counted in all armed windows so far)",
        TOTAL.load(Ordering::Relaxed)
    );
    assert!(n > 0, "the Clarabel backend is documented to allocate");
}

/// The whole control step of the feedback-feedforward scheme (filter, optimizer every
/// fifth step, TVLQR pass, feedback law) and the plant and sensor allocate nothing after
/// setup, over the whole evasive lane change.
#[test]
fn control_step_allocates_nothing() {
    control_step_allocates_nothing_with(SolverKind::Own);
}

/// [`control_step_allocates_nothing`] with the Riccati backend in the optimizer.
#[test]
fn control_step_allocates_nothing_with_riccati() {
    control_step_allocates_nothing_with(SolverKind::Riccati);
}

fn control_step_allocates_nothing_with(solver: SolverKind) {
    use mptrack::control::Controller;
    let mut sc = Scenario::evasive_lane_change();
    sc.optimizer.solver = solver;
    let plan = sc.plan().unwrap().unwrap();
    let mut cl =
        mptrack_sim::sim::ClosedLoop::new(&sc.closed_loop_settings(), &plan.reference).unwrap();
    let dt = cl.controller.dt();
    let steps = (cl.duration / dt).round() as usize;
    let mut replans = 0;
    for k in 0..steps {
        let t = cl.t0 + k as f64 * dt;
        let (n, out) = allocations(|| {
            let y = cl.sensor.measure(&cl.plant.state());
            let out = cl.controller.step(t, &y);
            cl.plant.advance(&out.u_cmd, dt);
            out
        });
        assert_eq!(n, 0, "step {k} (t = {t:.2} s) allocated {n} times");
        replans += usize::from(out.solve.is_some());
    }
    assert_eq!(replans, steps / 5, "the optimizer ran every fifth step");
}

/// The baselines' control steps (filter, path projection, speed loop; for the lateral MPC
/// also linearization, condensing and the warm-started QP solve every step) allocate
/// nothing after setup, over the whole evasive lane change.
#[test]
fn baseline_steps_allocate_nothing() {
    use mptrack::control::{Controller, Scheme};
    let sc = Scenario::evasive_lane_change();
    let plan = sc.plan().unwrap().unwrap();
    for scheme in [Scheme::PurePursuit, Scheme::Stanley, Scheme::LateralMpc] {
        let mut s = sc.closed_loop_settings();
        s.controller.scheme = scheme;
        let mut cl = mptrack_sim::sim::ClosedLoop::new(&s, &plan.reference).unwrap();
        let dt = cl.controller.dt();
        let steps = (cl.duration / dt).round() as usize;
        for k in 0..steps {
            let t = cl.t0 + k as f64 * dt;
            let (n, _) = allocations(|| {
                let y = cl.sensor.measure(&cl.plant.state());
                let out = cl.controller.step(t, &y);
                cl.plant.advance(&out.u_cmd, dt);
                out
            });
            assert_eq!(
                n,
                0,
                "{}: step {k} (t = {t:.2} s) allocated {n} times",
                scheme.as_str()
            );
        }
    }
}

/// The single-track plant with dead time on both commands allocates nothing after
/// `Plant::new` (the delay lines' buffers are allocated there).
#[test]
fn single_track_plant_with_dead_time_allocates_nothing() {
    use mptrack_sim::plant::{Plant, PlantModel, PlantParams};
    let params = PlantParams {
        model: PlantModel::SingleTrack,
        steer_delay: 0.1,
        accel_delay: 0.15,
        ..Default::default()
    };
    let mut plant = Plant::new(params, &State::new(0.0, 0.0, 0.0, 0.0, 0.5, 0.0)).unwrap();
    for k in 0..1000 {
        let t = k as f64 * 0.02;
        let u = Input::new(0.05 * (1.1 * t).sin(), 1.0 * (0.3 * t).cos());
        let (n, _) = allocations(|| {
            plant.advance(&u, 0.02);
            (plant.state(), plant.axle_forces())
        });
        assert_eq!(n, 0, "step {k} allocated {n} times");
    }
}
