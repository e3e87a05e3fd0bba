//! Stability margins of the TVLQR's steering loop (docs/robustness.md): the gain of the
//! default `[feedback]` on a straight nominal at the speeds of the shipped manoeuvres, for
//! several `feedback.steer_rate_weight`, evaluated on the prediction model (`[vehicle]`
//! defaults: `lambda_1` = 4 1/s; the gain is designed with `design_lag_factor`).
//!
//! `cargo run --release -p mptrack --example margins`

use mptrack::linearize::paper_b;
use mptrack::lqr::{LqrSettings, Tvlqr, augmented};
use mptrack::margins::steering_margins;
use mptrack::model::{Input, KinematicModel, KinematicParams, State, StateMatrix, VehicleModel};

fn main() {
    // `MPTRACK_SIMD=avx512|avx2|portable` forces the kernels' SIMD level.
    if let Err(e) = mptrack::kernels::force_from_env(std::env::var_os) {
        eprintln!("error: {e}");
        std::process::exit(2);
    }
    let vehicle = KinematicParams::default();
    println!(
        "| v [m/s] | steer_rate_weight | crossover [rad/s] | phase margin [deg] | delay margin [ms] | gain margin [dB] |"
    );
    println!("|---:|---:|---:|---:|---:|---:|");
    for v in [16.7, 20.0, 25.0] {
        for w in [0.0, 0.25, 0.5, 1.0, 2.0, 4.0] {
            let settings = LqrSettings {
                steer_rate_weight: w,
                ..LqrSettings::default()
            };
            let n = 250;
            let x = State::new(0.0, 0.0, 0.0, 0.0, v, 0.0);
            let mut lqr = Tvlqr::new(&settings, settings.design_params(&vehicle), n).unwrap();
            assert!(
                lqr.update(&vec![x; n], &vec![Input::zeros(); n])
                    .is_updated()
            );
            // The loop on the prediction model itself (not the slower design model).
            let jx = KinematicModel::new(vehicle).jacobian_x(&x, &Input::zeros());
            let a = StateMatrix::identity() + jx * settings.dt;
            let (az, bz) = augmented(&a, &paper_b(&vehicle, settings.dt), &settings.integrate);
            let m = steering_margins(&az, &bz, lqr.gain(0), settings.dt);
            println!(
                "| {v} | {w} | {:.2} | {:.1} | {:.0} | {:.1} |",
                m.crossover.unwrap_or(f64::NAN),
                m.phase_margin.to_degrees(),
                m.delay_margin * 1e3,
                20.0 * m.gain_margin.log10()
            );
        }
    }
}
