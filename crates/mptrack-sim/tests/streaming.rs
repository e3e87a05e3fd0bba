//! The controller in someone else's loop: construction errors, replanning by time, step
//! statuses, `set_reference` and the estimator seam.

use mptrack::control::{Controller, ControllerConfig, FeedbackFeedforward, StepStatus};
use mptrack::model::{Input, KinematicModel, State, idx, integrate::rk4_step};
use mptrack::reference::{Reference, Segment};
use mptrack_sim::scenario::Scenario;
use mptrack_sim::sim::ClosedLoop;

const V: f64 = 20.0;

/// A straight reference along `s` at `V` for `duration` seconds.
fn straight(duration: f64) -> Reference {
    let seg = Segment {
        duration,
        speed: V,
        steer: 0.0,
    };
    Reference::from_segments([0.0, 0.0, 0.0], &[seg], 0.1, 2.8).unwrap()
}

/// Straight, then a constant left turn from `t_turn` on.
fn turn_after(t_turn: f64, duration: f64) -> Reference {
    let segs = [
        Segment {
            duration: t_turn,
            speed: V,
            steer: 0.0,
        },
        Segment {
            duration: duration - t_turn,
            speed: V,
            steer: 0.02,
        },
    ];
    Reference::from_segments([0.0, 0.0, 0.0], &segs, 0.1, 2.8).unwrap()
}

fn at_rest(r: &Reference) -> State {
    r.rest_state(r.t_start())
}

#[test]
fn a_zero_optimizer_step_is_a_named_error_not_a_hang() {
    let mut sc = Scenario::closed_loop_defaults();
    sc.optimizer.dt = 0.0;
    let e = match ClosedLoop::new(&sc.closed_loop_settings(), &straight(10.0)) {
        Ok(_) => panic!("optimizer.dt = 0 accepted"),
        Err(e) => e,
    };
    assert!(e.to_string().contains("optimizer.dt"), "{e}");
    let config = ControllerConfig {
        optimizer: sc.optimizer.clone(),
        ..Default::default()
    };
    let e = FeedbackFeedforward::new(&config, straight(10.0), &[]).unwrap_err();
    assert!(e.to_string().contains("optimizer.dt"), "{e}");
}

#[test]
fn a_scenario_file_is_a_controller_configuration() {
    let text = "[optimizer]\nbeta = 0.3\n[plant]\nmass = 1500.0\n[simulation]\nduration = 3.0\n";
    let config: ControllerConfig = toml::from_str(text).unwrap();
    assert_eq!(config.optimizer.beta, 0.3);
    assert!(config.validate().is_ok());
    let bad: ControllerConfig = toml::from_str("[feedback]\ndt = -1.0\n").unwrap();
    assert_eq!(bad.validate().unwrap_err().field, "feedback.dt");
}

#[test]
fn a_reference_too_short_says_by_how_much() {
    // 6 s of reference and a 5 s horizon: every optimizer instant after 1.0 s lacks
    // t - 1.0 s of it.
    let r = straight(6.0);
    let mut c = FeedbackFeedforward::new(&ControllerConfig::default(), r.clone(), &[]).unwrap();
    let mut x = at_rest(&r);
    for k in 0..=60 {
        let t = 0.02 * k as f64;
        x[idx::S] = V * t;
        let out = c.step(t, &x);
        assert!(out.u_cmd.iter().all(|v| v.is_finite()));
        if k == 55 {
            // t = 1.1 s: the horizon needs [1.1, 6.1] s, the reference ends at 6.0 s.
            match out.status {
                StepStatus::ReferenceTooShort { short_by, fallback } => {
                    assert!((short_by - 0.1).abs() < 1e-9, "{short_by}");
                    assert!(!fallback, "the previous nominal still covers the horizon");
                }
                other => panic!("t = {t}: {other:?}"),
            }
            assert!(matches!(
                c.last_error(),
                Some(mptrack::Error::ReferenceTooShort { .. })
            ));
        }
    }
}

