//! Scenario tests of the closed loop (Sec. IV.B) with physical assertions.

use mptrack::model::{State, idx};
use mptrack::reference::Reference;
use mptrack_sim::scenario::Scenario;
use mptrack_sim::sim::{ClosedLoop, SimResult};

fn scenario_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

fn load(name: &str) -> Scenario {
    let text = std::fs::read_to_string(scenario_dir().join(name)).unwrap();
    Scenario::from_toml_str(&text).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn reference_of(sc: &Scenario) -> Reference {
    if let Some(plan) = sc.plan() {
        return plan.expect("shipped scenarios are plannable").reference;
    }
    match sc.reference.as_ref().and_then(|r| r.csv.as_ref()) {
        Some(csv) => {
            let text = std::fs::read_to_string(scenario_dir().join(csv)).unwrap();
            mptrack_sim::reference_csv::from_csv_str(&text).unwrap()
        }
        None => sc.segment_reference().unwrap().unwrap(),
    }
}

fn run(sc: &Scenario) -> SimResult {
    let reference = reference_of(sc);
    let mut cl = ClosedLoop::new(&sc.closed_loop_settings(), &reference).unwrap();
    cl.run(&mut |_| {})
}

/// The targets for the lane change with the default noise.
const LAT_RMS_TARGET: f64 = 0.05;
const LAT_MAX_TARGET: f64 = 0.15;

/// Scale of the lateral deviation a steering-measurement error can cause before the loop
/// reacts: a steering error `e` acting for about one steering-lag time constant
/// `T = 1/lambda_1` moves the car by `1/2 (v^2 / L) e T^2`; with `e = sigma_delta`
/// (0.002 rad), v = 25 m/s, L = 2.8 m, T = 0.25 s this is 0.014 m. The noisy run's lateral
/// RMS may exceed the noise-free one by at most that much.
fn noise_lateral_scale(sc: &Scenario, v: f64) -> f64 {
    let t = 1.0 / sc.plant.steer_lag;
    0.5 * v * v / sc.plant.wheelbase * sc.plant.noise.delta_std * t * t
}

#[test]
fn lane_change_with_noise_stays_within_the_lateral_bounds() {
    let sc = load("lane_change.toml");
    let noisy = run(&sc);
    let mut clean_sc = sc.clone();
    clean_sc.plant.noise.delta_std = 0.0;
    clean_sc.plant.noise.alpha_std = 0.0;
    let clean = run(&clean_sc);
    let m = &noisy.metrics;
    assert_eq!(m.qp.failures, 0);
    assert!(m.rms.lat <= LAT_RMS_TARGET, "lateral RMS {}", m.rms.lat);
    assert!(m.max.lat <= LAT_MAX_TARGET, "lateral max {}", m.max.lat);
    let scale = noise_lateral_scale(&sc, 25.0);
    assert!(
        m.rms.lat <= clean.metrics.rms.lat + scale,
        "noise adds {} m > {scale} m",
        m.rms.lat - clean.metrics.rms.lat
    );
}

#[test]
fn same_seed_gives_a_bit_identical_log() {
    let sc = load("lane_change.toml");
    let a = run(&sc);
    let b = run(&sc);
    assert_eq!(a.log.len(), b.log.len());
    for (ra, rb) in a.log.iter().zip(&b.log) {
        // PartialEq on f64 is exact: bit-identical for finite values.
        assert_eq!(ra, rb, "t = {}", ra.t);
    }
    let mut other = sc.clone();
    other.simulation.seed += 1;
    let c = run(&other);
    assert!(
        a.log
            .iter()
            .zip(&c.log)
            .any(|(ra, rc)| ra.u_cmd != rc.u_cmd)
    );
}

/// Rounding of the LTV prediction and the Riccati pass over 15 s: errors of order 1e-12.
const ZERO_ERROR_TOL: f64 = 1e-9;

#[test]
fn zero_error_stays_zero_on_a_straight_road_without_noise() {
    // The plant without drag, rolling resistance or noise equals eq. 2 with the same lags,
    // so a vehicle on a straight constant-speed reference never leaves it.
    let mut sc = Scenario::closed_loop_defaults();
    sc.plant.drag_coefficient = 0.0;
    sc.plant.rolling_resistance = 0.0;
    sc.plant.noise.delta_std = 0.0;
    sc.plant.noise.alpha_std = 0.0;
    let n = 250;
    let t: Vec<f64> = (0..=n).map(|k| k as f64 * 0.1).collect();
    let x: Vec<State> = t
        .iter()
        .map(|tk| State::new(20.0 * tk, 1.75, 0.0, 0.0, 20.0, 0.0))
        .collect();
    let reference = Reference::new(t, x).unwrap();
    let mut cl = ClosedLoop::new(&sc.closed_loop_settings(), &reference).unwrap();
    let res = cl.run(&mut |_| {});
    let m = res.metrics;
    for e in [m.max.lon, m.max.lat, m.max.heading, m.max.speed] {
        assert!(e < ZERO_ERROR_TOL, "{m:?}");
    }
    for row in &res.log {
        assert!(
            row.u_cmd.amax() < ZERO_ERROR_TOL,
            "t = {}: {:?}",
            row.t,
            row.u_cmd
        );
        assert!(row.plant[idx::DELTA].abs() < ZERO_ERROR_TOL);
    }
}

/// Lateral RMS against the planned reference allowed for the planned scenarios: twice the
/// single-lane-change target, since the plans brake and steer at once (Sec. IV.B).
const PLANNED_LAT_RMS_BOUND: f64 = 0.1;
/// The planner allows the post-merge gap to fall short of the headway rule by 0.25 m for
/// up to 1 s (`planner.headway_grace`); tracking errors add their longitudinal RMS.
const HEADWAY_SLACK_S: f64 = 0.1;

#[test]
fn shipped_planned_scenarios_are_safe_and_tracked() {
    for name in [
        "evasive_lane_change.toml",
        "slow_lead_lane_change.toml",
        "double_lane_change.toml",
        "curve_lane_change_r300.toml",
    ] {
        let sc = load(name);
        let res = run(&sc);
        let m = &res.metrics;
        assert_eq!(m.qp.failures, 0, "{name}");
        assert!(
            m.rms.lat <= PLANNED_LAT_RMS_BOUND,
            "{name}: lateral RMS {}",
            m.rms.lat
        );
        let (road, host) = (sc.road.as_ref().unwrap(), sc.host.as_ref().unwrap());
        let safety = mptrack_sim::safety::evaluate(
            res.log.iter().map(|r| (r.t, &r.plant)),
            road,
            host,
            &sc.actors,
        );
        assert!(!safety.overlap, "{name}: {safety:?}");
        for (actor, d) in &safety.min_distance {
            assert!(*d >= sc.planner.safety_margin, "{name}: {actor} at {d} m");
        }
        if let Some(h) = safety.min_time_headway_settled {
            assert!(
                h >= sc.planner.time_headway - HEADWAY_SLACK_S,
                "{name}: headway {h} s"
            );
        }
        // Every logged value is finite: the vehicle never receives NaN.
        assert!(
            res.log
                .iter()
                .all(|r| r.u_cmd.iter().all(|v| v.is_finite()))
        );
    }
}

#[test]
fn evasive_builtin_changes_lanes_before_the_van() {
    let sc = Scenario::evasive_lane_change();
    let res = run(&sc);
    let van = &sc.actors[0];
    // By the time the host's rear axle reaches the van's rear, it is in the left lane.
    let row = res
        .log
        .iter()
        .find(|r| r.plant[idx::S] >= van.s - van.length / 2.0 - 5.0)
        .expect("the host reaches the van within 15 s");
    assert!(
        row.plant[idx::Y] > 3.5,
        "y = {} at s = {}",
        row.plant[idx::Y],
        row.plant[idx::S]
    );
}

#[test]
fn failing_solves_are_counted_and_the_loop_carries_on() {
    // A state constraint y <= -10 m that no input can satisfy: every solve is infeasible.
    let mut sc = load("lane_change.toml");
    sc.optimizer.state_constraints = vec![mptrack::optimizer::StateConstraint {
        g: [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        h: -10.0,
        soft: false,
        weight: None,
    }];
    let res = run(&sc);
    let m = &res.metrics;
    assert!(m.qp.solves > 0);
    assert_eq!(m.qp.failures, m.qp.solves);
    assert!(
        res.log
            .iter()
            .all(|r| r.u_cmd.iter().all(|v| v.is_finite()))
    );
    // The fallback tracks the raw reference with the TVLQR: the lateral error stays within
    // the bound of the feedback-only scheme on this scenario (a few cm, see --compare).
    assert!(m.max.lat < LAT_MAX_TARGET, "lateral max {}", m.max.lat);
}

/// The target on the R = 100 m curve.
const CURVE_LAT_RMS_TARGET: f64 = 0.05;

#[test]
fn curve_at_any_heading_is_tracked_in_the_path_frame() {
    use mptrack::control::InitialStateMode;
    use mptrack::linearize::Frame;
    let sc = load("curve_r100.toml");
    let m = run(&sc).metrics;
    assert_eq!(m.qp.failures, 0);
    assert_eq!(m.resets, 0, "resets on the curve");
    assert_eq!(m.input_limit_violations, 0, "saturated steps on the curve");
    assert!(
        m.rms.lat <= CURVE_LAT_RMS_TARGET,
        "lateral RMS {}",
        m.rms.lat
    );
    // The paper's formulation (eq. 3 in world coordinates, nominal initial state) is the
    // defect the path frame removes: at 1.25 rad of heading it is more than ten times worse.
    let mut paper = sc.clone();
    paper.optimizer.frame = Frame::World;
    paper.controller.initial_state = InitialStateMode::Nominal;
    let p = run(&paper).metrics;
    assert!(
        p.rms.lat > 10.0 * m.rms.lat,
        "world {} vs path {}",
        p.rms.lat,
        m.rms.lat
    );
}

/// A saturated recovery: the car starts `OFFSET` m to the right of a straight reference,
/// so that the feedback asks for more than the steering box. Without oscillation means: the
/// lateral error crosses zero at most once, overshoots by less than a tenth of the offset,
/// and the command leaves the limit for good within `RECOVERY_TIME`.
const OFFSET: f64 = 2.0;
const RECOVERY_TIME: f64 = 4.0;
/// Band around zero for counting crossings: a hundredth of the offset \[m\].
const BAND: f64 = 0.01 * OFFSET;

#[test]
fn saturated_recovery_without_windup_or_oscillation() {
    let mut sc = load("lane_change.toml");
    sc.simulation.duration = 10.0;
    let reference = {
        let seg = mptrack::reference::Segment {
            duration: 20.0,
            speed: 20.0,
            steer: 0.0,
        };
        Reference::from_segments([0.0, 0.0, 0.0], &[seg], 0.1, 2.8).unwrap()
    };
    let mut s = sc.closed_loop_settings();
    s.simulation.initial_state = Some([0.0, -OFFSET, 0.0, 0.0, 20.0, 0.0]);
    s.plant.noise.delta_std = 0.0;
    s.plant.noise.alpha_std = 0.0;
    // A tight box, so that recovering from the offset must saturate.
    s.optimizer.steer_input_limits = [-0.03, 0.03];
    s.controller.headroom = [0.005, 0.25];
    let mut cl = ClosedLoop::new(&s, &reference).unwrap();
    let r = cl.run(&mut |_| {});
    let lat: Vec<f64> = r.log.iter().map(|row| row.err.lat).collect();
    let sat_steps = r.log.iter().filter(|row| row.saturated).count();
    assert!(sat_steps > 0, "the recovery must saturate to test anything");
    let last_sat = r.log.iter().rposition(|row| row.saturated).unwrap();
    assert!(
        r.log[last_sat].t <= RECOVERY_TIME,
        "saturated until {}",
        r.log[last_sat].t
    );
    // Zero crossings of the error outside a band of BAND m (the noise-free loop settles
    // into it; the noise would make crossings inside it meaningless).
    let signs: Vec<f64> = lat
        .iter()
        .filter(|e| e.abs() > BAND)
        .map(|e| e.signum())
        .collect();
    let crossings = signs.windows(2).filter(|w| w[0] != w[1]).count();
    assert!(
        crossings <= 1,
        "lateral error crosses zero {crossings} times"
    );
    let overshoot = lat.iter().cloned().fold(0.0f64, f64::max);
    assert!(overshoot < 0.1 * OFFSET, "overshoot {overshoot}");
    assert!(
        lat.last().unwrap().abs() < 0.05,
        "final error {}",
        lat.last().unwrap()
    );
}

/// Dead time of 100 ms on both commands of the plant (real steering and powertrain
/// controllers have 50-150 ms).
const DEAD_TIME: f64 = 0.1;

#[test]
fn dead_time_compensation_beats_the_uncompensated_loop() {
    let mut sc = load("curve_r100.toml");
    sc.plant.steer_delay = DEAD_TIME;
    sc.plant.accel_delay = DEAD_TIME;
    let blind = run(&sc).metrics;
    let blind_earlier = run(&with_earlier_defaults(&sc)).metrics;
    sc.vehicle.steer_delay = DEAD_TIME;
    sc.vehicle.accel_delay = DEAD_TIME;
    let compensated = run(&sc).metrics;
    assert_eq!(compensated.qp.failures, 0);
    assert!(
        compensated.rms.lat <= 2.0 * CURVE_LAT_RMS_TARGET,
        "compensated lateral RMS {}",
        compensated.rms.lat
    );
    // Told, the loop is closer than untold; with the earlier defaults (the paper's
    // optimizer weights, no rate weight) the untold loop is lost.
    assert!(
        compensated.rms.lat < blind.rms.lat,
        "compensated {} vs uncompensated {}",
        compensated.rms.lat,
        blind.rms.lat
    );
    assert!(
        compensated.rms.lat * 10.0 < blind_earlier.rms.lat,
        "compensated {} vs uncompensated with the earlier defaults {}",
        compensated.rms.lat,
        blind_earlier.rms.lat
    );
}

/// Lag mismatch: the single-track plant's steering 30 % slower than the model's, as the
/// robustness envelope counts it (time constant × 1.3: `lambda_1` = 4.0 / 1.3 1/s). The
/// issue's bound on the ISO 3888-1 lane change is 10 cm (the defaults measure 0.086 m).
/// The paper's design (`design_lag_factor = [1, 1]`) oscillates at the steering limit
/// there, which this test also shows (more than ten times the bound).
const ISO_LAT_RMS_TARGET: f64 = 0.10;
/// The same with `lambda_1` = 0.7 × 4.0 1/s, a time constant 43 % longer (outside the
/// envelope's ±30 %): the defaults measure 0.104 m without a reset.
const ISO_SLOWER_LAT_RMS: f64 = 0.15;

#[test]
fn slower_steering_than_the_model_stays_stable_on_the_single_track_plant() {
    let mut sc = load("iso3888_1_60kmh.toml");
    sc.plant.steer_lag = sc.vehicle.steer_lag / 1.3;
    let m = run(&sc).metrics;
    assert_eq!(m.qp.failures, 0);
    assert_eq!(m.resets, 0);
    assert!(m.rms.lat <= ISO_LAT_RMS_TARGET, "lateral RMS {}", m.rms.lat);
    let mut slower = sc.clone();
    slower.plant.steer_lag = 0.7 * sc.vehicle.steer_lag;
    let s = run(&slower).metrics;
    assert_eq!(s.resets, 0);
    assert!(
        s.rms.lat <= ISO_SLOWER_LAT_RMS,
        "x1.43: lateral RMS {}",
        s.rms.lat
    );
    let mut paper = with_earlier_defaults(&sc);
    paper.feedback.design_lag_factor = [1.0, 1.0];
    let p = run(&paper).metrics;
    assert!(
        p.rms.lat > 10.0 * ISO_LAT_RMS_TARGET,
        "paper design {}",
        p.rms.lat
    );
}

/// The two QP backends solve the same strictly convex QPs (Proposition 1: a unique
/// optimum) to a relative KKT residual of 1e-9; through 150 replans and the loop's
/// gains the logs they produce agree to better than this.
const BACKEND_LOG_TOL: f64 = 1e-6;

#[test]
fn own_and_clarabel_backends_give_the_same_log() {
    use mptrack::qp::SolverKind;
    let sc = load("lane_change.toml");
    let own = run(&sc);
    let mut cl = sc.clone();
    cl.optimizer.solver = SolverKind::Clarabel;
    let clarabel = run(&cl);
    assert_eq!(own.log.len(), clarabel.log.len());
    let mut worst = 0.0f64;
    for (a, b) in own.log.iter().zip(&clarabel.log) {
        worst = worst
            .max((a.plant - b.plant).amax())
            .max((a.u_cmd - b.u_cmd).amax());
    }
    assert!(worst < BACKEND_LOG_TOL, "logs differ by {worst}");
}

/// The Riccati backend (the same active-set method on the structured factorisation)
/// through every replan of the closed-loop scenario files (the default path frame):
/// the same log as the dense one to [`BACKEND_LOG_TOL`], and no failed solve.
#[test]
fn own_and_riccati_backends_give_the_same_log() {
    use mptrack::qp::SolverKind;
    for file in [
        "lane_change.toml",
        "evasive_lane_change.toml",
        "double_lane_change.toml",
        "curve_r100.toml",
        "curve_lane_change_r300.toml",
        "slow_lead_lane_change.toml",
        "iso3888_1_60kmh.toml",
    ] {
        let sc = load(file);
        let own = run(&sc);
        let mut rc = sc.clone();
        rc.optimizer.solver = SolverKind::Riccati;
        let riccati = run(&rc);
        assert_eq!(riccati.metrics.qp.failures, 0, "{file}");
        assert_eq!(own.log.len(), riccati.log.len(), "{file}");
        let mut worst = 0.0f64;
        for (a, b) in own.log.iter().zip(&riccati.log) {
            worst = worst
                .max((a.plant - b.plant).amax())
                .max((a.u_cmd - b.u_cmd).amax());
        }
        assert!(worst < BACKEND_LOG_TOL, "{file}: logs differ by {worst}");
    }
}

/// Lateral offset of the plant from the target lane centre at the end of the curved lane
/// change: the tracking errors of the run are centimetres (its lateral maximum is bounded by
/// `LAT_MAX_TARGET`).
const CURVE_END_OFFSET_TOL: f64 = LAT_MAX_TARGET;

#[test]
fn lane_change_in_an_r300_curve_finds_the_gap_and_is_tracked() {
    use mptrack_sim::planner::Maneuver;
    use mptrack_sim::road::Road;
    let sc = load("curve_lane_change_r300.toml");
    let plan = sc.plan().unwrap().unwrap();
    let Maneuver::LaneChange {
        from: 0,
        to: 1,
        start,
        ..
    } = plan.maneuver
    else {
        panic!("expected a change to lane 1, got {}", plan.maneuver);
    };
    // The car passing on the left blocks an immediate change.
    assert!(start > 0.0, "{}", plan.maneuver);
    let res = run(&sc);
    let m = &res.metrics;
    assert_eq!(m.qp.failures, 0);
    assert!(
        m.rms.lat <= CURVE_LAT_RMS_TARGET,
        "lateral RMS {}",
        m.rms.lat
    );
    let safety = sc.safety(&res.log).unwrap();
    assert!(!safety.overlap, "{safety:?}");
    for (actor, d) in &safety.min_distance {
        assert!(*d >= sc.planner.safety_margin, "{actor} at {d} m");
    }
    // The run ends in the centre of lane 1, in the curve.
    let road = Road::new(sc.road.as_ref().unwrap()).unwrap();
    let last = res.log.last().unwrap().plant;
    let (s, y) = road.line.to_frenet(last[idx::S], last[idx::Y]);
    assert!(road.line.curvature_at(s) > 0.0, "left the curve at s = {s}");
    assert!(
        (y - road.lane_center(1)).abs() < CURVE_END_OFFSET_TOL,
        "y = {y}"
    );
}

// --- Robustness (docs/robustness.md) -------------------------------------------------

/// A mid-size car's steering rate \[rad/s\] (the plant's default is 0.6).
const SLOW_STEERING_RATE: f64 = 0.4;
/// `feedback.steer_rate_weight` of the told case (docs/robustness.md: 0.3 is not enough at
/// 0.4 rad/s, 0.5 to 2 hold).
const RATE_WEIGHT: f64 = 0.5;

/// Bound on the ISO 3888-1 lane change's lateral RMS with the steering rate limited to
/// 0.4 rad/s: measured 0.058 m untold with the defaults and 0.064 m told with `w = 0.5`
/// (docs/robustness.md), bounded here at 10 cm, the bound on the same manoeuvre
/// with a slower lag. Pure pursuit, the best baseline there, gives 0.378 m.
const ISO_RATE_LIMITED_LAT_RMS: f64 = 0.10;

/// The settings before docs/robustness.md section 7: the paper's `w = 0`, the design lag
/// factor 0.7, the heading reset at 0.1 rad, and the paper's optimizer
/// weights (`decouple_progress` stays as the scenario sets it: `false` on the single-track
/// plant).
fn with_earlier_defaults(sc: &Scenario) -> Scenario {
    let mut sc = sc.clone();
    sc.feedback.steer_rate_weight = 0.0;
    sc.feedback.design_lag_factor = [0.7, 1.0];
    sc.controller.reset_heading = 0.1;
    sc.optimizer.state_weight = [10.0, 10.0, 10.0, 0.0, 10.0, 0.0];
    sc.optimizer.difference_weights = vec![[1.0, 1.0]];
    sc
}

#[test]
fn a_told_steering_rate_limit_holds_the_iso_lane_change() {
    let mut sc = load("iso3888_1_60kmh.toml");
    sc.plant.max_steer_rate = SLOW_STEERING_RATE;
    // Untold, with the earlier defaults: the feedback asks for more rate than the steering
    // has, overshoots, and the resets chain (measured 6.1 m RMS, 34 resets).
    let untold = run(&with_earlier_defaults(&sc)).metrics;
    assert!(
        untold.rms.lat > 1.0,
        "untold: lateral RMS {}",
        untold.rms.lat
    );
    assert!(untold.resets > 10, "untold: {} resets", untold.resets);
    // Untold, with the defaults: the rate cost and the slower design lag hold it.
    let untold = run(&sc).metrics;
    assert_eq!(untold.resets, 0);
    assert!(
        untold.rms.lat <= ISO_RATE_LIMITED_LAT_RMS,
        "untold, defaults: lateral RMS {}",
        untold.rms.lat
    );
    // Told: the plan keeps the rate, the command stays in the rate band, the TVLQR pays
    // for the rate.
    sc.vehicle.max_steer_rate = SLOW_STEERING_RATE;
    sc.feedback.steer_rate_weight = RATE_WEIGHT;
    let told = run(&sc);
    let m = &told.metrics;
    assert_eq!(m.resets, 0);
    assert_eq!(m.qp.failures, 0);
    assert!(
        m.rms.lat <= ISO_RATE_LIMITED_LAT_RMS,
        "told: lateral RMS {}",
        m.rms.lat
    );
    // Every command is within max_steer_rate / lambda_1 of the estimated steering angle
    // it acts on (no dead time here), up to rounding.
    let band = SLOW_STEERING_RATE / sc.vehicle.steer_lag;
    for row in &told.log {
        let step = (row.u_cmd[idx::DELTA_IN] - row.est[idx::DELTA]).abs();
        assert!(step <= band * (1.0 + 1e-12), "t = {}: step {step}", row.t);
    }
}

/// Bound on the R = 100 m curve's lateral RMS on the kinematic plant with
/// `feedback.decouple_progress`: measured 0.0019 m (the lateral MPC baseline: 0.0029 m).
const CURVE_DECOUPLED_LAT_RMS: f64 = 0.004;

#[test]
fn the_progress_coupling_costs_a_steady_offset_in_curves() {
    let mut sc = load("curve_r100.toml");
    sc.plant.model = mptrack_sim::plant::PlantModel::Kinematic;
    // The exact design trades lateral offset for progress: about 10 cm inside the curve
    // while the car lags its nominal by about 0.1 m (measured 0.056 m RMS).
    let coupled = run(&sc).metrics;
    assert!(coupled.rms.lat > 0.03, "coupled: {}", coupled.rms.lat);
    sc.feedback.decouple_progress = true;
    let decoupled = run(&sc).metrics;
    assert!(
        decoupled.rms.lat <= CURVE_DECOUPLED_LAT_RMS,
        "decoupled: {}",
        decoupled.rms.lat
    );
    assert!(decoupled.rms.lat * 10.0 < coupled.rms.lat);
}

/// metrics.json's margins: sampled once a second (15 samples over the 15 s run); the
/// paper's weights leave the steering loop 36 ms of delay margin at 25 m/s on a straight
/// (`examples/margins`), and a steering-rate cost raises it (61 ms at `w = 1`).
#[test]
fn the_steering_loop_margins_are_reported_and_the_rate_cost_raises_them() {
    let sc = with_earlier_defaults(&load("evasive_lane_change.toml"));
    let paper = run(&sc).metrics.margins;
    assert_eq!(paper.samples, 15);
    assert_eq!(paper.without_crossover, 0);
    assert!(
        (0.02..0.06).contains(&paper.min_delay_margin),
        "{}",
        paper.min_delay_margin
    );
    assert!(paper.min_phase_margin_deg > 30.0 && paper.max_crossover > 10.0);
    let mut weighted = sc.clone();
    weighted.feedback.steer_rate_weight = 1.0;
    let w = run(&weighted).metrics.margins;
    assert!(
        w.min_delay_margin > 1.3 * paper.min_delay_margin,
        "{} vs {}",
        w.min_delay_margin,
        paper.min_delay_margin
    );
    assert!(w.max_crossover < paper.max_crossover);
    // The defaults (w = 0.3, design lag factor 0.4): measured 57 ms against 42 ms.
    let d = run(&load("evasive_lane_change.toml")).metrics.margins;
    assert!(
        d.min_delay_margin > 1.2 * paper.min_delay_margin,
        "defaults {} vs {}",
        d.min_delay_margin,
        paper.min_delay_margin
    );
}

/// 50 ms of dead time on both plant channels, untold, on the single-track plant: with the
/// earlier defaults the TVLQR's 36-51 ms delay margin is not enough and the R = 100 m curve
/// diverges (measured 3.6 m, 31 resets); the defaults hold it within the robustness
/// envelope's criterion, twice the nominal plant's lateral RMS, without a reset.
#[test]
fn the_defaults_hold_50_ms_of_untold_dead_time_on_tyres() {
    let sc = load("curve_r100.toml");
    assert_eq!(sc.plant.model, mptrack_sim::plant::PlantModel::SingleTrack);
    let nominal = run(&sc).metrics;
    let mut delayed = sc.clone();
    delayed.plant.steer_delay = 0.05;
    delayed.plant.accel_delay = 0.05;
    let earlier = run(&with_earlier_defaults(&delayed)).metrics;
    assert!(
        earlier.rms.lat > 1.0,
        "earlier defaults: {}",
        earlier.rms.lat
    );
    let m = run(&delayed).metrics;
    assert_eq!(m.resets, 0);
    assert!(
        m.rms.lat <= 2.0 * nominal.rms.lat,
        "delayed {} vs nominal {}",
        m.rms.lat,
        nominal.rms.lat
    );
}

/// Stanley on ISO 3888-1 (single-track plant): the kinematic law leaves the yaw mode
/// undamped at 60 km/h and diverges (measured 6.36 m RMS); Hoffmann et al.'s yaw-rate
/// damping (the default 0.4 s) holds it (measured 0.200 m; bound 0.3 m, below the
/// lateral MPC's 0.317 m).
#[test]
fn stanley_needs_its_yaw_damping_on_the_iso_lane_change() {
    let mut sc = load("iso3888_1_60kmh.toml");
    sc.controller.scheme = mptrack::control::Scheme::Stanley;
    let damped = run(&sc).metrics;
    assert!(damped.rms.lat <= 0.3, "damped: {}", damped.rms.lat);
    sc.baseline.stanley.yaw_damping = 0.0;
    let bare = run(&sc).metrics;
    assert!(bare.rms.lat > 1.0, "without damping: {}", bare.rms.lat);
}

/// The lateral RMS and peak jerk of each baseline on `sc`.
fn baselines(sc: &Scenario) -> Vec<(mptrack::control::Scheme, f64, f64)> {
    use mptrack::control::Scheme;
    [Scheme::PurePursuit, Scheme::Stanley, Scheme::LateralMpc]
        .into_iter()
        .map(|s| {
            let mut b = sc.clone();
            b.controller.scheme = s;
            let m = run(&b).metrics;
            (s, m.rms.lat, m.max_abs_jerk)
        })
        .collect()
}

/// docs/robustness.md, section 7: with the defaults (and `feedback.decouple_progress =
/// false`, the setting for a car on tyres, on the single-track plant), the full scheme
/// tracks closer than every baseline, at no higher peak jerk, on the evasive lane change on
/// the kinematic plant (measured 0.0013 m against the lateral MPC's 0.0015 m; jerk 4.4
/// against 9.5 m/s^3), and at least twice as close on ISO 3888-1 on tyres (0.050 m
/// against Stanley's 0.200 m). Before these defaults the full scheme lost the first by
/// 14x (0.021 m).
#[test]
fn the_full_scheme_is_ahead_of_every_baseline() {
    let mut evasive = load("evasive_lane_change.toml");
    evasive.plant.model = mptrack_sim::plant::PlantModel::Kinematic;
    let full = run(&evasive).metrics;
    assert_eq!(full.resets, 0);
    for (s, lat, jerk) in baselines(&evasive) {
        assert!(
            full.rms.lat <= lat,
            "evasive: full {} vs {s:?} {lat}",
            full.rms.lat
        );
        assert!(
            full.max_abs_jerk <= jerk,
            "evasive: jerk {} vs {s:?} {jerk}",
            full.max_abs_jerk
        );
    }
    let iso = load("iso3888_1_60kmh.toml");
    assert!(
        !iso.feedback.decouple_progress,
        "the file sets a car on tyres"
    );
    let full = run(&iso).metrics;
    assert_eq!(full.resets, 0);
    for (s, lat, _) in baselines(&iso) {
        assert!(
            2.0 * full.rms.lat <= lat,
            "ISO: full {} vs {s:?} {lat}",
            full.rms.lat
        );
    }
}

/// A told dead time off the command grid (150 ms = 7.5 feedback steps): the filter must be
/// driven by the input that acted over the step, half of which is the next command. When it
/// was driven by the command acting at the step's start, the lane change (kinematic plant)
/// told 150 ms gave 0.0027 m against 0.0016 and 0.0017 m at 140 and 160 ms; now 0.0017 m
/// (docs/robustness.md, section 8). The error grows smoothly with the delay (by ~6 % per
/// 20 ms here), so an off-grid delay may cost at most a quarter more than its grid
/// neighbours.
#[test]
fn a_told_dead_time_off_the_command_grid_costs_no_more_than_its_neighbours() {
    let told = |d: f64| {
        let mut sc = load("lane_change.toml");
        sc.plant.steer_delay = d;
        sc.plant.accel_delay = d;
        sc.vehicle.steer_delay = d;
        sc.vehicle.accel_delay = d;
        let m = run(&sc).metrics;
        assert_eq!(m.resets, 0, "told {d} s");
        m.rms.lat
    };
    let (before, off, after) = (told(0.14), told(0.15), told(0.16));
    assert!(
        off <= 1.25 * before.max(after),
        "told 150 ms {off} vs 140 ms {before} and 160 ms {after}"
    );
}

/// A steering 30 % slower than the model on ISO 3888-1 (kinematic plant): the scalar filter
/// trusts the model's lag and the TVLQR acts on a steering angle the car does not have
/// (measured 0.0175 m, 4.5x the nominal 0.0039 m); identifying the lag
/// (`filter.steer_lag_std = 0.5`) brings it to 0.0072 m (docs/robustness.md, section 8).
/// Bound: at most 0.6 of the scalar filter's.
#[test]
fn identifying_the_steering_lag_holds_a_slower_steering() {
    let mut sc = load("iso3888_1_60kmh.toml");
    sc.plant.model = mptrack_sim::plant::PlantModel::Kinematic;
    sc.feedback.decouple_progress = true;
    sc.plant.steer_lag = sc.vehicle.steer_lag / 1.3;
    let scalar = run(&sc).metrics;
    sc.filter.steer_lag_std = 0.5;
    let identified = run(&sc).metrics;
    assert_eq!(identified.resets, 0);
    assert!(
        identified.rms.lat <= 0.6 * scalar.rms.lat,
        "identified {} vs scalar {}",
        identified.rms.lat,
        scalar.rms.lat
    );
}
