//! Tests of the whole report on a synthetic lane change.

use std::path::Path;

use mptrack::model::{State, idx};
use mptrack_sim::road::{Actor, HostParams, RoadParams};
use mptrack_sim::safety::SafetyMetrics;
use mptrack_sim::sim::{ErrorStats, LqrStats, Metrics, QpStats, TimeStats};
use serde_json::Value;

use super::animation::{anim_data, script_json};
use super::*;
use crate::plot::{Figure, Panel, Series, figure_svg_string};

/// Feedback step of the synthetic run (s) (the paper's TVLQR rate, 50 Hz).
const DT_FB: f64 = 0.02;
/// Host speed of the synthetic run (m/s).
const V_HOST: f64 = 20.0;
/// Lane width of the synthetic road (m).
const LANE_W: f64 = 3.5;

/// A host at 20 m/s changing from lane 0 to lane 1 between t = 4 s and t = 8 s along a
/// quintic smoothstep in time, with heading from the path slope.
fn lane_change(t: f64) -> State {
    let (t_a, t_b) = (4.0, 8.0);
    let y0 = 0.5 * LANE_W;
    let u = ((t - t_a) / (t_b - t_a)).clamp(0.0, 1.0);
    let g = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
    let dg = if (0.0..=1.0).contains(&((t - t_a) / (t_b - t_a))) {
        30.0 * u * u * (1.0 - u) * (1.0 - u) / (t_b - t_a)
    } else {
        0.0
    };
    let y = y0 + LANE_W * g;
    let theta = (LANE_W * dg / V_HOST).atan();
    State::new(V_HOST * t, y, theta, 0.0, V_HOST, 0.0)
}

fn synthetic(duration: f64, summary: RunSummary) -> ReportInput {
    let steps = (duration / DT_FB).round() as usize;
    let t: Vec<f64> = (0..steps).map(|k| k as f64 * DT_FB).collect();
    let planned_t: Vec<f64> = (0..=((duration + 5.0) / 0.1) as usize)
        .map(|k| k as f64 * 0.1)
        .collect();
    let planned: Vec<State> = planned_t.iter().map(|&t| lane_change(t)).collect();
    // The plant a few centimetres beside the plan, the nominal half-way.
    let actual: Vec<State> = t
        .iter()
        .map(|&t| {
            let mut x = lane_change(t);
            x[idx::Y] += 0.05 * (0.7 * t).sin();
            x
        })
        .collect();
    let nominal: Vec<State> = t
        .iter()
        .map(|&t| {
            let mut x = lane_change(t);
            x[idx::Y] += 0.025 * (0.7 * t).sin();
            x
        })
        .collect();
    let road = RoadParams {
        lanes: 2,
        lane_width: LANE_W,
        speed_limit: 27.0,
        ..RoadParams::default()
    };
    let van = Actor::new("van", 185.0, 0.5 * LANE_W, 0.0).with_size(6.0, 2.2);
    let car = Actor::new("car<&>", 45.0, 1.5 * LANE_W, 21.0);
    let tv = TopView {
        road,
        actors: vec![van, car],
        host: HostParams::new([0.0, 0.5 * LANE_W, 0.0, V_HOST]),
        t,
        actual,
        nominal,
        planned_t,
        planned,
    };
    let tt: Vec<f64> = tv.t.clone();
    let lat: Vec<f64> = tv.actual.iter().map(|x| x[idx::Y]).collect();
    let s: Vec<f64> = tv.actual.iter().map(|x| x[idx::S]).collect();
    let fig1 = figure_svg_string(&Figure::new(vec![{
        let mut p = Panel::new("Tracking profile", "s [m]", "y [m]");
        p.series.push(Series::new("actual", s, lat.clone()));
        p
    }]))
    .expect("figure");
    let fig2 = figure_svg_string(&Figure::new(vec![{
        let mut p = Panel::new("Lateral position", "t [s]", "y [m]");
        p.series.push(Series::new("actual", tt, lat));
        p
    }]))
    .expect("figure");
    ReportInput {
        title: "evasive lane change <test>".into(),
        origin: "scenarios/evasive.toml".into(),
        scenario_toml: "name = \"evasive\"\n# y < 7 m\n[optimizer]\ndt = 0.1\n\
                        [feedback]\ndt = 0.02\n"
            .into(),
        summary,
        plan_summary: vec![
            ("maneuver".into(), "lane change 0 → 1".into()),
            ("min clearance to van".into(), "1.23 m".into()),
        ],
        figures: vec![
            (fig1, "Tracking profile in s-y".into()),
            (fig2, "Lateral position over time".into()),
        ],
        top_view: Some(tv),
    }
}

