//! Fault injection: every fault ends in its documented fallback with finite commands, and
//! is counted.

use mptrack_sim::faults::{Dropout, DropoutMode, FaultSettings, Spike, Window};
use mptrack_sim::scenario::Scenario;
use mptrack_sim::sim::{ClosedLoop, SimResult};

fn scenario() -> Scenario {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let text = std::fs::read_to_string(dir.join("lane_change.toml")).unwrap();
    let mut sc = Scenario::from_toml_str(&text).unwrap();
    sc.reference.as_mut().unwrap().csv = Some(
        dir.join("lane_change_25mps.csv")
            .to_string_lossy()
            .into_owned(),
    );
    sc
}

fn run(faults: FaultSettings, deadline_us: Option<f64>) -> SimResult {
    let mut sc = scenario();
    sc.faults = faults;
    sc.controller.solve_deadline_us = deadline_us;
    let csv = sc.reference.as_ref().unwrap().csv.clone().unwrap();
    let text = std::fs::read_to_string(csv).unwrap();
    let reference = mptrack_sim::reference_csv::from_csv_str(&text).unwrap();
    let mut cl = ClosedLoop::new(&sc.closed_loop_settings(), &reference).unwrap();
    cl.run(&mut |_| {})
}

fn all_finite(r: &SimResult) -> bool {
    r.log
        .iter()
        .all(|row| row.u_cmd.iter().all(|v| v.is_finite()))
}

/// Feedback steps in `duration` seconds at the paper's 0.02 s.
fn steps(duration: f64) -> usize {
    (duration / 0.02).round() as usize
}

/// A fault may cost tracking, but the loop must stay on the road: the lane change's
/// lateral RMS stays below a lane's half width.
const HALF_LANE: f64 = 1.75;

#[test]
fn every_third_solve_failing_keeps_the_nominal() {
    let r = run(
        FaultSettings {
            solver_failure_every: 3,
            ..Default::default()
        },
        None,
    );
    let m = &r.metrics;
    assert_eq!(m.faults.solver_failures, m.qp.solves / 3);
    assert!(all_finite(&r));
    assert!(m.rms.lat < 0.1, "lateral RMS {}", m.rms.lat);
}

#[test]
fn late_solves_fall_back_to_the_reference() {
    // Every solve takes 100 us on the injected clock against a 50 us deadline.
    let r = run(
        FaultSettings {
            solve_time_us: Some(100.0),
            ..Default::default()
        },
        Some(50.0),
    );
    let m = &r.metrics;
    assert_eq!(m.faults.deadline_misses, m.qp.solves);
    assert!(all_finite(&r));
    assert!(m.rms.lat < HALF_LANE, "lateral RMS {}", m.rms.lat);
    // Within the deadline nothing is missed.
    let ok = run(
        FaultSettings {
            solve_time_us: Some(40.0),
            ..Default::default()
        },
        Some(50.0),
    );
    assert_eq!(ok.metrics.faults.deadline_misses, 0);
}

#[test]
fn sensor_dropouts_hold_or_track_on() {
    for mode in [DropoutMode::Nan, DropoutMode::Stale] {
        let r = run(
            FaultSettings {
                dropout: Some(Dropout {
                    start: 4.0,
                    duration: 0.5,
                    mode,
                }),
                ..Default::default()
            },
            None,
        );
        assert_eq!(r.metrics.faults.dropout_steps, steps(0.5), "{mode:?}");
        assert!(all_finite(&r), "{mode:?}");
        assert!(
            r.metrics.rms.lat < HALF_LANE,
            "{mode:?}: {}",
            r.metrics.rms.lat
        );
    }
}

