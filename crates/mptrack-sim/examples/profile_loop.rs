//! Runs the evasive lane change closed loop repeatedly (a target for `perf record`) and
//! prints the realtime factor of the fastest run and the per-part times of the replans.
//!
//! `cargo run --release -p mptrack --example profile_loop [runs]`
use mptrack_sim::scenario::Scenario;
use mptrack_sim::sim::{ClosedLoop, Tick};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // `MPTRACK_SIMD=avx512|avx2|portable` forces the kernels' SIMD level.
    if let Err(e) = mptrack::kernels::force_from_env(std::env::var_os) {
        eprintln!("error: {e}");
        std::process::exit(2);
    }
    let runs: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(50);
    let sc = Scenario::evasive_lane_change();
    let plan = sc.plan().expect("built-in has a road")?;
    let settings = sc.closed_loop_settings();
    let mut best = f64::INFINITY;
    let mut qp_us = Vec::new();
    let stats = std::env::var("STATS").is_ok();
    let mut prev_a = Vec::new();
    let mut prev_b = Vec::new();
    for _ in 0..runs {
        let mut cl = ClosedLoop::new(&settings, &plan.reference)?;
        let start = Instant::now();
        for k in 0..cl.steps() {
            let Tick { t, out, .. } = cl.step(k);
            if let Some(s) = out.solve {
                qp_us.push(s.solve_time.as_secs_f64() * 1e6);
                if stats && let mptrack_sim::sim::LoopController::Tracking(c) = &cl.controller {
                    let opt = c.optimizer();
                    let (yb, yr) = opt.multipliers();
                    let active = yb.iter().chain(yr).filter(|v| **v != 0.0).count();
                    let (a, b, _) = opt.stages();
                    let same = prev_a.as_slice() == a && prev_b.as_slice() == b;
                    prev_a.clear();
                    prev_a.extend_from_slice(a);
                    prev_b.clear();
                    prev_b.extend_from_slice(b);
                    eprintln!(
                        "t {t:6.2} iters {:3} active {active:3} stages_same {same}",
                        s.iterations
                    );
                }
            }
        }
        best = best.min(start.elapsed().as_secs_f64());
    }
    qp_us.sort_by(f64::total_cmp);
    let duration = settings.simulation.duration;
    println!(
        "fastest run {:.2} ms: realtime factor {:.0}; build+solve p50 {:.1} us",
        best * 1e3,
        duration / best,
        qp_us[qp_us.len() / 2]
    );
    Ok(())
}
