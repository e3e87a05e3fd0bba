//! `report.html`: a self-contained report of a closed-loop run.
//!
//! One HTML file that needs nothing else: inline CSS, inline SVG and a small inline script
//! (no network, no external fonts, no images). It has these sections:
//!
//! 1. a header: title, origin and a paragraph on the scheme;
//! 2. the key results from `metrics.json` (a missing key shows as `n/a`) and the plan summary;
//! 3. a static top view of the road to true scale, cut into strips stacked top to bottom,
//!    with the host's and the actors' footprints at a few times and the planned, nominal
//!    and actual rear-axle paths;
//! 4. an animated top view (play/pause, time slider) whose camera follows the host through
//!    a window of [`ANIM_WINDOW_M`] to true scale;
//! 5. the static figures given by the caller, inline;
//! 6. the scenario's TOML text.
//!
//! # Coordinates
//! The road frame of `mptrack_sim::road`: `s` along the road, `y` to the left, right road edge at
//! `y = 0`, metres and radians. SVG `y` points down, so the static view maps `(s, y)` to
//! pixels with [`StripMap`] and the animation draws in metres with `y` negated.
//!
//! # Escaping
//! Every piece of text from the caller (title, origin, names, captions, TOML, plan summary,
//! metric strings) is HTML-escaped. The figure SVG strings are markup written by
//! `plot::figure_svg_string` and are embedded as they are (they are trusted, not escaped),
//! apart from dropping an XML prologue and the `xmlns` attribute that inline SVG does not
//! need. The data embedded in the script is JSON with `<`, `>` and `&` written as `\u` escapes
//! so that no string can close the `<script>` element.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, bail};
use mptrack::model::{State, idx};
use mptrack_sim::road::{
    Actor, Footprint, HostParams, RoadParams, actor_footprint, host_footprint,
};
use serde_json::{Value, json};

/// What the report shows.
pub struct ReportInput {
    /// Title (the scenario's name).
    pub title: String,
    /// Where the scenario came from (file path or built-in name).
    pub origin: String,
    /// The scenario as TOML text (all parameters, defaults filled in).
    pub scenario_toml: String,
    /// `metrics.json` content (tracking errors, QP and TVLQR statistics, safety).
    pub metrics: serde_json::Value,
    /// Free-form key/value lines about the plan (maneuver, cost, planner clearances).
    pub plan_summary: Vec<(String, String)>,
    /// Figures as `(svg, caption)` pairs (tracking profile, inputs, errors).
    pub figures: Vec<(String, String)>,
    /// Data for the top view, when the scenario has a road.
    pub top_view: Option<TopView>,
}

/// The road scene over the run.
pub struct TopView {
    /// Road.
    pub road: RoadParams,
    /// Actors (their footprints at time t come from `mptrack_sim::road::actor_footprint`).
    pub actors: Vec<Actor>,
    /// Host size and initial pose.
    pub host: HostParams,
    /// Times of the feedback log (s).
    pub t: Vec<f64>,
    /// Actual plant states at those times.
    pub actual: Vec<State>,
    /// Nominal states at those times.
    pub nominal: Vec<State>,
    /// The planner's reference: times (s) and states.
    pub planned_t: Vec<f64>,
    /// The planner's reference states.
    pub planned: Vec<State>,
}

/// Width of the camera window of the animated top view (m).
pub const ANIM_WINDOW_M: f64 = 80.0;
/// Sampling interval of the animation data (s) (10 Hz; the player interpolates between).
pub const ANIM_DT: f64 = 0.1;
/// Target length of one strip of the static top view (m); the run is cut into strips of
/// about this length so that the view stays at true scale on a page.
pub const STRIP_TARGET_M: f64 = 120.0;
/// Most intervals between footprint snapshots in the static top view (so at most 7
/// snapshots: t = 0, 3, ..., 15 s on a 15 s run).
pub const MAX_SNAPSHOT_INTERVALS: f64 = 6.0;

/// Width of the static top view's drawing, px (its viewBox; the page scales it).
const VIEW_W_PX: f64 = 1100.0;
/// Left margin of the static top view for the y tick labels, px.
const VIEW_LEFT_PX: f64 = 64.0;
/// Right margin of the static top view, px.
const VIEW_RIGHT_PX: f64 = 14.0;
/// Height of the legend row above the strips, px.
const LEGEND_H_PX: f64 = 30.0;
/// Height of one row of time labels above a strip, px.
const LABEL_ROW_PX: f64 = 15.0;
/// Space below a strip's road for the s tick labels, px.
const TICKS_H_PX: f64 = 20.0;
/// Gap between two strips, px.
const STRIP_GAP_PX: f64 = 14.0;
/// Verge drawn beside the road on each side (m).
const VERGE_M: f64 = 1.0;
/// Tolerance of the path simplification in the static top view, px: a quarter pixel is
/// below what a screen shows.
const SIMPLIFY_PX: f64 = 0.25;
/// Lateral window of the animation beyond the left road edge (m).
const ANIM_VERGE_LEFT_M: f64 = 1.2;
/// ... and beyond the right road edge, room for the s tick labels (m).
const ANIM_VERGE_RIGHT_M: f64 = 2.2;
/// Where the host sits in the animation window, as a fraction of its width from the left
/// (a little behind the middle, so more of the road ahead is visible).
const ANIM_HOST_AT: f64 = 0.4;

/// How a vehicle is drawn: fill, outline, and the text colour of its labels (on white
/// in the static view, on the fill in the animation).
#[derive(Clone, Copy)]
struct Paint {
    fill: &'static str,
    stroke: &'static str,
    /// Labels on white (a dark shade of the fill, readable).
    text: &'static str,
    /// Text drawn on the fill.
    on_fill: &'static str,
}

/// The host: the grey sedan of the paper's screenshots.
const HOST_PAINT: Paint = Paint {
    fill: "#a6a6a6",
    stroke: "#2b2b2b",
    text: "#333333",
    on_fill: "#111111",
};
/// Actors in order: the blue van and the yellow sedan of the screenshots, then others.
const ACTOR_PAINTS: [Paint; 6] = [
    Paint {
        fill: "#2f6fd0",
        stroke: "#123f85",
        text: "#123f85",
        on_fill: "#ffffff",
    },
    Paint {
        fill: "#f2c200",
        stroke: "#8a6d00",
        text: "#7a6000",
        on_fill: "#222222",
    },
    Paint {
        fill: "#2ca02c",
        stroke: "#196119",
        text: "#196119",
        on_fill: "#ffffff",
    },
    Paint {
        fill: "#9467bd",
        stroke: "#5a3a7d",
        text: "#5a3a7d",
        on_fill: "#ffffff",
    },
    Paint {
        fill: "#e377c2",
        stroke: "#8f3f77",
        text: "#8f3f77",
        on_fill: "#222222",
    },
    Paint {
        fill: "#17becf",
        stroke: "#0d6d77",
        text: "#0d6d77",
        on_fill: "#222222",
    },
];
/// The three paths: (name, colour, SVG dash pattern in px; empty for solid).
const PATH_PLANNED: (&str, &str, &str) = ("planned (planner reference)", "#111111", "7 5");
const PATH_NOMINAL: (&str, &str, &str) = ("nominal (trajectory optimization)", "#1b9e77", "2 3");
const PATH_ACTUAL: (&str, &str, &str) = ("actual (plant)", "#d62728", "");

fn actor_paint(i: usize) -> Paint {
    ACTOR_PAINTS[i % ACTOR_PAINTS.len()]
}

/// Renders the report and writes it to `path`.
pub fn write_report(path: &Path, input: &ReportInput) -> anyhow::Result<()> {
    let html = render_report(input)?;
    std::fs::write(path, html).with_context(|| format!("writing {}", path.display()))
}

/// The report as one self-contained HTML document.
///
/// `Err` on inconsistent input: top-view vectors of different lengths, non-finite or
/// decreasing times, a road without lanes, a figure that is not SVG.
pub fn render_report(input: &ReportInput) -> anyhow::Result<String> {
    if let Some(tv) = &input.top_view {
        validate_top_view(tv)?;
    }
    let mut h = String::with_capacity(64 * 1024);
    h.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    h.push_str("<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n");
    writeln!(h, "<title>{} — mptrack report</title>", esc(&input.title))?;
    writeln!(h, "<style>{CSS}</style>\n</head>\n<body>\n<main>")?;
    header(&mut h, input)?;
    h.push_str("<h2 id=\"results\">Key results</h2>\n");
    results(&mut h, &input.metrics, input.top_view.as_ref())?;
    plan_summary(&mut h, &input.plan_summary)?;
    match &input.top_view {
        Some(tv) if !tv.t.is_empty() => {
            h.push_str("<h2 id=\"top-view\">Top view</h2>\n");
            scene_table(&mut h, tv)?;
            static_top_view(&mut h, tv)?;
            h.push_str("<h2 id=\"animation\">Animated top view</h2>\n");
            animation(&mut h, tv)?;
        }
        Some(_) => h.push_str(
            "<h2 id=\"top-view\">Top view</h2>\n<p class=\"note\">The run has no samples.</p>\n",
        ),
        None => h.push_str(
            "<h2 id=\"top-view\">Top view</h2>\n\
             <p class=\"note\">The scenario has no road: no top view.</p>\n",
        ),
    }
    figures(&mut h, &input.figures)?;
    h.push_str("<h2 id=\"scenario\">Scenario</h2>\n<details>\n<summary>Scenario parameters (TOML, defaults filled in)</summary>\n<pre>");
    h.push_str(&esc(&input.scenario_toml));
    h.push_str("</pre>\n</details>\n");
    writeln!(
        h,
        "<footer>Written by mptrack {}. Units: SI and radians.</footer>\n</main>\n</body>\n</html>",
        esc(env!("CARGO_PKG_VERSION"))
    )?;
    Ok(h)
}

