//! Bounded work: every size cap accepts its edge and names the field just beyond it.

use mptrack::control::ControllerConfig;
use mptrack::estimate::{self, FilterParams};
use mptrack::lqr::{self, LqrSettings, Tvlqr};
use mptrack::model::{KinematicParams, State};
use mptrack::optimizer::{self, OptimizerSettings};
use mptrack::reference::{self, Reference, Segment};
use mptrack_sim::plant::{self, NoiseParams, PlantParams};
use mptrack_sim::road::{self, Actor, HostParams, RoadParams};
use mptrack_sim::scenario::Scenario;
use mptrack_sim::sim::{self, ClosedLoop, SimulationSettings};

/// `f(edge)` is accepted and `f(beyond)` is rejected naming `field`.
fn edge<E: std::fmt::Display>(field: &str, ok: Result<(), E>, bad: Result<(), E>) {
    if let Err(e) = ok {
        panic!("{field}: the edge was rejected: {e}");
    }
    match bad {
        Ok(()) => panic!("{field}: beyond the edge was accepted"),
        Err(e) => assert!(e.to_string().contains(field), "{field}: {e}"),
    }
}

/// Just beyond a cap: one part in a thousand.
const BEYOND: f64 = 1.001;

#[test]
fn model_lag_step_cap() {
    // lambda optimizer.dt <= MAX_LAG_STEP: at the edge the optimizer is built, beyond it
    // the error names the lag.
    let build = |steer: f64, accel: f64| {
        let s = OptimizerSettings::default();
        let p = KinematicParams {
            steer_lag: steer,
            accel_lag: accel,
            ..KinematicParams::default()
        };
        optimizer::TrajectoryOptimizer::new(s, p).map(|_| ())
    };
    let dt = OptimizerSettings::default().dt;
    let edge_lag = optimizer::MAX_LAG_STEP / dt;
    edge(
        "vehicle.steer_lag",
        build(edge_lag, 2.5),
        build(edge_lag * BEYOND, 2.5),
    );
    edge(
        "vehicle.accel_lag",
        build(4.0, edge_lag),
        build(4.0, edge_lag * BEYOND),
    );
}

#[test]
fn optimizer_caps() {
    let with = |f: &dyn Fn(&mut OptimizerSettings)| {
        let mut s = OptimizerSettings::default();
        f(&mut s);
        s.validate()
    };
    edge(
        "optimizer.horizon",
        with(&|s| s.horizon = optimizer::MAX_HORIZON),
        with(&|s| s.horizon = optimizer::MAX_HORIZON + 1),
    );
    edge(
        "optimizer.dt",
        with(&|s| s.dt = optimizer::MIN_DT),
        with(&|s| s.dt = optimizer::MIN_DT / BEYOND),
    );
    edge(
        "optimizer.dt",
        with(&|s| s.dt = optimizer::MAX_DT),
        with(&|s| s.dt = optimizer::MAX_DT * BEYOND),
    );
    let lim = optimizer::MAX_ACCEL_LIMIT;
    edge(
        "optimizer.accel_input_limits[0]",
        with(&|s| s.accel_input_limits = [-lim, 2.5]),
        with(&|s| s.accel_input_limits = [-lim * BEYOND, 2.5]),
    );
    let lim = optimizer::MAX_STEER_LIMIT;
    edge(
        "optimizer.steer_input_limits[1]",
        with(&|s| s.steer_input_limits = [-0.1, lim]),
        with(&|s| s.steer_input_limits = [-0.1, lim * BEYOND]),
    );
}

#[test]
fn feedback_and_filter_caps() {
    let fb = |dt: f64| {
        LqrSettings {
            dt,
            ..Default::default()
        }
        .validate()
    };
    edge("feedback.dt", fb(lqr::MIN_DT), fb(lqr::MIN_DT / BEYOND));
    let tv =
        |n: usize| Tvlqr::new(&LqrSettings::default(), KinematicParams::default(), n).map(|_| ());
    edge(
        "feedback.horizon",
        tv(lqr::MAX_HORIZON),
        tv(lqr::MAX_HORIZON + 1),
    );
    let filt = |v: f64| {
        FilterParams {
            delta_measurement_std: v,
            ..Default::default()
        }
        .validate()
    };
    edge(
        "filter.delta_measurement_std",
        filt(estimate::MAX_STD),
        filt(estimate::MAX_STD * BEYOND),
    );
    edge(
        "filter.delta_measurement_std",
        filt(estimate::MIN_MEASUREMENT_STD),
        filt(estimate::MIN_MEASUREMENT_STD / BEYOND),
    );
}