#[test]
fn replanning_follows_time_under_jitter_and_dropped_ticks() {
    let r = straight(30.0);
    let mut c = FeedbackFeedforward::new(&ControllerConfig::default(), r.clone(), &[]).unwrap();
    // Ticks every 20 ms with +-4 ms of jitter, and every 7th tick dropped.
    let mut times = Vec::new();
    for k in 0..500 {
        if k % 7 == 3 {
            continue;
        }
        let jitter = 0.004 * f64::sin(1.7 * k as f64);
        times.push(0.02 * k as f64 + jitter.max(0.0));
    }
    let mut x = at_rest(&r);
    let mut replans = Vec::new();
    for &t in &times {
        x[idx::S] = V * t;
        let out = c.step(t, &x);
        if out.solve.is_some() {
            replans.push(t);
        }
    }
    // One replan at the first tick at or after each 0.1 s instant that a tick reaches.
    let mut expected = Vec::new();
    let mut next = 0.0;
    for &t in &times {
        if t >= next - 1e-9 {
            expected.push(t);
            next = 0.1 * ((t / 0.1 + 1e-6).floor() + 1.0);
        }
    }
    assert_eq!(replans, expected);
}

#[test]
fn time_going_backwards_and_bad_measurements_hold_the_command() {
    let r = straight(20.0);
    let mut c = FeedbackFeedforward::new(&ControllerConfig::default(), r.clone(), &[]).unwrap();
    let x = at_rest(&r);
    let first = c.step(0.0, &x);
    let mut y = x;
    y[idx::S] = V * 0.02;
    let second = c.step(0.02, &y);
    let back = c.step(0.01, &y);
    assert_eq!(
        back.status,
        StepStatus::TimeWentBackwards { previous: 0.02 }
    );
    assert_eq!(back.u_cmd, second.u_cmd);
    let mut nan = y;
    nan[idx::Y] = f64::NAN;
    let rejected = c.step(0.04, &nan);
    assert_eq!(rejected.status, StepStatus::MeasurementRejected);
    assert_eq!(rejected.u_cmd, second.u_cmd);
    let inf = State::repeat(f64::INFINITY);
    assert_eq!(
        c.step_with_estimate(0.06, &inf).status,
        StepStatus::MeasurementRejected
    );
    assert!(first.u_cmd.iter().all(|v| v.is_finite()));
}

/// Runs a noise-free kinematic car (RK4 of eq. 2 at 1 ms, the controller's own model) with
/// the estimator seam; `switch` = `(t, reference)` replaces the reference mid-run.
fn drive(start: &Reference, switch: Option<(f64, &Reference)>, duration: f64) -> Vec<Input> {
    let config = ControllerConfig::default();
    let mut c = FeedbackFeedforward::new(&config, start.clone(), &[]).unwrap();
    let model = KinematicModel::new(config.vehicle);
    let mut x = at_rest(start);
    let mut commands = Vec::new();
    let mut switched = false;
    for k in 0..(duration / 0.02).round() as usize {
        let t = 0.02 * k as f64;
        if let Some((ts, r)) = switch
            && !switched
            && t >= ts - 1e-9
        {
            c.set_reference(r.clone()).unwrap();
            switched = true;
        }
        let out = c.step_with_estimate(t, &x);
        commands.push(out.u_cmd);
        for _ in 0..20 {
            x = rk4_step(&model, &x, &out.u_cmd, 1e-3);
        }
    }
    commands
}

/// `set_reference` carries the nominal over through a world/path round trip, exact to
/// rounding (~1e-12 m); the loop then amplifies that by its gains over a few seconds.
const REPLAN_TOL: f64 = 1e-6;

#[test]
fn set_reference_mid_run_behaves_like_a_replan() {
    // B turns at 9 s; A never does. Before 9 - 5 = 4 s of the horizon they agree, so
    // switching from A to B at 2 s must give the run that had B from the start.
    let a = straight(30.0);
    let b = turn_after(9.0, 30.0);
    let with_b = drive(&b, None, 15.0);
    let switched = drive(&a, Some((2.0, &b)), 15.0);
    let gap = with_b
        .iter()
        .zip(&switched)
        .map(|(p, q)| (p - q).amax())
        .fold(0.0, f64::max);
    assert!(gap < REPLAN_TOL, "commands differ by {gap}");
    // And the turn is really flown: the steering settles at atan(L kappa) = 0.02.
    let last = with_b.last().unwrap()[idx::DELTA_IN];
    assert!((last - 0.02).abs() < 2e-3, "{last}");
    // Without the switch the car would not turn.
    let never = drive(&a, None, 15.0);
    assert!(never.last().unwrap()[idx::DELTA_IN].abs() < 1e-3);
}
