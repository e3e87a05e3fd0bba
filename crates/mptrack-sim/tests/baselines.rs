//! Scenario tests of the baseline controllers (pure pursuit, Stanley, lateral MPC) with
//! physical assertions, and the lateral MPC's QP against the independent Clarabel backend.

use mptrack::baseline::Baseline;
use mptrack::control::{Controller, Scheme};
use mptrack::qp::clarabel::ClarabelSolver;
use mptrack::qp::{QpSolver, SolveStatus};
use mptrack::reference::Reference;
use mptrack_sim::scenario::Scenario;
use mptrack_sim::sim::{ClosedLoop, LoopController, SimResult};

const BASELINES: [Scheme; 3] = [Scheme::PurePursuit, Scheme::Stanley, Scheme::LateralMpc];

fn scenario_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

fn lane_change() -> (Scenario, Reference) {
    let text = std::fs::read_to_string(scenario_dir().join("lane_change.toml")).unwrap();
    let sc = Scenario::from_toml_str(&text).unwrap();
    let csv = std::fs::read_to_string(scenario_dir().join("lane_change_25mps.csv")).unwrap();
    (sc, mptrack_sim::reference_csv::from_csv_str(&csv).unwrap())
}

fn evasive() -> (Scenario, Reference) {
    let sc = Scenario::evasive_lane_change();
    let reference = sc.plan().unwrap().unwrap().reference;
    (sc, reference)
}

fn closed_loop(sc: &Scenario, reference: &Reference, scheme: Scheme) -> ClosedLoop {
    let mut s = sc.closed_loop_settings();
    s.controller.scheme = scheme;
    ClosedLoop::new(&s, reference).unwrap()
}

fn run(sc: &Scenario, reference: &Reference, scheme: Scheme) -> SimResult {
    closed_loop(sc, reference, scheme).run(&mut |_| {})
}

/// Lateral RMS bounds \[m\] against the time-indexed reference, per baseline. Measured
/// with the defaults (lane change / evasive, seeds 1-5): pure pursuit 0.0089 / 0.0095,
/// Stanley 0.0064 / 0.0109 (neither reads the noisy steering measurement, so the seed
/// changes them by less than 1e-4), lateral MPC 0.0014-0.0021 / 0.0015-0.0019 (its
/// initial steering state is the filtered noisy measurement). The bounds are twice the
/// largest, rounded up: a broken law (a sign, a lost look-ahead, a wrong lag in the MPC
/// model) costs a factor of several or diverges.
fn lat_rms_bound(scheme: Scheme) -> f64 {
    match scheme {
        Scheme::PurePursuit => 0.02,
        Scheme::Stanley => 0.022,
        _ => 0.004,
    }
}

fn check_physical(res: &SimResult, scheme: Scheme, sc: &Scenario, what: &str) {
    let m = &res.metrics;
    let name = scheme.as_str();
    assert!(
        m.rms.lat < lat_rms_bound(scheme),
        "{what} {name}: lateral RMS {:.4} m",
        m.rms.lat
    );
    let (steer, accel) = (
        sc.optimizer.steer_input_limits,
        sc.optimizer.accel_input_limits,
    );
    for r in &res.log {
        assert!(
            r.u_cmd.iter().all(|v| v.is_finite()),
            "{what} {name} t = {}",
            r.t
        );
        assert!(
            r.u_cmd[0] >= steer[0] && r.u_cmd[0] <= steer[1],
            "{what} {name}: steer box"
        );
        assert!(
            r.u_cmd[1] >= accel[0] && r.u_cmd[1] <= accel[1],
            "{what} {name}: accel box"
        );
        assert!(r.nom.iter().all(|v| v.is_finite()));
    }
    if scheme == Scheme::LateralMpc {
        // One QP per feedback step, every one solved.
        assert_eq!(m.qp.solves, res.log.len(), "{what}");
        assert_eq!(m.qp.failures, 0, "{what}");
    } else {
        assert_eq!(m.qp.solves, 0, "{what} {name}");
    }
}