fn full_summary() -> RunSummary {
    let errors = |lon, lat, heading, speed| ErrorStats {
        lon,
        lat,
        heading,
        speed,
    };
    RunSummary {
        metrics: Metrics {
            faults: Default::default(),
            rms: errors(0.0123, 0.0456, 0.00321, 0.0789),
            max: errors(0.0612, 0.1234, 0.0111, 0.2468),
            rms_to_nominal: errors(0.0042, 0.0171, 0.00123, 0.0333),
            max_to_nominal: errors(0.0213, 0.0537, 0.00456, 0.1357),
            qp: QpStats {
                solves: 150,
                failures: 0,
                iterations_max: 37,
                solve_time_us: TimeStats {
                    mean: 812.5,
                    p50: 790.0,
                    p99: 1502.0,
                    max: 2210.0,
                },
            },
            lqr: LqrStats {
                updates: 150,
                time_us: TimeStats {
                    mean: 95.25,
                    p50: 90.0,
                    p99: 180.0,
                    max: 240.0,
                },
            },
            margins: mptrack_sim::sim::MarginStats {
                samples: 15,
                without_crossover: 0,
                min_delay_margin: 0.0423,
                min_phase_margin_deg: 49.7,
                max_crossover: 20.5,
            },
            max_abs_lateral_accel: 1.987,
            max_abs_jerk: 3.456,
            max_abs_steer_rate: 0.0789,
            input_limit_violations: 0,
            resets: 1,
            realtime_factor: 42.5,
        },
        safety: Some(SafetyMetrics {
            min_distance: [("van".to_owned(), 1.372), ("car<&>".to_owned(), 9.876)].into(),
            min_time_headway: Some(1.543),
            min_time_headway_settled: None,
            overlap: true,
        }),
        outcome: mptrack_sim::summary::RunOutcome::of(&Metrics::default(), Some((0.01, 0.02))),
        goal: None,
    }
}

#[test]
fn report_is_self_contained_and_complete() {
    let html = render_report(&synthetic(15.0, full_summary())).expect("render");
    // One document.
    assert!(html.starts_with("<!DOCTYPE html>"));
    assert_eq!(html.matches("<html").count(), 1);
    assert_eq!(html.matches("</html>").count(), 1);
    assert!(html.trim_end().ends_with("</html>"));
    // Nothing fetched from anywhere.
    assert!(!html.contains("src=\"http"));
    assert!(!html.contains("href=\"http"));
    assert!(!html.contains("<link"));
    assert!(!html.contains("http://"), "no URL at all, not even xmlns");
    assert!(!html.contains("https://"));
    assert!(!html.contains("@import"));
    assert!(!html.contains("url(http"));
    // Actor names (escaped), title escaped.
    assert!(html.contains("van"));
    assert!(html.contains("car&lt;&amp;&gt;"));
    assert!(!html.contains("car<&>"), "raw actor name must not appear");
    assert!(html.contains("evasive lane change &lt;test&gt;"));
    // Metric values as the tables print them (four significant digits).
    for v in [
        "0.01230", "0.04560", "0.003210", "0.07890", "0.1234", "0.2468", "812.5", "1502", "95.25",
        "1.987", "3.456", "42.50", "1.372", "9.876", "1.543", "0.05370", "0.1357",
    ] {
        assert!(html.contains(&format!(">{v}<")), "metric value {v} missing");
    }
    assert!(html.contains(">150<") && html.contains(">37<"));
    assert!(html.contains("no leader"), "null headway");
    assert!(
        html.contains("class=\"num bad\">YES"),
        "overlap highlighted"
    );
    assert!(
        html.contains("class=\"num warn\">1<"),
        "a reset is highlighted"
    );
    assert!(html.contains("<code>max_to_nominal.lat</code>"));
    assert!(html.contains("<code>rms_to_nominal.speed</code>"));
    // Plan summary escaped.
    assert!(html.contains("lane change 0 → 1"));
    // TOML escaped inside <pre>, in a <details>.
    assert!(html.contains("# y &lt; 7 m"));
    assert!(!html.contains("# y < 7 m"));
    assert!(html.contains("<details>"));
    // SVGs: the two figures, the static top view, the animation.
    assert_eq!(html.matches("<svg").count(), 4);
    assert_eq!(html.matches("</svg>").count(), 4);
    assert!(html.contains("Tracking profile in s-y"));
    assert!(html.contains("id=\"mpt-anim\""));
    assert!(html.contains("mpt-anim-actor-1"));
    // The script, with its data, and nothing that closes it early.
    assert_eq!(html.matches("<script>").count(), 1);
    assert_eq!(html.matches("</script>").count(), 1);
    let script = &html[html.find("<script>").unwrap()..html.find("</script>").unwrap()];
    assert!(script.contains("const MPT_ANIM = {"));
    assert!(script.contains("car\\u003c\\u0026\\u003e"));
    assert!(script.contains("requestAnimationFrame"));
    // The s tick labels are the player's to hide at the window's edges (issue 20: a cut
    // "-30 m" read "0 m"): every one carries the class the script selects.
    let ticks = html.matches("<text class=\"mpt-anim-tick\"").count();
    assert!(ticks >= 10, "{ticks} tick labels");
    assert!(script.contains("querySelectorAll(\"text.mpt-anim-tick\")"));
    assert!(script.contains("\"visibility\""));
}

