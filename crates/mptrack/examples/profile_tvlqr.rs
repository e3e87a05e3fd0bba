//! Times the TVLQR pass alone (development aid, no simulator needed): 250 steps about a
//! curving nominal in the path frame, fastest of 200 batches of 20 passes.
//!
//! `cargo run --release -p mptrack --example profile_tvlqr`
use mptrack::lqr::{LqrSettings, Tvlqr};
use mptrack::model::{Input, KinematicParams, State};
use std::time::Instant;

/// `MPTRACK_SIMD=avx512|avx2|portable` forces the kernels' SIMD level (unset or empty: the
/// detected one); a bad value ends the process with an error naming the variable.
fn simd_from_env() {
    match std::env::var("MPTRACK_SIMD") {
        Ok(v) if !v.is_empty() => {
            if let Err(e) = mptrack::kernels::force_named(&v) {
                eprintln!("error: environment variable MPTRACK_SIMD={v}: {e}");
                std::process::exit(2);
            }
        }
        _ => {}
    }
}

fn main() {
    simd_from_env();
    let settings = LqrSettings::default();
    let n = 250;
    let mut lqr = Tvlqr::new(&settings, KinematicParams::default(), n).expect("settings");
    let x: Vec<State> = (0..=n)
        .map(|k| {
            let t = k as f64 * settings.dt;
            State::new(
                15.0 * t,
                0.5 * (0.7 * t).sin(),
                0.05 * (0.7 * t).cos(),
                0.02 * (0.5 * t).sin(),
                15.0 + 0.3 * t,
                0.1,
            )
        })
        .collect();
    let u = vec![Input::new(0.01, 0.1); n];
    let curv: Vec<(f64, f64)> = (0..n).map(|k| (0.01 + 1e-4 * k as f64, 1e-4)).collect();
    // `profile_tvlqr N` runs N batches (1 for `valgrind --tool=callgrind`).
    let batches: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(200);
    let mut best = f64::INFINITY;
    for _ in 0..batches {
        let t = Instant::now();
        for _ in 0..20 {
            assert!(lqr.update_on_path(&x, &u, Some(&curv)).is_updated());
        }
        best = best.min(t.elapsed().as_secs_f64() / 20.0 * 1e6);
    }
    println!("TVLQR pass, {n} steps, path frame: fastest {best:.1} us");
}