#[test]
fn a_stuck_actuator_and_a_spike_are_survived() {
    let r = run(
        FaultSettings {
            stuck: Some(Window {
                start: 4.0,
                duration: 0.5,
            }),
            spike: Some(Spike {
                time: 6.0,
                offset: [0.0, 1.0, 0.0, 0.05, 0.0, 2.0],
            }),
            ..Default::default()
        },
        None,
    );
    assert_eq!(r.metrics.faults.stuck_steps, steps(0.5));
    assert_eq!(r.metrics.faults.spikes, 1);
    assert!(all_finite(&r));
    assert!(r.metrics.rms.lat < HALF_LANE, "{}", r.metrics.rms.lat);
}

#[test]
fn fault_keys_are_validated() {
    let text = "[faults]\nsolver_failure_probability = 1.5\n";
    let e = Scenario::from_toml_str(text).unwrap_err();
    assert!(
        e.to_string().contains("faults.solver_failure_probability"),
        "{e}"
    );
    let e =
        Scenario::from_toml_str("[faults.dropout]\nstart = 1.0\nduration = -1.0\n").unwrap_err();
    assert!(e.to_string().contains("faults.dropout.duration"), "{e}");
}

/// Anti-windup, tested where it matters: steering stuck at the start of the lane change
/// (1.5 s from t = 2 s) with an integrator on the lateral error (`integral_weight[1] =
/// 1e-2`). The feedback asks for more steering than the limit all that time; integrating
/// regardless winds up the lateral integral, which then overshoots the target lane when the
/// steering frees. Measured (seed 1): lateral RMS 0.165 m without anti-windup, 0.057 m with
/// the conditional integration, and 0.058 m without any lateral integrator. The test asks for
/// at least a factor `WINDUP_FACTOR` between the first two, and for the conditional case to
/// stay within `WINDUP_SLACK` of the loop without a lateral integrator (what it should
/// approach when the integral is frozen while saturated). The controller is the earlier,
/// stiffer one (`steer_rate_weight = 0`, `design_lag_factor = [0.7, 1]`, `reset_heading =
/// 0.1`, the defaults these figures were measured with): the defaults of docs/robustness.md
/// section 7 wind up less (0.102 against 0.077 m), and the mechanism is what is tested here.
const WINDUP_FACTOR: f64 = 2.0;
/// See [`WINDUP_FACTOR`]: 5 mm, a tenth of the stuck loop's lateral RMS.
const WINDUP_SLACK: f64 = 0.005;

#[test]
fn conditional_anti_windup_prevents_the_overshoot_of_a_wound_up_integrator() {
    use mptrack::control::AntiWindup;
    let lateral_rms = |anti_windup: AntiWindup, w_y: f64| {
        let mut sc = scenario();
        sc.controller.anti_windup = anti_windup;
        sc.feedback.integral_weight[1] = w_y;
        sc.feedback.steer_rate_weight = 0.0;
        sc.feedback.design_lag_factor = [0.7, 1.0];
        sc.controller.reset_heading = 0.1;
        sc.faults.stuck = Some(Window {
            start: 2.0,
            duration: 1.5,
        });
        let csv = sc.reference.as_ref().unwrap().csv.clone().unwrap();
        let text = std::fs::read_to_string(csv).unwrap();
        let reference = mptrack_sim::reference_csv::from_csv_str(&text).unwrap();
        let mut cl = ClosedLoop::new(&sc.closed_loop_settings(), &reference).unwrap();
        let r = cl.run(&mut |_| {});
        assert!(all_finite(&r));
        assert!(
            r.metrics.input_limit_violations > 0,
            "the steering saturates"
        );
        r.metrics.rms.lat
    };
    let none = lateral_rms(AntiWindup::None, 1e-2);
    let conditional = lateral_rms(AntiWindup::Conditional, 1e-2);
    let no_integral = lateral_rms(AntiWindup::Conditional, 0.0);
    assert!(
        none >= WINDUP_FACTOR * conditional,
        "without anti-windup {none} m, conditional {conditional} m"
    );
    assert!(
        conditional <= no_integral + WINDUP_SLACK,
        "conditional {conditional} m, no lateral integrator {no_integral} m"
    );
}
