//! The controller in your own loop: a hand-written plant, a planner that publishes a new
//! reference mid-run, and the streaming API (`FeedbackFeedforward::new`, `set_reference`,
//! `step`). Run with `cargo run --release -p mptrack --example own_loop`; `cargo test`
//! runs it too and checks that the replan is flown.
//!
//! The plant is deliberately not the controller's model: a kinematic bicycle whose steering
//! actuator is 20 % slower than the model's and whose engine loses 0.3 m/s² to drag, integrated
//! by explicit Euler at 1 ms, with ticks of the loop that jitter by up to 3 ms.

use mptrack::control::{Controller, ControllerConfig, FeedbackFeedforward};
use mptrack::model::{Input, State, idx};
use mptrack::reference::{Reference, Segment, path_errors};

/// The user's own vehicle: `[s, y, theta, delta, v, alpha]` with a slow steering lag.
struct MyCar {
    x: State,
}

impl MyCar {
    fn advance(&mut self, u: &Input, dt: f64) {
        let (wheelbase, steer_lag, accel_lag, drag) = (2.8, 3.2, 2.5, 0.3);
        let h = 1e-3;
        for _ in 0..(dt / h).round() as usize {
            let x = self.x;
            let d = State::new(
                x[idx::V] * x[idx::THETA].cos(),
                x[idx::V] * x[idx::THETA].sin(),
                x[idx::V] / wheelbase * x[idx::DELTA].tan(),
                steer_lag * (u[idx::DELTA_IN] - x[idx::DELTA]),
                x[idx::ALPHA] - drag,
                accel_lag * (u[idx::ALPHA_IN] - x[idx::ALPHA]),
            );
            self.x += d * h;
        }
    }
}

/// What the planner publishes: straight at 20 m/s, or a left lane change of about 3.5 m
/// (a steering doublet) starting at `t_start`.
fn plan(t_start: Option<f64>) -> Reference {
    let seg = |duration, steer| Segment {
        duration,
        speed: 20.0,
        steer,
    };
    let segs = match t_start {
        None => vec![seg(30.0, 0.0)],
        Some(t0) => vec![
            seg(t0, 0.0),
            seg(1.5, 0.01),
            seg(1.5, -0.01),
            seg(30.0 - t0 - 3.0, 0.0),
        ],
    };
    Reference::from_segments([0.0, 0.0, 0.0], &segs, 0.1, 2.8).expect("valid segments")
}

/// Runs 12 s; returns the largest lateral error to the current reference, the car's final
/// lateral position and the number of steps that were not a plain track or a solve.
fn run(print: bool) -> (f64, f64, usize) {
    let config = ControllerConfig::default();
    let mut reference = plan(None);
    let mut ctl = FeedbackFeedforward::new(&config, reference.clone(), &[]).expect("valid");
    let mut car = MyCar {
        x: reference.rest_state(0.0),
    };
    let (mut worst, mut odd) = (0.0f64, 0);
    let mut t = 0.0;
    let mut k = 0;
    while t < 12.0 {
        if k == 150 {
            // t = 3 s: the planner publishes a lane change starting at 5 s.
            reference = plan(Some(5.0));
            ctl.set_reference(reference.clone()).expect("a path");
        }
        let out = ctl.step(t, &car.x);
        if !matches!(out.status.as_str(), "tracking" | "solved") {
            odd += 1;
        }
        let e = path_errors(&reference.sample(t), &car.x);
        worst = worst.max(e.lat.abs());
        if print && k % 25 == 0 {
            println!(
                "t = {t:5.2} s  y = {:6.3} m  lateral error = {:+.4} m  delta_in = {:+.4} rad  {}",
                car.x[idx::Y],
                e.lat,
                out.u_cmd[idx::DELTA_IN],
                out.status.as_str()
            );
        }
        // The next tick comes 20 ms later, give or take 3 ms.
        let dt = ctl.dt() + 0.003 * (0.7 * k as f64).sin();
        car.advance(&out.u_cmd, dt);
        t += dt;
        k += 1;
    }
    (worst, car.x[idx::Y], odd)
}

fn main() {
    // `MPTRACK_SIMD=avx512|avx2|portable` forces the kernels' SIMD level.
    if let Err(e) = mptrack::kernels::force_from_env(std::env::var_os) {
        eprintln!("error: {e}");
        std::process::exit(2);
    }
    let (worst, y, odd) = run(true);
    println!("largest lateral error: {worst:.4} m; final y: {y:.3} m; unusual steps: {odd}");
}

#[test]
fn the_replanned_lane_change_is_flown() {
    let (worst, y, odd) = run(false);
    // The lane change published at 3 s is flown: the car ends in the new lane, and tracks
    // the reference to within a tenth of a metre on the way despite the slower steering and
    // the drag that the controller's model lacks (measured: 0.067 m).
    let y_ref = plan(Some(5.0)).sample(12.0)[idx::Y];
    assert!(
        (y - y_ref).abs() < 0.01 && y > 3.0,
        "final y {y} vs {y_ref}"
    );
    assert!(worst < 0.1, "lateral error {worst} m");
    assert_eq!(odd, 0, "every step tracked or solved");
}
