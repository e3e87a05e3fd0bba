//! Times the TVLQR pass alone (development aid, no simulator needed): 250 steps about a
//! curving nominal, in the path frame (as the controller runs it) and in the world frame
//! (as `mptrack bench` times it); fastest and median of 200 batches of 20 passes.
//!
//! `cargo run --release -p mptrack --example profile_tvlqr [BATCHES]`
use mptrack::lqr::{LqrSettings, Tvlqr};
use mptrack::model::KinematicParams;
use mptrack::test_support::curving_nominal;
use std::time::Instant;

fn main() {
    // `MPTRACK_SIMD=avx512|avx2|portable` forces the kernels' SIMD level.
    if let Err(e) = mptrack::kernels::force_from_env(std::env::var_os) {
        eprintln!("error: {e}");
        std::process::exit(2);
    }
    let settings = LqrSettings::default();
    let n = 250;
    let mut lqr = Tvlqr::new(&settings, KinematicParams::default(), n).expect("settings");
    let (x, u, curv) = curving_nominal(settings.dt, n);
    // `profile_tvlqr N` runs N batches (1 for `valgrind --tool=callgrind`).
    let batches: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(200);
    for (frame, curvature) in [("path", Some(&curv[..])), ("world", None)] {
        let mut per_pass = Vec::with_capacity(batches);
        for _ in 0..batches {
            let t = Instant::now();
            for _ in 0..20 {
                assert!(lqr.update_on_path(&x, &u, curvature).is_updated());
            }
            per_pass.push(t.elapsed().as_secs_f64() / 20.0 * 1e6);
        }
        per_pass.sort_by(f64::total_cmp);
        println!(
            "TVLQR pass, {n} steps, {frame} frame, {}: fastest {:.1} us, median {:.1} us",
            mptrack::kernels::level(),
            per_pass[0],
            per_pass[per_pass.len() / 2]
        );
    }
}