#[test]
fn report_animation_data_is_10_hz_and_json() {
    let input = synthetic(15.0, full_summary());
    let data = anim_data(input.top_view.as_ref().unwrap());
    let t = data["t"].as_array().unwrap();
    // 0, 0.1, ..., 14.9 and the last sample 14.98.
    assert_eq!(t.len(), 151);
    assert_eq!(t[1].as_f64(), Some(0.1));
    assert_eq!(t[150].as_f64(), Some(14.98));
    let back: Value = serde_json::from_str(&script_json(&data)).expect("valid JSON");
    assert_eq!(back, data);
}

#[test]
fn report_non_finite_metrics_and_missing_safety_render_as_na() {
    let mut summary = full_summary();
    let m = &mut summary.metrics;
    let nan = f64::NAN;
    let errors = ErrorStats {
        lon: nan,
        lat: nan,
        heading: f64::INFINITY,
        speed: nan,
    };
    (m.rms, m.max, m.rms_to_nominal, m.max_to_nominal) = (errors, errors, errors, errors);
    let times = TimeStats {
        mean: nan,
        p50: nan,
        p99: nan,
        max: nan,
    };
    (m.qp.solve_time_us, m.lqr.time_us) = (times, times);
    m.max_abs_lateral_accel = nan;
    m.max_abs_jerk = nan;
    m.max_abs_steer_rate = f64::NEG_INFINITY;
    m.realtime_factor = nan;
    summary.safety = None;
    let html = render_report(&synthetic(6.0, summary)).expect("render");
    // 8 tracking errors, 4 vehicle values, 8 times, 8 errors against the nominal; with no
    // safety metrics on a road: 2 distances, 2 headways and the overlap.
    assert_eq!(html.matches(">n/a<").count(), 8 + 4 + 8 + 8 + 5);
    assert_eq!(html.matches("class=\"num na\">n/a<").count(), 33);
    // The counts are plain numbers.
    assert!(html.contains(">150<") && html.contains(">37<"));
}

#[test]
fn report_without_road_or_figures() {
    let mut input = synthetic(3.0, full_summary());
    input.top_view = None;
    input.figures.clear();
    let html = render_report(&input).expect("render");
    assert!(html.contains("no road"));
    assert!(!html.contains("<script"));
    assert!(html.contains("No figures."));
}

#[test]
fn report_rejects_inconsistent_input() {
    let mut input = synthetic(3.0, full_summary());
    input.top_view.as_mut().unwrap().actual.pop();
    assert!(render_report(&input).is_err());
    let mut input = synthetic(3.0, full_summary());
    input.figures[0].0 = "<p>not svg</p>".into();
    assert!(render_report(&input).is_err());
}