const CSS: &str = "\
body{margin:0;background:#fafafa;color:#1a1a1a;font:15px/1.45 system-ui,-apple-system,'Segoe UI',Roboto,'DejaVu Sans',Arial,sans-serif}
main{max-width:1120px;margin:0 auto;padding:18px 22px 40px;background:#fff}
h1{font-size:26px;margin:4px 0 2px}h2{font-size:20px;margin:30px 0 10px;padding-bottom:3px;border-bottom:1px solid #ddd}
h3{font-size:16px;margin:14px 0 6px}
.origin{color:#555;margin:0 0 10px}.origin code{background:#f1f1f1;padding:1px 4px;border-radius:3px}
nav{font-size:14px;margin:8px 0}nav a{margin-right:14px;color:#1f5fbf}
p.lead{max-width:95ch}.note{color:#555;font-size:14px}
.grid{display:grid;grid-template-columns:repeat(auto-fit,minmax(430px,1fr));gap:8px 26px;align-items:start}
table{border-collapse:collapse;font-size:14px;margin:4px 0 8px;width:100%}
th,td{border-bottom:1px solid #e3e3e3;padding:3px 8px;text-align:left;vertical-align:top}
th{background:#f3f5f8;font-weight:600}th.num{text-align:right}td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
td.unit{color:#555;white-space:nowrap}caption{text-align:left;font-weight:600;padding:2px 0 4px}
td.bad{background:#fbdada;color:#a40000;font-weight:700}td.warn{background:#fff1c7}
td.na{color:#888}
figure{margin:14px 0 22px}figure svg{display:block;max-width:100%;height:auto}
figcaption{font-size:14px;color:#333;margin-top:6px;max-width:110ch}
.controls{display:flex;flex-wrap:wrap;gap:10px;align-items:center;margin:8px 0;font-size:14px}
.controls input[type=range]{flex:1;min-width:240px}
.controls button{min-width:76px;padding:4px 10px;font:inherit}
#mpt-anim-readout{font-variant-numeric:tabular-nums;white-space:nowrap}
#mpt-anim-time{font-variant-numeric:tabular-nums;min-width:86px;font-weight:600}
details{margin:6px 0}summary{cursor:pointer;font-weight:600}
pre{background:#f6f6f6;border:1px solid #e2e2e2;padding:10px;overflow:auto;font-size:13px;line-height:1.35}
footer{margin-top:34px;font-size:13px;color:#666}
";

// ---------------------------------------------------------------------------------------
// Header
// ---------------------------------------------------------------------------------------

fn header(h: &mut String, input: &ReportInput) -> anyhow::Result<()> {
    writeln!(h, "<h1>{}</h1>", esc(&input.title))?;
    writeln!(
        h,
        "<p class=\"origin\">Scenario: <code>{}</code></p>",
        esc(&input.origin)
    )?;
    let rates = Rates::from_toml(&input.scenario_toml);
    writeln!(
        h,
        "<p class=\"lead\">Closed-loop run of the feedback-feedforward scheme of Liu, Paden and \
         Ozguner, <i>Model Predictive Trajectory Optimization and Tracking for On-Road \
         Autonomous Vehicles</i>. Every {opt} s ({opt_hz} Hz) a trajectory optimization, a \
         quadratic program over the kinematic model linearized along the reference (eq. 3) \
         and condensed over its horizon, turns the motion planner's reference into a \
         nominal trajectory and feedforward inputs (steering and acceleration commands) that \
         respect the vehicle's lags and input limits. Every {fb} s ({fb_hz} Hz) a \
         time-varying LQR with integral action, computed about that nominal trajectory, adds \
         a feedback correction from the filtered measured state. The loop is closed on a \
         nonlinear vehicle model with powertrain saturation, aerodynamic drag and noise on \
         the steering and acceleration measurements (Sec. IV.B){scheme}.</p>",
        opt = fmt_plain(rates.optimizer_dt),
        opt_hz = fmt_plain(1.0 / rates.optimizer_dt),
        fb = fmt_plain(rates.feedback_dt),
        fb_hz = fmt_plain(1.0 / rates.feedback_dt),
        scheme = match rates.scheme.as_deref() {
            None | Some("full") => String::new(),
            Some(s) => format!(
                ". <b>This run uses the scheme <code>{}</code>, not the full one</b>",
                esc(s)
            ),
        },
    )?;
    h.push_str(
        "<nav><a href=\"#results\">Key results</a><a href=\"#top-view\">Top view</a>\
         <a href=\"#animation\">Animation</a><a href=\"#figures\">Figures</a>\
         <a href=\"#scenario\">Scenario</a></nav>\n",
    );
    Ok(())
}

/// The two rates of the scheme, read from the scenario text; the paper's values when the
/// text does not have them.
struct Rates {
    /// `optimizer.dt` (s) (the paper: 0.1).
    optimizer_dt: f64,
    /// `feedback.dt` (s) (the paper: 0.02).
    feedback_dt: f64,
    /// `controller.scheme`, when given.
    scheme: Option<String>,
}

impl Rates {
    fn from_toml(text: &str) -> Self {
        let table: Option<toml::Table> = text.parse().ok();
        let get = |section: &str, key: &str| -> Option<toml::Value> {
            table.as_ref()?.get(section)?.get(key).cloned()
        };
        let dt = |section: &str, default: f64| {
            get(section, "dt")
                .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
                .filter(|v| v.is_finite() && *v > 0.0)
                .unwrap_or(default)
        };
        Self {
            optimizer_dt: dt("optimizer", 0.1),
            feedback_dt: dt("feedback", 0.02),
            scheme: get("controller", "scheme").and_then(|v| v.as_str().map(str::to_owned)),
        }
    }
}

// ---------------------------------------------------------------------------------------
// Key results
// ---------------------------------------------------------------------------------------

/// Top-level keys of `metrics.json` that the results tables show; any other key is listed
/// under "Other metrics".
const KNOWN_METRICS: [&str; 11] = [
    "rms",
    "max",
    "qp",
    "lqr",
    "max_abs_lateral_accel",
    "max_abs_jerk",
    "max_abs_steer_rate",
    "input_limit_violations",
    "resets",
    "realtime_factor",
    "safety",
];

/// A table cell for a metric: its text and a CSS class.
struct Cell {
    text: String,
    class: &'static str,
}

impl Cell {
    fn of(v: Option<&Value>) -> Self {
        match v {
            None | Some(Value::Null) => Cell {
                text: "n/a".into(),
                class: "num na",
            },
            Some(v) => Cell {
                text: esc(&fmt_value(v)),
                class: "num",
            },
        }
    }

    /// A count that should be zero: highlighted when it is not.
    fn count_warn(v: Option<&Value>) -> Self {
        let mut c = Self::of(v);
        if v.and_then(Value::as_f64).is_some_and(|x| x > 0.0) {
            c.class = "num warn";
        }
        c
    }

    fn td(&self) -> String {
        format!("<td class=\"{}\">{}</td>", self.class, self.text)
    }
}

fn lookup<'a>(v: &'a Value, path: &[&str]) -> Option<&'a Value> {
    path.iter().try_fold(v, |v, k| v.get(k))
}

fn results(h: &mut String, m: &Value, top_view: Option<&TopView>) -> anyhow::Result<()> {
    h.push_str("<div class=\"grid\">\n");
    // Tracking errors.
    h.push_str(
        "<table><caption>Tracking errors of the plant against the planner reference \
         (path frame)</caption>\n<tr><th>error</th><th>unit</th><th class=\"num\">RMS</th><th class=\"num\">max |·|</th></tr>\n",
    );
    for (key, name, unit) in [
        ("lon", "longitudinal", "m"),
        ("lat", "lateral", "m"),
        ("heading", "heading", "rad"),
        ("speed", "speed", "m/s"),
    ] {
        writeln!(
            h,
            "<tr><td>{name}</td><td class=\"unit\">{unit}</td>{}{}</tr>",
            Cell::of(lookup(m, &["rms", key])).td(),
            Cell::of(lookup(m, &["max", key])).td()
        )?;
    }
    h.push_str("</table>\n");

    // Vehicle and inputs.
    h.push_str(
        "<table><caption>Vehicle and inputs</caption>\n\
         <tr><th>quantity</th><th>unit</th><th class=\"num\">value</th></tr>\n",
    );
    let rows: [(&str, &str, &str, bool); 6] = [
        (
            "max_abs_lateral_accel",
            "max |lateral acceleration|",
            "m/s²",
            false,
        ),
        ("max_abs_jerk", "max |jerk|", "m/s³", false),
        ("max_abs_steer_rate", "max |steering rate|", "rad/s", false),
        (
            "input_limit_violations",
            "feedback steps with the command clipped to the input limits",
            "steps",
            true,
        ),
        (
            "resets",
            "optimizer resets to the measured state",
            "–",
            true,
        ),
        (
            "realtime_factor",
            "real-time factor (simulated / wall time)",
            "×",
            false,
        ),
    ];
    for (key, name, unit, warn) in rows {
        let v = m.get(key);
        let cell = if warn {
            Cell::count_warn(v)
        } else {
            Cell::of(v)
        };
        writeln!(
            h,
            "<tr><td>{name}</td><td class=\"unit\">{unit}</td>{}</tr>",
            cell.td()
        )?;
    }
    h.push_str("</table>\n");

    // Optimizer and TVLQR.
    h.push_str(
        "<table><caption>Trajectory optimization (QP) and TVLQR</caption>\n\
         <tr><th>quantity</th><th>unit</th><th class=\"num\">value</th></tr>\n",
    );
    for (path, name, unit, warn) in [
        (&["qp", "solves"][..], "QP solves", "–", false),
        (
            &["qp", "failures"][..],
            "QP failures (status not Solved)",
            "–",
            true,
        ),
        (
            &["qp", "iterations_max"][..],
            "QP iterations, max",
            "–",
            false,
        ),
        (&["lqr", "updates"][..], "TVLQR backward passes", "–", false),
    ] {
        let v = lookup(m, path);
        let cell = if warn {
            Cell::count_warn(v)
        } else {
            Cell::of(v)
        };
        writeln!(
            h,
            "<tr><td>{name}</td><td class=\"unit\">{unit}</td>{}</tr>",
            cell.td()
        )?;
    }
    h.push_str("</table>\n");
    h.push_str(
        "<table><caption>Computation times (this machine)</caption>\n\
         <tr><th>step</th><th>unit</th><th class=\"num\">mean</th><th class=\"num\">p50</th>\
         <th class=\"num\">p99</th><th class=\"num\">max</th></tr>\n",
    );
    for (path, name) in [
        (&["qp", "solve_time_us"][..], "QP build + solve"),
        (&["lqr", "time_us"][..], "TVLQR backward pass"),
    ] {
        write!(h, "<tr><td>{name}</td><td class=\"unit\">µs</td>")?;
        for stat in ["mean", "p50", "p99", "max"] {
            let mut p = path.to_vec();
            p.push(stat);
            h.push_str(&Cell::of(lookup(m, &p)).td());
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n");

    // Safety: whenever the metrics have it or the scenario has a road.
    let safety = m.get("safety");
    if safety.is_some() || top_view.is_some() {
        safety_table(h, safety, top_view)?;
    }
    h.push_str("</div>\n");

    // Anything else the metrics carry.
    let mut other = Vec::new();
    if let Some(obj) = m.as_object() {
        for (k, v) in obj {
            if !KNOWN_METRICS.contains(&k.as_str()) {
                flatten(k, v, &mut other);
            }
        }
    }
    if !m.is_object() {
        h.push_str(
            "<p class=\"note\">The metrics are not a JSON object: every value is n/a.</p>\n",
        );
    }
    if !other.is_empty() {
        h.push_str(
            "<table><caption>Other metrics</caption>\n<tr><th>key</th><th class=\"num\">value</th></tr>\n",
        );
        for (k, v) in other {
            writeln!(
                h,
                "<tr><td><code>{}</code></td>{}</tr>",
                esc(&k),
                Cell::of(Some(v)).td()
            )?;
        }
        h.push_str("</table>\n");
    }
    Ok(())
}

fn safety_table(
    h: &mut String,
    safety: Option<&Value>,
    top_view: Option<&TopView>,
) -> anyhow::Result<()> {
    h.push_str(
        "<table><caption>Safety (distances footprint to footprint)</caption>\n<tr><th>quantity</th><th>unit</th><th class=\"num\">value</th></tr>\n",
    );
    let null = Value::Null;
    let s = safety.unwrap_or(&null);
    // Minimum distances: the actors in scenario order first, then any other name.
    let dist = s.get("min_distance").and_then(Value::as_object);
    let mut names: Vec<String> = top_view
        .map(|tv| tv.actors.iter().map(|a| a.name.clone()).collect())
        .unwrap_or_default();
    if let Some(d) = dist {
        for k in d.keys() {
            if !names.contains(k) {
                names.push(k.clone());
            }
        }
    }
    if names.is_empty() {
        writeln!(
            h,
            "<tr><td>min distance to the actors</td><td class=\"unit\">m</td>{}</tr>",
            Cell::of(None).td()
        )?;
    }
    for name in &names {
        writeln!(
            h,
            "<tr><td>min distance to <b>{}</b></td><td class=\"unit\">m</td>{}</tr>",
            esc(name),
            Cell::of(dist.and_then(|d| d.get(name))).td()
        )?;
    }
    for (key, name) in [
        ("min_time_headway", "min time headway to the leader"),
        (
            "min_time_headway_settled",
            "min time headway while within one lane",
        ),
    ] {
        // `null` means no actor ever led the host.
        let cell = match s.get(key) {
            Some(Value::Null) => Cell {
                text: "no leader".into(),
                class: "num",
            },
            v => Cell::of(v),
        };
        writeln!(
            h,
            "<tr><td>{name}</td><td class=\"unit\">s</td>{}</tr>",
            cell.td()
        )?;
    }
    let overlap = match s.get("overlap") {
        Some(Value::Bool(true)) => Cell {
            text: "YES: overlap".into(),
            class: "num bad",
        },
        Some(Value::Bool(false)) => Cell {
            text: "no".into(),
            class: "num",
        },
        v => Cell::of(v),
    };
    writeln!(
        h,
        "<tr><td>overlap with an actor</td><td class=\"unit\">–</td>{}</tr>",
        overlap.td()
    )?;
    h.push_str("</table>\n");
    Ok(())
}

/// `(dotted key, scalar)` for every scalar inside `v`.
fn flatten<'a>(prefix: &str, v: &'a Value, out: &mut Vec<(String, &'a Value)>) {
    match v {
        Value::Object(o) => {
            for (k, x) in o {
                flatten(&format!("{prefix}.{k}"), x, out);
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                flatten(&format!("{prefix}[{i}]"), x, out);
            }
        }
        _ => out.push((prefix.to_owned(), v)),
    }
}

fn plan_summary(h: &mut String, rows: &[(String, String)]) -> anyhow::Result<()> {
    h.push_str("<h3>Plan</h3>\n");
    if rows.is_empty() {
        h.push_str("<p class=\"note\">No plan summary.</p>\n");
        return Ok(());
    }
    h.push_str("<table class=\"plan\">\n");
    for (k, v) in rows {
        writeln!(h, "<tr><th>{}</th><td>{}</td></tr>", esc(k), esc(v))?;
    }
    h.push_str("</table>\n");
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Top view: shared pieces
// ---------------------------------------------------------------------------------------

fn validate_top_view(tv: &TopView) -> anyhow::Result<()> {
    if tv.road.lanes == 0 || !(tv.road.lane_width.is_finite() && tv.road.lane_width > 0.0) {
        bail!(
            "top view: the road needs at least one lane of positive width (lanes = {}, lane_width = {})",
            tv.road.lanes,
            tv.road.lane_width
        );
    }
    if tv.actual.len() != tv.t.len() {
        bail!(
            "top view: {} times but {} actual states",
            tv.t.len(),
            tv.actual.len()
        );
    }
    if !tv.nominal.is_empty() && tv.nominal.len() != tv.t.len() {
        bail!(
            "top view: {} times but {} nominal states",
            tv.t.len(),
            tv.nominal.len()
        );
    }
    if tv.planned.len() != tv.planned_t.len() {
        bail!(
            "top view: {} planned times but {} planned states",
            tv.planned_t.len(),
            tv.planned.len()
        );
    }
    for (name, t) in [("t", &tv.t), ("planned_t", &tv.planned_t)] {
        if t.iter().any(|x| !x.is_finite()) || t.windows(2).any(|w| w[1] < w[0]) {
            bail!("top view: {name} must be finite and non-decreasing");
        }
    }
    Ok(())
}

/// `x(t)` by linear interpolation in `(ts, xs)`, held constant outside (`ts` sorted,
/// non-empty).
fn state_at(ts: &[f64], xs: &[State], t: f64) -> State {
    let k = ts.partition_point(|&x| x <= t);
    if k == 0 {
        return xs[0];
    }
    if k == ts.len() {
        return xs[ts.len() - 1];
    }
    let (t0, t1) = (ts[k - 1], ts[k]);
    let f = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
    xs[k - 1] + (xs[k] - xs[k - 1]) * f
}

/// Times of the footprint snapshots in `[t_first, t_last]`: multiples of a round step with
/// at most [`MAX_SNAPSHOT_INTERVALS`] intervals. A multiple within `tol` after `t_last`
/// (the log stops one feedback step short of the duration) is clamped to `t_last`.
fn snapshot_times(t_first: f64, t_last: f64, tol: f64) -> Vec<f64> {
    const STEPS: [f64; 13] = [
        0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 15.0, 20.0, 30.0, 60.0, 120.0, 300.0, 600.0,
    ];
    let span = t_last - t_first;
    if span <= 0.0 {
        return vec![t_first];
    }
    let step = STEPS
        .iter()
        .copied()
        .find(|s| span / s <= MAX_SNAPSHOT_INTERVALS + 1e-9)
        .unwrap_or(span / MAX_SNAPSHOT_INTERVALS);
    let mut out = Vec::new();
    let mut k = (t_first / step - 1e-9).ceil();
    loop {
        let t = k * step;
        if t > t_last + tol {
            break;
        }
        // `+ 0.0` turns a `-0.0` (from `ceil` of a tiny negative) into `0.0`.
        out.push(t.clamp(t_first, t_last) + 0.0);
        k += 1.0;
    }
    if out.is_empty() {
        out.push(t_first);
    }
    out
}

/// Whether an actor never moves (its footprint is drawn once).
fn is_parked(a: &Actor) -> bool {
    a.speed.abs() < 1e-9
}

/// A time label: `"3 s"`, `"7.5 s"` (rounded to 0.1 s).
fn time_label(t: f64) -> String {
    format!("{} s", fmt_fixed(t, 1))
}

fn scene_table(h: &mut String, tv: &TopView) -> anyhow::Result<()> {
    let road = &tv.road;
    writeln!(
        h,
        "<p>Road: {} lane{} of {} m (lane 0 is the rightmost; the right edge is at y = 0), \
         speed limit {} m/s. Host: {} m × {} m, starting at s = {} m, y = {} m, v = {} m/s.</p>",
        road.lanes,
        if road.lanes == 1 { "" } else { "s" },
        fmt_plain(road.lane_width),
        fmt_plain(road.speed_limit),
        fmt_plain(tv.host.length),
        fmt_plain(tv.host.width),
        fmt_plain(tv.host.state[0]),
        fmt_plain(tv.host.state[1]),
        fmt_plain(tv.host.state[3]),
    )?;
    if tv.actors.is_empty() {
        h.push_str("<p class=\"note\">No actors.</p>\n");
        return Ok(());
    }
    h.push_str(
        "<table><caption>Actors (constant speed along a constant heading)</caption>\n\
         <tr><th>name</th><th>length × width [m]</th><th>s(0) [m]</th><th>y(0) [m]</th>\
         <th>lane</th><th>heading [rad]</th><th>speed [m/s]</th></tr>\n",
    );
    for (i, a) in tv.actors.iter().enumerate() {
        let lane = road
            .lane_of(a.y)
            .map_or_else(|| "off road".to_owned(), |l| l.to_string());
        writeln!(
            h,
            "<tr><td><span style=\"color:{}\">■</span> {}</td><td class=\"num\">{} × {}</td>\
             <td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td>\
             <td class=\"num\">{}</td><td class=\"num\">{}</td></tr>",
            actor_paint(i).fill,
            esc(&a.name),
            fmt_plain(a.length),
            fmt_plain(a.width),
            fmt_plain(a.s),
            fmt_plain(a.y),
            lane,
            fmt_plain(a.heading),
            if is_parked(a) {
                "0 (parked)".to_owned()
            } else {
                fmt_plain(a.speed)
            },
        )?;
    }
    h.push_str("</table>\n");
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Static top view
// ---------------------------------------------------------------------------------------

/// Pixel mapping of one strip of the static top view: true scale, `ppm` px per metre on
/// both axes.
#[derive(Clone, Copy)]
struct StripMap {
    /// First `s` of the strip (m).
    s0: f64,
    /// Last `s` of the strip (m).
    s1: f64,
    /// Scale (px/m).
    ppm: f64,
    /// Pixel row of the top of the drawn band (`y = road width + VERGE_M`).
    top: f64,
    /// Top of the drawn band (m).
    y_top: f64,
}

impl StripMap {
    fn x(&self, s: f64) -> f64 {
        VIEW_LEFT_PX + (s - self.s0) * self.ppm
    }
    fn y(&self, y: f64) -> f64 {
        self.top + (self.y_top - y) * self.ppm
    }
    fn contains(&self, s: f64) -> bool {
        s >= self.s0 && s <= self.s1
    }
}

/// A round tick step (m) giving at most about `max_ticks` ticks over `len` metres.
fn tick_step(len: f64, max_ticks: f64) -> f64 {
    [
        1.0, 2.0, 5.0, 10.0, 20.0, 25.0, 50.0, 100.0, 200.0, 500.0, 1000.0,
    ]
    .into_iter()
    .find(|s| len / s <= max_ticks)
    .unwrap_or(len / max_ticks)
}

fn polygon(fp: &Footprint, map: impl Fn(f64, f64) -> (f64, f64)) -> String {
    let mut p = String::new();
    for (i, (s, y)) in fp.corners().into_iter().enumerate() {
        let (x, yy) = map(s, y);
        if i > 0 {
            p.push(' ');
        }
        let _ = write!(p, "{},{}", fmt_fixed(x, 1), fmt_fixed(yy, 1));
    }
    p
}

/// Polylines (point lists) of the rear-axle positions of `xs` that fall in the strip (plus
/// the neighbours just outside, so the lines reach the strip's edges), simplified by
/// [`simplify`] to within [`SIMPLIFY_PX`].
fn strip_polylines(xs: &[State], m: &StripMap) -> Vec<String> {
    let inside = |i: usize| m.contains(xs[i][idx::S]);
    let needed =
        |i: usize| inside(i) || (i > 0 && inside(i - 1)) || (i + 1 < xs.len() && inside(i + 1));
    let mut lines = Vec::new();
    let mut i = 0;
    while i < xs.len() {
        if !needed(i) {
            i += 1;
            continue;
        }
        let mut run = Vec::new();
        while i < xs.len() && needed(i) {
            run.push((m.x(xs[i][idx::S]), m.y(xs[i][idx::Y])));
            i += 1;
        }
        let mut pts = String::new();
        for (k, p) in simplify(&run, SIMPLIFY_PX).into_iter().enumerate() {
            if k > 0 {
                pts.push(' ');
            }
            let _ = write!(pts, "{},{}", fmt_fixed(p.0, 1), fmt_fixed(p.1, 1));
        }
        lines.push(pts);
    }
    lines
}

/// The Ramer-Douglas-Peucker simplification of a polyline: the fewest of its points such
/// that every dropped point lies within `tol` of the simplified line (same unit as the
/// points). Keeps the first and last point.
fn simplify(p: &[(f64, f64)], tol: f64) -> Vec<(f64, f64)> {
    if p.len() <= 2 {
        return p.to_vec();
    }
    let mut keep = vec![false; p.len()];
    keep[0] = true;
    keep[p.len() - 1] = true;
    let mut stack = vec![(0, p.len() - 1)];
    while let Some((a, b)) = stack.pop() {
        let (ax, ay) = p[a];
        let (dx, dy) = (p[b].0 - ax, p[b].1 - ay);
        let len = dx.hypot(dy);
        let mut worst = (0.0, a);
        for (k, q) in p.iter().enumerate().take(b).skip(a + 1) {
            // Distance to the chord a-b (to the point a when the chord is degenerate).
            let d = if len > 0.0 {
                ((q.0 - ax) * dy - (q.1 - ay) * dx).abs() / len
            } else {
                (q.0 - ax).hypot(q.1 - ay)
            };
            if d > worst.0 {
                worst = (d, k);
            }
        }
        if worst.0 > tol {
            keep[worst.1] = true;
            stack.push((a, worst.1));
            stack.push((worst.1, b));
        }
    }
    p.iter()
        .zip(keep)
        .filter(|(_, k)| *k)
        .map(|(q, _)| *q)
        .collect()
}

/// The planned states inside the run's time span (the plan may reach further).
fn planned_in_run(tv: &TopView) -> Vec<State> {
    let (t0, t1) = (tv.t[0], tv.t[tv.t.len() - 1]);
    tv.planned_t
        .iter()
        .zip(&tv.planned)
        .filter(|(t, _)| **t >= t0 - 1e-9 && **t <= t1 + 1e-9)
        .map(|(_, x)| *x)
        .collect()
}

fn static_top_view(h: &mut String, tv: &TopView) -> anyhow::Result<()> {
    let road = &tv.road;
    let rw = road.width();
    let n = tv.t.len();
    let (t_first, t_last) = (tv.t[0], tv.t[n - 1]);
    let tol = if n > 1 {
        (tv.t[n - 1] - tv.t[n - 2]) * 1.5
    } else {
        0.0
    };
    let snaps = snapshot_times(t_first, t_last, tol);
    let planned = planned_in_run(tv);

    // Longitudinal range: every host footprint of the run, the actors at the snapshots and
    // the three paths.
    let mut s_lo = f64::INFINITY;
    let mut s_hi = f64::NEG_INFINITY;
    let mut take = |s: f64| {
        if s.is_finite() {
            s_lo = s_lo.min(s);
            s_hi = s_hi.max(s);
        }
    };
    for x in tv.actual.iter().chain(&tv.nominal).chain(&planned) {
        for (s, _) in host_footprint(&tv.host, x).corners() {
            take(s);
        }
    }
    for a in &tv.actors {
        for &t in &snaps {
            for (s, _) in actor_footprint(a, t).corners() {
                take(s);
            }
        }
    }
    if !(s_lo.is_finite() && s_hi.is_finite()) {
        bail!("top view: no finite positions to draw");
    }
    let s_lo = ((s_lo - 2.0) / 10.0).floor() * 10.0;
    let s_hi = s_hi + 2.0;
    let strips = ((s_hi - s_lo) / STRIP_TARGET_M).ceil().max(1.0);
    let strip_len = (((s_hi - s_lo) / strips) / 10.0).ceil() * 10.0;
    let strips = strips as usize;
    let plot_w = VIEW_W_PX - VIEW_LEFT_PX - VIEW_RIGHT_PX;
    let ppm = plot_w / strip_len;
    let band_m = rw + 2.0 * VERGE_M;
    let band_px = band_m * ppm;
    // Label rows above each strip: the host, then every actor.
    let label_rows = 1 + tv.actors.len();
    let labels_px = label_rows as f64 * LABEL_ROW_PX + 4.0;
    let strip_h = labels_px + band_px + TICKS_H_PX + STRIP_GAP_PX;
    // The last strip's gap holds the axis title `s [m]`.
    let total_h = LEGEND_H_PX + strips as f64 * strip_h + 8.0;

    h.push_str("<figure>\n");
    writeln!(
        h,
        "<svg viewBox=\"0 0 {} {}\" width=\"{}\" role=\"img\" aria-label=\"top view\" \
         font-family=\"system-ui,'DejaVu Sans',Arial,sans-serif\" font-size=\"12\">",
        fmt_fixed(VIEW_W_PX, 0),
        fmt_fixed(total_h, 0),
        fmt_fixed(VIEW_W_PX, 0)
    )?;
    legend(h, tv)?;

    let step = tick_step(strip_len, 14.0);
    let fade = |k: usize| {
        if snaps.len() > 1 {
            0.3 + 0.7 * k as f64 / (snaps.len() - 1) as f64
        } else {
            1.0
        }
    };
    for k in 0..strips {
        let top_k = LEGEND_H_PX + k as f64 * strip_h;
        let m = StripMap {
            s0: s_lo + k as f64 * strip_len,
            s1: s_lo + (k + 1) as f64 * strip_len,
            ppm,
            top: top_k + labels_px,
            y_top: rw + VERGE_M,
        };
        let (x0, x1) = (m.x(m.s0), m.x(m.s1));
        let clip = format!("mpt-tv-clip-{k}");
        writeln!(
            h,
            "<clipPath id=\"{clip}\"><rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\"/></clipPath>",
            fmt_fixed(x0, 1),
            fmt_fixed(m.top, 1),
            fmt_fixed(plot_w, 1),
            fmt_fixed(band_px, 1)
        )?;
        // Verge and road surface.
        writeln!(
            h,
            "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"#eef2e8\"/>\
             <rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"#e4e4e4\"/>",
            fmt_fixed(x0, 1),
            fmt_fixed(m.top, 1),
            fmt_fixed(plot_w, 1),
            fmt_fixed(band_px, 1),
            fmt_fixed(x0, 1),
            fmt_fixed(m.y(rw), 1),
            fmt_fixed(plot_w, 1),
            fmt_fixed(rw * ppm, 1)
        )?;
        // Lane centres (faint), lane boundaries (dashed), road edges (solid).
        for i in 0..road.lanes {
            let y = m.y(road.lane_center(i));
            writeln!(
                h,
                "<line x1=\"{}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"#c4c4c4\" \
                 stroke-width=\"1\" stroke-dasharray=\"1 4\"/>",
                fmt_fixed(x0, 1),
                fmt_fixed(x1, 1),
                y = fmt_fixed(y, 1)
            )?;
        }
        for i in 1..road.lanes {
            let y = m.y(i as f64 * road.lane_width);
            // Dashes 3 m long every 12 m, as painted.
            writeln!(
                h,
                "<line x1=\"{}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"#555\" \
                 stroke-width=\"1.5\" stroke-dasharray=\"{} {}\"/>",
                fmt_fixed(x0, 1),
                fmt_fixed(x1, 1),
                fmt_fixed(3.0 * ppm, 1),
                fmt_fixed(9.0 * ppm, 1),
                y = fmt_fixed(y, 1)
            )?;
        }
        for y in [0.0, rw] {
            writeln!(
                h,
                "<line x1=\"{}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"#222\" stroke-width=\"2\"/>",
                fmt_fixed(x0, 1),
                fmt_fixed(x1, 1),
                y = fmt_fixed(m.y(y), 1)
            )?;
        }

        // Footprints, clipped to the strip: actors, then the host on top.
        writeln!(h, "<g clip-path=\"url(#{clip})\" stroke-width=\"1.2\">")?;
        let to_px = |s: f64, y: f64| (m.x(s), m.y(y));
        for (i, a) in tv.actors.iter().enumerate() {
            let Paint { fill, stroke, .. } = actor_paint(i);
            let times: &[f64] = if is_parked(a) { &snaps[..1] } else { &snaps };
            for (j, &t) in times.iter().enumerate() {
                let op = if is_parked(a) { 1.0 } else { fade(j) };
                writeln!(
                    h,
                    "<polygon points=\"{}\" fill=\"{fill}\" fill-opacity=\"{}\" stroke=\"{stroke}\" \
                     stroke-opacity=\"{}\"/>",
                    polygon(&actor_footprint(a, t), to_px),
                    fmt_fixed(0.75 * op, 2),
                    fmt_fixed(op, 2)
                )?;
            }
        }
        for (j, &t) in snaps.iter().enumerate() {
            let x = state_at(&tv.t, &tv.actual, t);
            let op = fade(j);
            writeln!(
                h,
                "<polygon points=\"{}\" fill=\"{}\" fill-opacity=\"{}\" stroke=\"{}\" \
                 stroke-opacity=\"{}\"/>",
                polygon(&host_footprint(&tv.host, &x), to_px),
                HOST_PAINT.fill,
                fmt_fixed(0.75 * op, 2),
                HOST_PAINT.stroke,
                fmt_fixed(op, 2)
            )?;
        }
        // Paths on top: planned, nominal, actual.
        for (xs, (_, color, dash), width) in [
            (&planned, PATH_PLANNED, 1.6),
            (&tv.nominal, PATH_NOMINAL, 2.0),
            (&tv.actual, PATH_ACTUAL, 1.4),
        ] {
            for pts in strip_polylines(xs, &m) {
                writeln!(
                    h,
                    "<polyline points=\"{pts}\" fill=\"none\" stroke=\"{color}\" stroke-width=\"{width}\"{}/>",
                    dash_attr(dash)
                )?;
            }
        }
        h.push_str("</g>\n");

        // Time labels above the strip: row 0 the host, row 1 + i actor i.
        let row_y = |r: usize| top_k + (r as f64 + 1.0) * LABEL_ROW_PX - 3.0;
        let mut last_x = f64::NEG_INFINITY;
        for &t in &snaps {
            let c = host_footprint(&tv.host, &state_at(&tv.t, &tv.actual, t)).center;
            if m.contains(c.0) && m.x(c.0) - last_x > 46.0 {
                last_x = m.x(c.0);
                label(
                    h,
                    m.x(c.0),
                    row_y(0),
                    m.top,
                    &format!("host {}", time_label(t)),
                    "#333",
                )?;
            }
        }
        for (i, a) in tv.actors.iter().enumerate() {
            let color = actor_paint(i).text;
            if is_parked(a) {
                let c = actor_footprint(a, snaps[0]).center;
                if m.contains(c.0) {
                    label(
                        h,
                        m.x(c.0),
                        row_y(i + 1),
                        m.top,
                        &format!("{} (parked)", a.name),
                        color,
                    )?;
                }
                continue;
            }
            let mut last_x = f64::NEG_INFINITY;
            for &t in &snaps {
                let c = actor_footprint(a, t).center;
                if m.contains(c.0) && m.x(c.0) - last_x > 60.0 {
                    last_x = m.x(c.0);
                    label(
                        h,
                        m.x(c.0),
                        row_y(i + 1),
                        m.top,
                        &format!("{} {}", a.name, time_label(t)),
                        color,
                    )?;
                }
            }
        }

        // Axes: frame, s ticks below, y ticks at the road edges and lane boundaries.
        writeln!(
            h,
            "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#888\"/>",
            fmt_fixed(x0, 1),
            fmt_fixed(m.top, 1),
            fmt_fixed(plot_w, 1),
            fmt_fixed(band_px, 1)
        )?;
        let bottom = m.top + band_px;
        let mut s = (m.s0 / step).ceil() * step;
        while s <= m.s1 + 1e-9 {
            let x = m.x(s);
            writeln!(
                h,
                "<line x1=\"{x}\" y1=\"{}\" x2=\"{x}\" y2=\"{}\" stroke=\"#888\"/>\
                 <text x=\"{x}\" y=\"{}\" text-anchor=\"middle\" fill=\"#333\">{}</text>",
                fmt_fixed(bottom, 1),
                fmt_fixed(bottom + 4.0, 1),
                fmt_fixed(bottom + 16.0, 1),
                fmt_fixed(s, 0),
                x = fmt_fixed(x, 1)
            )?;
            s += step;
        }
        for i in 0..=road.lanes {
            let y = i as f64 * road.lane_width;
            writeln!(
                h,
                "<text x=\"{}\" y=\"{}\" text-anchor=\"end\" fill=\"#333\" font-size=\"11\">{}</text>",
                fmt_fixed(VIEW_LEFT_PX - 6.0, 1),
                fmt_fixed(m.y(y) + 4.0, 1),
                fmt_fixed(y, 2)
            )?;
        }
        writeln!(
            h,
            "<text transform=\"translate(14 {}) rotate(-90)\" text-anchor=\"middle\" fill=\"#333\" \
             font-style=\"italic\" font-size=\"11\">y [m]</text>",
            fmt_fixed(m.top + 0.5 * band_px, 1)
        )?;
    }
    writeln!(
        h,
        "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\" fill=\"#333\" font-style=\"italic\">s [m]</text>",
        fmt_fixed(VIEW_LEFT_PX + 0.5 * plot_w, 1),
        fmt_fixed(total_h - 6.0, 1)
    )?;
    h.push_str("</svg>\n");
    let times: Vec<String> = snaps.iter().map(|&t| fmt_fixed(t, 1)).collect();
    writeln!(
        h,
        "<figcaption><b>Top view to true scale</b> (equal aspect: a metre is as long along s as \
         along y), the road cut into {strips} strip{} of {} m, stacked top to bottom. Footprints \
         of the host and the actors at t = {} s, older ones fainter; parked actors are drawn \
         once. The lines are rear-axle paths: planned (the planner's reference), nominal (the \
         trajectory optimization) and actual (the plant). They differ by centimetres, which \
         this scale cannot show: see the tracking-error figure.</figcaption>\n</figure>",
        if strips == 1 { "" } else { "s" },
        fmt_fixed(strip_len, 0),
        times.join(", ")
    )?;
    Ok(())
}

fn dash_attr(dash: &str) -> String {
    if dash.is_empty() {
        String::new()
    } else {
        format!(" stroke-dasharray=\"{dash}\"")
    }
}

/// A label centred at `x` with its baseline at `y`, and a faint leader line from below it
/// down to `y_to` (the top of the strip), so that it points at its footprint.
fn label(h: &mut String, x: f64, y: f64, y_to: f64, text: &str, color: &str) -> anyhow::Result<()> {
    writeln!(
        h,
        "<text x=\"{x}\" y=\"{}\" text-anchor=\"middle\" fill=\"{color}\" font-size=\"11.5\">{}</text>\
         <line x1=\"{x}\" y1=\"{}\" x2=\"{x}\" y2=\"{}\" stroke=\"{color}\" stroke-opacity=\"0.45\" \
         stroke-dasharray=\"2 2\"/>",
        fmt_fixed(y, 1),
        esc(text),
        fmt_fixed(y + 3.0, 1),
        fmt_fixed(y_to, 1),
        x = fmt_fixed(x, 1),
    )?;
    Ok(())
}

fn legend(h: &mut String, tv: &TopView) -> anyhow::Result<()> {
    let mut x = VIEW_LEFT_PX;
    let y = 16.0;
    let mut rect_item = |h: &mut String, fill: &str, stroke: &str, text: &str| {
        let _ = writeln!(
            h,
            "<rect x=\"{}\" y=\"{}\" width=\"22\" height=\"10\" fill=\"{fill}\" fill-opacity=\"0.75\" \
             stroke=\"{stroke}\"/><text x=\"{}\" y=\"{}\" fill=\"#222\">{}</text>",
            fmt_fixed(x, 1),
            fmt_fixed(y - 9.0, 1),
            fmt_fixed(x + 28.0, 1),
            fmt_fixed(y, 1),
            esc(text)
        );
        x += 40.0 + 6.4 * text.chars().count() as f64;
    };
    rect_item(h, HOST_PAINT.fill, HOST_PAINT.stroke, "host");
    for (i, a) in tv.actors.iter().enumerate() {
        let p = actor_paint(i);
        rect_item(h, p.fill, p.stroke, &a.name);
    }
    for (name, color, dash) in [PATH_PLANNED, PATH_NOMINAL, PATH_ACTUAL] {
        writeln!(
            h,
            "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"{color}\" stroke-width=\"2\"{}/>\
             <text x=\"{}\" y=\"{}\" fill=\"#222\">{}</text>",
            fmt_fixed(x, 1),
            fmt_fixed(y - 4.0, 1),
            fmt_fixed(x + 28.0, 1),
            fmt_fixed(y - 4.0, 1),
            dash_attr(dash),
            fmt_fixed(x + 34.0, 1),
            fmt_fixed(y, 1),
            esc(name)
        )?;
        x += 50.0 + 6.2 * name.chars().count() as f64;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Animated top view
// ---------------------------------------------------------------------------------------

/// Indices of the log at (about) every [`ANIM_DT`], always with the first and last sample.
fn anim_indices(t: &[f64]) -> Vec<usize> {
    let mut out = Vec::new();
    let mut next = f64::NEG_INFINITY;
    for (i, &ti) in t.iter().enumerate() {
        if ti >= next - 1e-9 {
            out.push(i);
            next = ti + ANIM_DT;
        }
    }
    if out.last() != Some(&(t.len() - 1)) {
        out.push(t.len() - 1);
    }
    out
}

fn round_to(v: f64, decimals: i32) -> f64 {
    let p = 10f64.powi(decimals);
    let r = (v * p).round() / p;
    if r == 0.0 { 0.0 } else { r }
}

/// The player's data: host footprint centres and headings at 10 Hz, actor parameters.
fn anim_data(tv: &TopView) -> Value {
    let ids = anim_indices(&tv.t);
    let mut t = Vec::with_capacity(ids.len());
    let mut cx = Vec::with_capacity(ids.len());
    let mut cy = Vec::with_capacity(ids.len());
    let mut th = Vec::with_capacity(ids.len());
    let mut v = Vec::with_capacity(ids.len());
    let mut y_rear = Vec::with_capacity(ids.len());
    let mut s_rear = Vec::with_capacity(ids.len());
    // Headings unwrapped, so that interpolating between samples never turns the long way.
    let mut prev: Option<f64> = None;
    for &i in &ids {
        let x = &tv.actual[i];
        let fp = host_footprint(&tv.host, x);
        let mut h = fp.heading;
        if let Some(p) = prev {
            h = p + (h - p + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
        }
        prev = Some(h);
        t.push(round_to(tv.t[i], 3));
        cx.push(round_to(fp.center.0, 3));
        cy.push(round_to(fp.center.1, 3));
        th.push(round_to(h, 5));
        v.push(round_to(x[idx::V], 3));
        s_rear.push(round_to(x[idx::S], 2));
        y_rear.push(round_to(x[idx::Y], 3));
    }
    let actors: Vec<Value> = tv
        .actors
        .iter()
        .map(|a| {
            json!({
                "name": a.name, "l": a.length, "w": a.width, "s": a.s, "y": a.y,
                "psi": a.heading, "v": a.speed
            })
        })
        .collect();
    json!({
        "t": t, "cx": cx, "cy": cy, "th": th, "v": v, "s": s_rear, "y": y_rear,
        "host": {"l": tv.host.length, "w": tv.host.width},
        "actors": actors,
        "win": ANIM_WINDOW_M, "at": ANIM_HOST_AT,
    })
}

/// JSON text that is safe inside `<script>`: `<`, `>` and `&` (which JSON has only inside
/// strings) become `\u` escapes.
fn script_json(v: &Value) -> String {
    let s = v.to_string();
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '<' => out.push_str("\\u003c"),
            '>' => out.push_str("\\u003e"),
            '&' => out.push_str("\\u0026"),
            '\u{2028}' => out.push_str("\\u2028"),
            '\u{2029}' => out.push_str("\\u2029"),
            c => out.push(c),
        }
    }
    out
}

/// A polyline of rear-axle positions in the animation's metre coordinates (y negated),
/// one point per [`ANIM_DT`].
fn anim_polyline(ts: &[f64], xs: &[State]) -> String {
    let mut p = String::new();
    for i in anim_indices(ts) {
        let _ = write!(
            p,
            "{},{} ",
            fmt_fixed(xs[i][idx::S], 2),
            fmt_fixed(-xs[i][idx::Y], 3)
        );
    }
    p.trim_end().to_owned()
}

fn animation(h: &mut String, tv: &TopView) -> anyhow::Result<()> {
    let road = &tv.road;
    let rw = road.width();
    // The drawn s range: the whole run plus a window on each side.
    let (mut s_lo, mut s_hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in &tv.actual {
        s_lo = s_lo.min(x[idx::S]);
        s_hi = s_hi.max(x[idx::S]);
    }
    let t_end = tv.t[tv.t.len() - 1];
    for a in &tv.actors {
        for t in [tv.t[0], t_end] {
            let c = actor_footprint(a, t).center;
            s_lo = s_lo.min(c.0);
            s_hi = s_hi.max(c.0);
        }
    }
    let s_lo = ((s_lo - ANIM_WINDOW_M) / 10.0).floor() * 10.0;
    let s_hi = ((s_hi + ANIM_WINDOW_M) / 10.0).ceil() * 10.0;
    let vb_y = -(rw + ANIM_VERGE_LEFT_M);
    let vb_h = rw + ANIM_VERGE_LEFT_M + ANIM_VERGE_RIGHT_M;
    let x0 = tv.actual[0][idx::S] - ANIM_HOST_AT * ANIM_WINDOW_M;

    writeln!(
        h,
        "<figure>\n<svg id=\"mpt-anim\" viewBox=\"{} {} {} {}\" width=\"100%\" \
         preserveAspectRatio=\"xMidYMid meet\" role=\"img\" aria-label=\"animated top view\" \
         font-family=\"system-ui,'DejaVu Sans',Arial,sans-serif\" \
         style=\"background:#e3ead8;border:1px solid #bbb\">",
        fmt_fixed(x0, 2),
        fmt_fixed(vb_y, 2),
        fmt_fixed(ANIM_WINDOW_M, 2),
        fmt_fixed(vb_h, 2)
    )?;
    let len = s_hi - s_lo;
    writeln!(
        h,
        "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"#6e6e6e\"/>",
        fmt_fixed(s_lo, 1),
        fmt_fixed(-rw, 2),
        fmt_fixed(len, 1),
        fmt_fixed(rw, 2)
    )?;
    for i in 1..road.lanes {
        writeln!(
            h,
            "<line x1=\"{}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"#fff\" stroke-width=\"0.15\" \
             stroke-dasharray=\"3 9\"/>",
            fmt_fixed(s_lo, 1),
            fmt_fixed(s_hi, 1),
            y = fmt_fixed(-(i as f64) * road.lane_width, 2)
        )?;
    }
    for y in [0.0, -rw] {
        writeln!(
            h,
            "<line x1=\"{}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"#fff\" stroke-width=\"0.2\"/>",
            fmt_fixed(s_lo, 1),
            fmt_fixed(s_hi, 1),
            y = fmt_fixed(y + if y == 0.0 { -0.15 } else { 0.15 }, 2)
        )?;
    }
    // s ticks every 10 m below the right edge.
    h.push_str("<g fill=\"#333\" font-size=\"1.05\" text-anchor=\"middle\">");
    let mut s = s_lo;
    while s <= s_hi + 1e-9 {
        write!(
            h,
            "<line x1=\"{x}\" y1=\"0\" x2=\"{x}\" y2=\"0.45\" stroke=\"#555\" stroke-width=\"0.08\"/>\
             <text x=\"{x}\" y=\"1.6\">{x} m</text>",
            x = fmt_fixed(s, 0)
        )?;
        s += 10.0;
    }
    h.push_str("</g>\n");
    // Planned and actual paths (rear axle).
    let planned_t: Vec<f64> = tv.planned_t.clone();
    if !tv.planned.is_empty() {
        writeln!(
            h,
            "<polyline points=\"{}\" fill=\"none\" stroke=\"#111\" stroke-opacity=\"0.8\" \
             stroke-width=\"0.1\" stroke-dasharray=\"0.8 0.6\"/>",
            anim_polyline(&planned_t, &tv.planned)
        )?;
    }
    writeln!(
        h,
        "<polyline points=\"{}\" fill=\"none\" stroke=\"{}\" stroke-width=\"0.1\"/>",
        anim_polyline(&tv.t, &tv.actual),
        PATH_ACTUAL.1
    )?;
    // Vehicles: rectangles centred at the origin, placed by the script.
    for (i, a) in tv.actors.iter().enumerate() {
        let Paint {
            fill,
            stroke,
            on_fill,
            ..
        } = actor_paint(i);
        writeln!(
            h,
            "<rect id=\"mpt-anim-actor-{i}\" x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" rx=\"0.3\" \
             fill=\"{fill}\" stroke=\"{stroke}\" stroke-width=\"0.1\"/>\
             <text id=\"mpt-anim-actor-label-{i}\" font-size=\"1.1\" text-anchor=\"middle\" \
             fill=\"{on_fill}\" font-weight=\"600\">{}</text>",
            fmt_fixed(-0.5 * a.length, 3),
            fmt_fixed(-0.5 * a.width, 3),
            fmt_fixed(a.length, 3),
            fmt_fixed(a.width, 3),
            esc(&a.name)
        )?;
    }
    writeln!(
        h,
        "<rect id=\"mpt-anim-host\" x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" rx=\"0.3\" \
         fill=\"#d8d8d8\" stroke=\"#111\" stroke-width=\"0.12\"/>\
         <text id=\"mpt-anim-host-label\" font-size=\"1.1\" text-anchor=\"middle\" fill=\"#111\" \
         font-weight=\"600\">host</text>",
        fmt_fixed(-0.5 * tv.host.length, 3),
        fmt_fixed(-0.5 * tv.host.width, 3),
        fmt_fixed(tv.host.length, 3),
        fmt_fixed(tv.host.width, 3)
    )?;
    h.push_str("</svg>\n");
    let t0 = tv.t[0];
    writeln!(
        h,
        "<div class=\"controls\"><button id=\"mpt-anim-play\" type=\"button\">Play</button>\
         <span id=\"mpt-anim-time\">t = {} s</span>\
         <input id=\"mpt-anim-slider\" type=\"range\" min=\"{}\" max=\"{}\" step=\"0.02\" value=\"{}\" \
         aria-label=\"time [s]\">\
         <label>speed <select id=\"mpt-anim-speed\"><option value=\"0.25\">0.25×</option>\
         <option value=\"0.5\">0.5×</option><option value=\"1\" selected>1×</option>\
         <option value=\"2\">2×</option><option value=\"4\">4×</option></select></label>\
         <span id=\"mpt-anim-readout\"></span></div>",
        fmt_fixed(t0, 2),
        fmt_fixed(t0, 3),
        fmt_fixed(t_end, 3),
        fmt_fixed(t0, 3)
    )?;
    writeln!(
        h,
        "<noscript><p class=\"note\">The animation needs JavaScript; the static top view above \
         shows the same run.</p></noscript>\n\
         <figcaption><b>Animated top view</b>, true scale (equal aspect), a window of {} m \
         that follows the host. Host (light grey) at the plant's actual pose, actors at their \
         constant-speed predictions; dashed black: planned rear-axle path, red: actual. The \
         player interpolates between samples {} s apart.</figcaption>\n</figure>",
        fmt_plain(ANIM_WINDOW_M),
        fmt_plain(ANIM_DT)
    )?;
    writeln!(
        h,
        "<script>\nconst MPT_ANIM = {};\n{PLAYER_JS}</script>",
        script_json(&anim_data(tv))
    )?;
    Ok(())
}

/// The player: places the host and the actors at time `t`, moves the camera (the viewBox)
/// with the host, and runs the play/pause button, the slider and the speed selector.
const PLAYER_JS: &str = r#"(function () {
  "use strict";
  var D = MPT_ANIM, n = D.t.length;
  var svg = document.getElementById("mpt-anim");
  var host = document.getElementById("mpt-anim-host");
  var hostLabel = document.getElementById("mpt-anim-host-label");
  var btn = document.getElementById("mpt-anim-play");
  var slider = document.getElementById("mpt-anim-slider");
  var speedSel = document.getElementById("mpt-anim-speed");
  var timeOut = document.getElementById("mpt-anim-time");
  var readout = document.getElementById("mpt-anim-readout");
  var actors = D.actors.map(function (a, i) {
    return { a: a, r: document.getElementById("mpt-anim-actor-" + i),
             l: document.getElementById("mpt-anim-actor-label-" + i) };
  });
  var vb = svg.getAttribute("viewBox").split(" ").map(Number);
  var T0 = D.t[0], T1 = D.t[n - 1], t = T0, playing = false, last = null;
  function at(a, t) {
    if (t <= T0) return a[0];
    if (t >= T1) return a[n - 1];
    var lo = 0, hi = n - 1;
    while (hi - lo > 1) { var m = (lo + hi) >> 1; if (D.t[m] <= t) lo = m; else hi = m; }
    var f = (t - D.t[lo]) / (D.t[hi] - D.t[lo] || 1);
    return a[lo] + (a[hi] - a[lo]) * f;
  }
  function place(el, label, x, y, th) {
    el.setAttribute("transform", "translate(" + x.toFixed(3) + " " + (-y).toFixed(3) +
      ") rotate(" + (-th * 180 / Math.PI).toFixed(3) + ")");
    label.setAttribute("x", x.toFixed(2));
    label.setAttribute("y", (-y + 0.38).toFixed(2));
  }
  function draw() {
    var cx = at(D.cx, t), cy = at(D.cy, t);
    place(host, hostLabel, cx, cy, at(D.th, t));
    actors.forEach(function (o) {
      var a = o.a, d = a.v * t;
      place(o.r, o.l, a.s + d * Math.cos(a.psi), a.y + d * Math.sin(a.psi), a.psi);
    });
    vb[0] = cx - D.at * D.win;
    svg.setAttribute("viewBox", vb.map(function (v) { return v.toFixed(2); }).join(" "));
    slider.value = t;
    timeOut.textContent = "t = " + t.toFixed(2) + " s";
    readout.textContent = "host rear axle: s = " + at(D.s, t).toFixed(1) + " m, y = " +
      at(D.y, t).toFixed(2) + " m, v = " + at(D.v, t).toFixed(2) + " m/s";
  }
  function frame(ts) {
    if (!playing) return;
    if (last !== null) t += (ts - last) / 1000 * Number(speedSel.value);
    last = ts;
    if (t >= T1) { t = T1; setPlaying(false); }
    draw();
    if (playing) requestAnimationFrame(frame);
  }
  function setPlaying(p) {
    playing = p;
    btn.textContent = p ? "Pause" : "Play";
    if (p) { last = null; requestAnimationFrame(frame); }
  }
  btn.addEventListener("click", function () {
    if (!playing && t >= T1) t = T0;
    setPlaying(!playing);
  });
  slider.addEventListener("input", function () { t = Number(slider.value); draw(); });
  draw();
})();
"#;

// ---------------------------------------------------------------------------------------
// Figures
// ---------------------------------------------------------------------------------------

/// The figure's SVG for inline use: from `<svg` on, without the `xmlns` attributes (inline
/// SVG in HTML is in the SVG namespace already).
fn inline_svg(svg: &str) -> anyhow::Result<String> {
    let Some(start) = svg.find("<svg") else {
        bail!("a figure is not an SVG document (no <svg element)");
    };
    Ok(svg[start..]
        .replacen(" xmlns=\"http://www.w3.org/2000/svg\"", "", 1)
        .replacen(" xmlns:xlink=\"http://www.w3.org/1999/xlink\"", "", 1))
}

fn figures(h: &mut String, figs: &[(String, String)]) -> anyhow::Result<()> {
    h.push_str("<h2 id=\"figures\">Figures</h2>\n");
    if figs.is_empty() {
        h.push_str("<p class=\"note\">No figures.</p>\n");
    }
    for (k, (svg, caption)) in figs.iter().enumerate() {
        writeln!(
            h,
            "<figure>\n{}\n<figcaption><b>Figure {}.</b> {}</figcaption>\n</figure>",
            inline_svg(svg)?,
            k + 1,
            esc(caption)
        )?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Text
// ---------------------------------------------------------------------------------------

/// HTML-escapes text for element content and attribute values.
fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// `v` with `decimals` decimals, trailing zeros (and a trailing point) dropped, no `-0`.
fn fmt_fixed(v: f64, decimals: usize) -> String {
    let mut s = format!("{v:.decimals$}");
    if s.contains('.') {
        let t = s.trim_end_matches('0').trim_end_matches('.').len();
        s.truncate(t);
    }
    if s == "-0" { "0".to_owned() } else { s }
}

/// A parameter value for prose: up to 4 decimals, trailing zeros dropped.
fn fmt_plain(v: f64) -> String {
    fmt_fixed(v, 4)
}

/// A metric value: four significant digits (`0.01230`, `12.35`, `1234`), scientific
/// notation below 1e-3 and from 1e6 on; integers as integers.
fn fmt_sig(x: f64) -> String {
    if !x.is_finite() {
        return "n/a".to_owned();
    }
    if x == 0.0 {
        return "0".to_owned();
    }
    let a = x.abs();
    if !(1e-3..1e6).contains(&a) {
        return format!("{x:.3e}");
    }
    let mag = a.log10().floor() as i32;
    let decimals = (3 - mag).clamp(0, 6) as usize;
    format!("{x:.decimals$}")
}

fn fmt_value(v: &Value) -> String {
    match v {
        Value::Null => "n/a".to_owned(),
        Value::Bool(b) => if *b { "yes" } else { "no" }.to_owned(),
        Value::Number(n) => {
            if let Some(i) = n.as_i64() {
                i.to_string()
            } else if let Some(u) = n.as_u64() {
                u.to_string()
            } else {
                fmt_sig(n.as_f64().unwrap_or(f64::NAN))
            }
        }
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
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

    fn synthetic(duration: f64, metrics: Value) -> ReportInput {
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
            metrics,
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

    fn full_metrics() -> Value {
        let ts = json!({"mean": 812.5, "p50": 790.0, "p99": 1502.0, "max": 2210.0});
        json!({
            "rms": {"lon": 0.0123, "lat": 0.0456, "heading": 0.00321, "speed": 0.0789},
            "max": {"lon": 0.0612, "lat": 0.1234, "heading": 0.0111, "speed": 0.2468},
            "qp": {"solves": 150, "failures": 0, "iterations_max": 37, "solve_time_us": ts},
            "lqr": {"updates": 150, "time_us": {"mean": 95.25, "p50": 90.0, "p99": 180.0, "max": 240.0}},
            "max_abs_lateral_accel": 1.987,
            "max_abs_jerk": 3.456,
            "max_abs_steer_rate": 0.0789,
            "input_limit_violations": 0,
            "resets": 1,
            "realtime_factor": 42.5,
            "safety": {
                "min_distance": {"van": 1.372, "car<&>": 9.876},
                "min_time_headway": 1.543,
                "min_time_headway_settled": null,
                "overlap": true
            },
            "extra": {"wall_s": 0.353}
        })
    }

    #[test]
    fn report_is_self_contained_and_complete() {
        let html = render_report(&synthetic(15.0, full_metrics())).expect("render");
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
            "0.01230", "0.04560", "0.003210", "0.07890", "0.1234", "0.2468", "812.5", "1502",
            "95.25", "1.987", "3.456", "42.50", "1.372", "9.876", "1.543", "0.3530",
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
        assert!(html.contains("extra.wall_s"));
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
    }

    #[test]
    fn report_animation_data_is_10_hz_and_json() {
        let input = synthetic(15.0, full_metrics());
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
    fn report_missing_metrics_render_as_na() {
        let html = render_report(&synthetic(6.0, json!({}))).expect("render");
        // 8 tracking errors, 6 vehicle rows, 4 counts, 8 times, 2 distances, 2 headways, overlap.
        assert_eq!(html.matches(">n/a<").count(), 31);
        let html =
            render_report(&synthetic(6.0, json!({"rms": {"lat": 0.5}, "qp": 3}))).expect("render");
        assert!(html.contains(">0.5000<"));
        assert!(html.contains(">n/a<"));
        let html = render_report(&synthetic(6.0, Value::Null)).expect("render");
        assert!(html.contains("not a JSON object"));
    }

    #[test]
    fn report_without_road_or_figures() {
        let mut input = synthetic(3.0, full_metrics());
        input.top_view = None;
        input.figures.clear();
        let html = render_report(&input).expect("render");
        assert!(html.contains("no road"));
        assert!(!html.contains("<script"));
        assert!(html.contains("No figures."));
    }

    #[test]
    fn report_rejects_inconsistent_input() {
        let mut input = synthetic(3.0, full_metrics());
        input.top_view.as_mut().unwrap().actual.pop();
        assert!(render_report(&input).is_err());
        let mut input = synthetic(3.0, full_metrics());
        input.figures[0].0 = "<p>not svg</p>".into();
        assert!(render_report(&input).is_err());
    }

    #[test]
    fn report_snapshot_times_are_round() {
        assert_eq!(
            snapshot_times(0.0, 14.98, 0.03),
            vec![0.0, 3.0, 6.0, 9.0, 12.0, 14.98]
        );
        assert_eq!(
            snapshot_times(0.0, 6.0, 0.0),
            vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
        );
        assert_eq!(snapshot_times(2.0, 2.0, 0.0), vec![2.0]);
    }

    #[test]
    fn report_simplify_keeps_corners_and_drops_collinear_points() {
        let line: Vec<(f64, f64)> = (0..=10).map(|k| (k as f64, 0.0)).collect();
        assert_eq!(simplify(&line, 0.25), vec![(0.0, 0.0), (10.0, 0.0)]);
        let corner = [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (2.0, 1.0), (2.0, 2.0)];
        assert_eq!(
            simplify(&corner, 0.25),
            vec![(0.0, 0.0), (2.0, 0.0), (2.0, 2.0)]
        );
    }

    #[test]
    fn report_number_formats() {
        assert_eq!(fmt_sig(0.0123), "0.01230");
        assert_eq!(fmt_sig(1234.4), "1234");
        assert_eq!(fmt_sig(-2.5), "-2.500");
        assert_eq!(fmt_sig(0.0), "0");
        assert_eq!(fmt_sig(1.5e-5), "1.500e-5");
        assert_eq!(fmt_fixed(-0.001, 2), "0");
        assert_eq!(fmt_fixed(3.50, 2), "3.5");
        assert_eq!(fmt_fixed(120.0, 1), "120");
        assert_eq!(esc("a<b & \"c\"'"), "a&lt;b &amp; &quot;c&quot;&#39;");
    }

    /// Writes the 15 s synthetic report to `/tmp/report_test.html` for looking at it in a
    /// browser (`cargo test -p mptrack-cli report_sample -- --ignored`).
    #[test]
    #[ignore = "writes /tmp/report_test.html for a visual check"]
    fn report_sample_for_viewing() {
        let mut metrics = full_metrics();
        metrics["safety"]["min_distance"] = json!({"van": 1.372, "sedan": 9.876});
        let mut input = synthetic(15.0, metrics);
        input.title = "evasive lane change (synthetic)".into();
        input.top_view.as_mut().unwrap().actors[1].name = "sedan".into();
        write_report(Path::new("/tmp/report_test.html"), &input).expect("write");
    }

    #[test]
    fn report_writes_file() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("report.html");
        write_report(&path, &synthetic(3.0, full_metrics())).expect("write");
        let text = std::fs::read_to_string(&path).expect("read");
        assert!(text.contains("</html>"));
    }
}