#[test]
fn plant_and_simulation_caps() {
    let noise = |v: f64| {
        NoiseParams {
            alpha_std: v,
            ..Default::default()
        }
        .validate()
    };
    edge(
        "plant.noise.alpha_std",
        noise(plant::MAX_NOISE_STD),
        noise(plant::MAX_NOISE_STD * BEYOND),
    );
    let idt = |v: f64| {
        PlantParams {
            integration_dt: v,
            ..Default::default()
        }
        .validate()
    };
    edge(
        "plant.integration_dt",
        idt(plant::MIN_INTEGRATION_DT),
        idt(plant::MIN_INTEGRATION_DT / BEYOND),
    );
    let dur = |d: f64| {
        SimulationSettings {
            duration: d,
            ..Default::default()
        }
        .validate()
    };
    edge(
        "simulation.duration",
        dur(sim::MAX_DURATION),
        dur(sim::MAX_DURATION * BEYOND),
    );
    let v0 = |v: f64| {
        SimulationSettings {
            initial_state: Some([0.0, 0.0, 0.0, 0.0, v, 0.0]),
            ..Default::default()
        }
        .validate()
    };
    let vmax = sim::INITIAL_STATE_LIMITS[4];
    edge("simulation.initial_state[4]", v0(vmax), v0(vmax * BEYOND));
}

#[test]
fn run_steps_are_capped_before_anything_is_allocated() {
    // MAX_DURATION at a feedback step that gives more than MAX_STEPS steps.
    let mut sc = Scenario::closed_loop_defaults();
    sc.simulation.duration = sim::MAX_DURATION;
    sc.feedback.dt = 0.005;
    assert!(sim::MAX_DURATION / 0.005 > sim::MAX_STEPS as f64);
    let seg = Segment {
        duration: 10.0,
        speed: 20.0,
        steer: 0.0,
    };
    let r = Reference::from_segments([0.0; 3], &[seg], 0.1, 2.8).unwrap();
    match ClosedLoop::new(&sc.closed_loop_settings(), &r) {
        Ok(_) => panic!("{} steps accepted", sim::MAX_DURATION / 0.005),
        Err(e) => assert!(e.to_string().contains("simulation.duration"), "{e}"),
    }
    // The controller's own bundle rejects what the loop would.
    let config = ControllerConfig {
        optimizer: OptimizerSettings {
            horizon: optimizer::MAX_HORIZON + 1,
            ..Default::default()
        },
        ..Default::default()
    };
    assert_eq!(config.validate().unwrap_err().field, "optimizer.horizon");
}

#[test]
fn scene_caps() {
    let lanes = |n: usize| {
        RoadParams {
            lanes: n,
            ..Default::default()
        }
        .validate()
    };
    edge(
        "road.lanes",
        lanes(road::MAX_LANES),
        lanes(road::MAX_LANES + 1),
    );
    let actors = |n: usize| {
        let list: Vec<Actor> = (0..n)
            .map(|i| Actor::new(format!("a{i}"), 10.0 * i as f64, 1.75, 20.0))
            .collect();
        road::validate_actors(&list)
    };
    edge(
        "actors",
        actors(road::MAX_ACTORS),
        actors(road::MAX_ACTORS + 1),
    );
    let at = |s: f64| Actor::new("a", s, 1.75, 20.0).validate(0);
    edge(
        "actors[0].s",
        at(road::MAX_POSITION),
        at(road::MAX_POSITION * BEYOND),
    );
    let sized = |l: f64| {
        Actor::new("a", 0.0, 1.75, 20.0)
            .with_size(l, 2.0)
            .validate(0)
    };
    edge(
        "actors[0].length",
        sized(road::MAX_SIZE),
        sized(road::MAX_SIZE * BEYOND),
    );
    let fast = |v: f64| Actor::new("a", 0.0, 1.75, v).validate(0);
    edge(
        "actors[0].speed",
        fast(road::MAX_SPEED),
        fast(road::MAX_SPEED * BEYOND),
    );
    let host = |v: f64| HostParams::new([0.0, 1.75, 0.0, v]).validate();
    edge(
        "host.state[3]",
        host(road::MAX_SPEED),
        host(road::MAX_SPEED * BEYOND),
    );
}

#[test]
fn reference_rows_are_capped() {
    let n = reference::MAX_ROWS + 1;
    let t: Vec<f64> = (0..n).map(|k| k as f64).collect();
    let e = Reference::new(t, vec![State::zeros(); n]).unwrap_err();
    assert!(e.to_string().contains("at most"), "{e}");
}

