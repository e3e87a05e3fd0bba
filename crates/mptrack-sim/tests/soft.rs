//! Soft state constraints: an exact L1 penalty that never makes the optimization
//! infeasible, and equals the hard solution whenever that exists and the weight is above
//! the constraint's largest multiplier.

use mptrack::optimizer::{OptimizerSettings, StateConstraint, TrajectoryOptimizer};
use mptrack::qp::SolveStatus;
use mptrack_sim::scenario::Scenario;

fn solve(settings: OptimizerSettings) -> (TrajectoryOptimizer, SolveStatus) {
    let sc = Scenario::paper_trajectory_optimization();
    let reference = sc.segment_reference().unwrap().unwrap();
    let x0 = sc.initial_state(&reference, 0.0);
    let mut opt = TrajectoryOptimizer::new(settings, sc.vehicle).unwrap();
    let info = opt
        .solve(&reference, 0.0, &x0, &sc.previous_inputs())
        .unwrap();
    (opt, info.status)
}

/// `y <= h` on every stage.
fn y_below(h: f64, soft: bool, weight: Option<f64>) -> OptimizerSettings {
    let mut s = Scenario::paper_trajectory_optimization().optimizer;
    s.state_constraints = vec![StateConstraint {
        g: [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        h,
        soft,
        weight,
    }];
    s
}

/// Both solves stop at a relative KKT residual of 1e-9 on inputs of size ~0.1-2 (rad,
/// m/s^2): their solutions agree to a few 1e-9; 1e-7 leaves a factor 30.
const SAME_SOLUTION_TOL: f64 = 1e-7;

#[test]
fn soft_equals_hard_above_the_exact_penalty_threshold() {
    // The unconstrained paper optimum reaches y ~ 0.6 m; y <= 0.3 m is active.
    let (hard, status) = solve(y_below(0.3, false, None));
    assert_eq!(status, SolveStatus::Solved);
    let (_, rows) = hard.multipliers();
    let lambda = rows.iter().fold(0.0f64, |m, y| m.max(y.abs()));
    assert!(
        lambda > 0.0,
        "the constraint must be active to test anything"
    );
    let (soft, status) = solve(y_below(0.3, true, Some(2.0 * lambda + 1.0)));
    assert_eq!(status, SolveStatus::Solved);
    let gap = hard
        .solution()
        .iter()
        .zip(soft.solution())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(gap < SAME_SOLUTION_TOL, "soft and hard differ by {gap}");
    assert!(
        soft.soft_violation() < SAME_SOLUTION_TOL,
        "{}",
        soft.soft_violation()
    );
    // Below the threshold the penalty is not exact: the soft solution violates the row.
    let (cheap, _) = solve(y_below(0.3, true, Some(0.01 * lambda)));
    assert!(cheap.soft_violation() > 1e-3, "{}", cheap.soft_violation());
}

#[test]
fn an_infeasible_hard_problem_has_a_finite_soft_solution() {
    // From y = 0 at 20 m/s, y <= -10 m at t + 0.1 s is out of reach.
    let (_, status) = solve(y_below(-10.0, false, None));
    assert_ne!(status, SolveStatus::Solved);
    let mut s = y_below(-10.0, false, None);
    s.soft_constraints = true;
    let (soft, status) = solve(s);
    assert_eq!(status, SolveStatus::Solved);
    assert!(soft.solution().iter().all(|v| v.is_finite()));
    assert!(
        soft.nominal()
            .iter()
            .all(|x| x.iter().all(|v| v.is_finite()))
    );
    // The first stage cannot move 10 m sideways: the violation is at least ~10 m.
    assert!(soft.soft_violation() > 9.0, "{}", soft.soft_violation());
}

#[test]
fn inconsistent_hard_rows_are_labelled_infeasible() {
    // y <= h on every stage from y = 0: out of reach at the first stage for h < 0 (the
    // first input acts through the steering lag), for rows that are nearly dependent from
    // stage to stage. Issue 9: these must say `infeasible`, not `numerical_error`.
    use mptrack::linearize::Frame;
    for frame in [Frame::World, Frame::Path] {
        for h in [-10.0, -1.0, -0.1, -0.01] {
            let mut s = y_below(h, false, None);
            s.frame = frame;
            let sc = Scenario::paper_trajectory_optimization();
            let reference = sc.segment_reference().unwrap().unwrap();
            let frame_ref = mptrack::optimizer::WorkingFrame::new(frame, &reference).unwrap();
            let x0 = frame_ref.to_local(&sc.initial_state(&reference, 0.0));
            let mut opt = TrajectoryOptimizer::new(s, sc.vehicle).unwrap();
            let info = opt
                .solve(frame_ref.reference(), 0.0, &x0, &sc.previous_inputs())
                .unwrap();
            assert_eq!(info.status, SolveStatus::Infeasible, "{frame:?}, y <= {h}");
        }
    }
}