#[test]
fn baselines_track_the_lane_change() {
    let (sc, reference) = lane_change();
    for scheme in BASELINES {
        let res = run(&sc, &reference, scheme);
        check_physical(&res, scheme, &sc, "lane change");
    }
}

#[test]
fn baselines_track_the_evasive_lane_change_without_collision() {
    let (sc, reference) = evasive();
    for scheme in BASELINES {
        let res = run(&sc, &reference, scheme);
        check_physical(&res, scheme, &sc, "evasive");
        let safety = mptrack_sim::safety::evaluate(
            res.log.iter().map(|r| (r.t, &r.plant)),
            sc.road.as_ref().unwrap(),
            sc.host.as_ref().unwrap(),
            &sc.actors,
        );
        assert!(!safety.overlap, "{}: collision", scheme.as_str());
    }
}

/// A scheme name in a scenario file selects the baseline.
#[test]
fn scheme_key_selects_the_baseline() {
    for (name, scheme) in [
        ("pure_pursuit", Scheme::PurePursuit),
        ("stanley", Scheme::Stanley),
        ("lateral_mpc", Scheme::LateralMpc),
    ] {
        let text = format!(
            "[reference]\nsegments = [{{ duration = 10.0, speed = 20.0, steer = 0.0 }}]\n\
             [controller]\nscheme = \"{name}\"\n"
        );
        let sc = Scenario::from_toml_str(&text).unwrap();
        assert_eq!(sc.controller.scheme, scheme);
        let reference = sc.segment_reference().unwrap().unwrap();
        let cl = closed_loop(&sc, &reference, sc.controller.scheme);
        assert!(
            matches!(cl.controller, LoopController::Baseline(_)),
            "{name}"
        );
    }
    let e = Scenario::from_toml_str("[baseline.stanley]\ngain = -1\n").unwrap_err();
    assert!(e.to_string().contains("baseline.stanley.gain"), "{e}");
    let e = Scenario::from_toml_str("[baseline.lateral_mpc]\nhorizn = 3\n").unwrap_err();
    assert!(e.to_string().contains("horizn"), "{e}");
}

/// Agreement of the two backends, `|x_own - x_cl|_inf / (1 + |x_cl|_inf)`: Clarabel stops
/// at gap and feasibility residuals of 1e-10 in its equilibrated space, which gives 1e-6 in
/// `x` when the active sides carry multipliers well above that (the reasoning of
/// `AGREE_TOL` in tests/properties.rs).
const AGREE_TOL: f64 = 1e-6;

/// The lateral MPC's QP, taken from the closed loop at several steps of the evasive lane
/// change (straight, during the lane change, after it), solved by Clarabel: the same `U*`.
#[test]
fn lateral_mpc_qp_agrees_with_clarabel() {
    let (sc, reference) = evasive();
    let mut cl = closed_loop(&sc, &reference, Scheme::LateralMpc);
    let dt = cl.controller.dt();
    let checks = [10usize, 150, 250, 350, 500, 700];
    let mut compared = 0;
    for k in 0..=*checks.last().unwrap() {
        let t = cl.t0 + k as f64 * dt;
        let y = cl.sensor.measure(&cl.plant.state());
        let out = cl.controller.step(t, &y);
        cl.plant.advance(&out.u_cmd, dt);
        if !checks.contains(&k) {
            continue;
        }
        assert_eq!(out.solve.unwrap().status, SolveStatus::Solved, "step {k}");
        let Some(Baseline::LateralMpc(mpc)) = cl.controller.baseline() else {
            panic!("not the MPC");
        };
        let qp = mpc.qp();
        let mut clarabel = ClarabelSolver::new(qp.n(), qp.m());
        let info = clarabel.solve(qp, None);
        assert_eq!(info.status, SolveStatus::Solved, "step {k}");
        let (own, other) = (mpc.solution(), clarabel.x());
        let scale = 1.0 + other.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let d = own
            .iter()
            .zip(other)
            .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()))
            / scale;
        assert!(d <= AGREE_TOL, "step {k}: disagreement {d:e}");
        compared += 1;
    }
    assert_eq!(compared, checks.len());
}