#[test]
fn road_geometry_and_trajectory_caps() {
    use mptrack_sim::reference_line::{self, ReferenceLine, RoadSegment};
    // A polyline of MAX_POINTS points along a gentle wave, and one point more.
    let wave = |n: usize| -> Vec<(f64, f64)> {
        (0..n)
            .map(|i| (i as f64, 0.5 * (i as f64 * 0.01).sin()))
            .collect()
    };
    edge(
        "road.points",
        ReferenceLine::from_points(&wave(reference_line::MAX_POINTS)).map(|_| ()),
        ReferenceLine::from_points(&wave(reference_line::MAX_POINTS + 1)).map(|_| ()),
    );
    let segments = |n: usize| {
        RoadParams {
            segments: vec![RoadSegment::line(1.0); n],
            ..Default::default()
        }
        .validate()
    };
    edge(
        "road.segments",
        segments(reference_line::MAX_SEGMENTS),
        segments(reference_line::MAX_SEGMENTS + 1),
    );
    let curvature = |k: f64| {
        RoadParams {
            lanes: 1,
            lane_width: 1.0,
            segments: vec![RoadSegment::arc(1.0, k)],
            ..Default::default()
        }
        .validate()
    };
    edge(
        "road.segments[0].curvature",
        curvature(reference_line::MAX_CURVATURE),
        curvature(reference_line::MAX_CURVATURE * BEYOND),
    );
    let rows = |n: usize| {
        let traj: Vec<[f64; 5]> = (0..n).map(|i| [i as f64, 0.0, 1.75, 0.0, 0.0]).collect();
        Actor::with_trajectory("a", traj).validate(0)
    };
    edge(
        "actors[0].trajectory",
        rows(road::MAX_TRAJECTORY_SAMPLES),
        rows(road::MAX_TRAJECTORY_SAMPLES + 1),
    );
}

/// `n` with a space between thousands (`20 000`), as docs/reliability.md writes counts.
fn spaced(n: usize) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(c);
    }
    out
}

/// docs/reliability.md's caps table and the README's horizon state the code's constants:
/// each row that names a constant also gives its value (issue 20: the README said
/// `1..=2000` for a cap of 200).
#[test]
fn the_caps_table_states_the_code_constants() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let doc = std::fs::read_to_string(root.join("docs/reliability.md")).unwrap();
    let caps: Vec<(&str, String)> = vec![
        (
            "`optimizer::MAX_HORIZON`",
            format!("1..={} steps", optimizer::MAX_HORIZON),
        ),
        (
            "`optimizer::MIN_DT`",
            format!("[{:e}, {}] s", optimizer::MIN_DT, optimizer::MAX_DT),
        ),
        ("`lqr::MIN_DT`", format!(">= {:e} s", lqr::MIN_DT)),
        (
            "`lqr::MAX_HORIZON`",
            format!("1..={} steps", spaced(lqr::MAX_HORIZON)),
        ),
        ("`estimate::MAX_STD`", format!("<= {}", estimate::MAX_STD)),
        (
            "`plant::MAX_NOISE_STD`",
            format!("<= {}", plant::MAX_NOISE_STD),
        ),
        (
            "`sim::MAX_DURATION`",
            format!("(0, {}] s", sim::MAX_DURATION),
        ),
        (
            "`sim::MAX_STEPS`",
            format!("{} feedback steps", spaced(sim::MAX_STEPS)),
        ),
        ("`road::MAX_LANES`", format!("1..={}", road::MAX_LANES)),
        (
            "`road::MAX_ACTORS`",
            format!("at most {}", road::MAX_ACTORS),
        ),
        ("`plant::MAX_MASS`", format!("<= {:e} kg", plant::MAX_MASS)),
        (
            "`plant::MAX_CG_HEIGHT`",
            format!("<= {} m", plant::MAX_CG_HEIGHT),
        ),
        ("`plant::MAX_LAG`", format!("<= {} 1/s", plant::MAX_LAG)),
        (
            "`plant::MAX_DRAG_PER_MASS`",
            format!("<= {} 1/m", plant::MAX_DRAG_PER_MASS),
        ),
        (
            "`optimizer::MAX_LAG_STEP`",
            format!("<= {}", optimizer::MAX_LAG_STEP),
        ),
        (
            "`reference::MAX_SEGMENT_SPEED`",
            format!("<= {} m/s", reference::MAX_SEGMENT_SPEED),
        ),
        (
            "`reference::MAX_ROWS`",
            format!("at most {}", spaced(reference::MAX_ROWS)),
        ),
        (
            "`reference::MAX_EXTENSION_ROWS`",
            format!("at most {}", spaced(reference::MAX_EXTENSION_ROWS)),
        ),
        (
            "`model::MAX_WHEELBASE`",
            format!("<= {} m", mptrack::model::MAX_WHEELBASE),
        ),
        (
            "`road::MAX_HEADING`",
            format!("<= {} rad", road::MAX_HEADING),
        ),
    ];
    for (constant, value) in &caps {
        let row = doc
            .lines()
            .find(|l| l.starts_with('|') && l.contains(constant))
            .unwrap_or_else(|| panic!("no row of docs/reliability.md names {constant}"));
        assert!(
            row.contains(value.as_str()),
            "{constant}: `{value}` not in {row}"
        );
    }
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let horizon = readme
        .lines()
        .find(|l| l.starts_with("horizon ="))
        .expect("the README's example has a horizon");
    assert!(
        horizon.contains(&format!("(1..={})", optimizer::MAX_HORIZON)),
        "{horizon}"
    );
}