/// Writes the 15 s synthetic report to `/tmp/report_test.html` for looking at it in a
/// browser (`cargo test -p mptrack-cli report_sample -- --ignored`).
#[test]
#[ignore = "writes /tmp/report_test.html for a visual check"]
fn report_sample_for_viewing() {
    let mut summary = full_summary();
    summary.safety.as_mut().expect("safety").min_distance =
        [("van".to_owned(), 1.372), ("sedan".to_owned(), 9.876)].into();
    let mut input = synthetic(15.0, summary);
    input.title = "evasive lane change (synthetic)".into();
    input.top_view.as_mut().unwrap().actors[1].name = "sedan".into();
    write_report(Path::new("/tmp/report_test.html"), &input).expect("write");
}

#[test]
fn report_writes_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("report.html");
    write_report(&path, &synthetic(3.0, full_summary())).expect("write");
    let text = std::fs::read_to_string(&path).expect("read");
    assert!(text.contains("</html>"));
}

/// The synthetic run on a left curve of R = 300 m: every state mapped from the road frame
/// to the world; an actor with a given trajectory added.
fn synthetic_curved() -> ReportInput {
    use mptrack_sim::road::RoadSegment;
    let mut input = synthetic(15.0, full_summary());
    let tv = input.top_view.as_mut().unwrap();
    tv.road.segments = vec![
        RoadSegment::line(20.0),
        RoadSegment::arc(500.0, 1.0 / 300.0),
    ];
    let line = tv.road.reference_line();
    let to_world = |x: &State| {
        let (px, py, th) = line.pose_to_world(x[idx::S], x[idx::Y], x[idx::THETA]);
        let mut w = *x;
        w[idx::S] = px;
        w[idx::Y] = py;
        w[idx::THETA] = th;
        w
    };
    tv.actual = tv.actual.iter().map(to_world).collect();
    tv.nominal = tv.nominal.iter().map(to_world).collect();
    tv.planned = tv.planned.iter().map(to_world).collect();
    tv.actors.push(Actor::with_trajectory(
        "walker",
        vec![[0.0, 60.0, 20.0, -1.5, 1.0], [15.0, 61.0, 5.0, -1.5, 1.0]],
    ));
    input
}

/// Straightening maps the world back to the road frame through the Frenet projection,
/// exact to ~1e-9 m on O(300) m coordinates.
const STRAIGHTEN_TOL: f64 = 1e-7;

#[test]
fn report_draws_a_curved_road_in_the_world_and_straightened() {
    let input = synthetic_curved();
    let html = render_report(&input).expect("report");
    assert!(html.contains("aria-label=\"world top view\""));
    assert!(html.contains("aria-label=\"top view\""));
    assert!(html.contains("The road is curved"));
    // 300 m of road over about 1000 px: the world overview enlarges the vehicles and says
    // so (issue 20: they were specks); the straightened view stays to true scale.
    assert!(
        html.contains("× their size to be seen"),
        "no enlargement note"
    );
    assert!(html.contains("given trajectory of 2 rows"));
    // The straightened scene is the synthetic straight one again.
    let tv = input.top_view.as_ref().unwrap();
    let st = super::scene::straightened(tv);
    let straight = synthetic(15.0, full_summary());
    let orig = straight.top_view.as_ref().unwrap();
    assert!(st.road.is_default_geometry());
    for (a, b) in st.actual.iter().zip(&orig.actual) {
        for i in [idx::S, idx::Y, idx::THETA] {
            assert!(
                (a[i] - b[i]).abs() < STRAIGHTEN_TOL,
                "{i}: {} vs {}",
                a[i],
                b[i]
            );
        }
    }
    // The moving car becomes a road-frame trajectory; the parked van stays as it is.
    assert!(st.actors[0].trajectory.is_empty());
    assert!(!st.actors[1].trajectory.is_empty());
    // The animation data carries the trajectory actors' own samples.
    let data = anim_data(&st);
    let n = data["t"].as_array().unwrap().len();
    assert_eq!(data["actors"][1]["cx"].as_array().unwrap().len(), n);
}
