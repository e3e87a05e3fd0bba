//! `report.html`: a self-contained report of a closed-loop run.
//!
//! One HTML file that needs nothing else: inline CSS, inline SVG and a small inline script
//! (no network, no external fonts, no images). It has these sections:
//!
//! 1. a header: title, origin and a paragraph on the scheme (this module);
//! 2. the key results of the run's [`RunSummary`] (the value written to `metrics.json`,
//!    read field by field) and the plan summary ([`results`]);
//! 3. a static top view of the road to true scale, cut into strips stacked top to bottom,
//!    with the host's and the actors' footprints at a few times and the planned, nominal
//!    and actual rear-axle paths ([`scene`] for the shared pieces, [`top_view`]);
//! 4. an animated top view (play/pause, time slider) whose camera follows the host through
//!    a window of [`animation::ANIM_WINDOW_M`] to true scale ([`animation`]);
//! 5. the static figures given by the caller, inline ([`figures`]);
//! 6. the scenario's TOML text.
//!
//! The style sheet and the player script are the asset files `assets/report.css` and
//! `assets/report.js` of this crate, included at compile time. Number and text formatting
//! is in [`format`].
//!
//! # Coordinates
//! The road frame of `mptrack_sim::road`: `s` along the road, `y` to the left, right road edge at
//! `y = 0`, metres and radians. On the default straight road it is the world frame; a curved
//! road gets a world overview first ([`top_view`], road lines as world polylines) and the
//! strips and the animation show the scene straightened into the road frame
//! ([`scene::straightened`]). SVG `y` points down, so the static view maps `(s, y)` to
//! pixels with a strip map (see [`top_view`]) and the animation draws in metres with `y`
//! negated.
//!
//! # Escaping
//! Every piece of text from the caller (title, origin, names, captions, TOML, plan summary)
//! is HTML-escaped. The figure SVG strings are markup written by
//! `plot::figure_svg_string` and are embedded as they are (they are trusted, not escaped),
//! apart from dropping an XML prologue and the `xmlns` attribute that inline SVG does not
//! need. The data embedded in the script is JSON with `<`, `>` and `&` written as `\u` escapes
//! so that no string can close the `<script>` element.

mod animation;
mod figures;
mod format;
mod results;
mod scene;
#[cfg(test)]
mod tests;
mod top_view;

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;
use mptrack_sim::summary::RunSummary;

use format::{esc, fmt_plain};
pub use scene::TopView;

/// The report's style sheet.
const CSS: &str = include_str!("../../assets/report.css");

/// What the report shows.
pub struct ReportInput {
    /// Title (the scenario's name).
    pub title: String,
    /// Where the scenario came from (file path or built-in name).
    pub origin: String,
    /// The scenario as TOML text (all parameters, defaults filled in).
    pub scenario_toml: String,
    /// The run's summary, the value written to `metrics.json` (tracking errors, QP and
    /// TVLQR statistics, safety).
    pub summary: RunSummary,
    /// Free-form key/value lines about the plan (maneuver, cost, planner clearances).
    pub plan_summary: Vec<(String, String)>,
    /// Figures as `(svg, caption)` pairs (tracking profile, inputs, errors).
    pub figures: Vec<(String, String)>,
    /// Data for the top view, when the scenario has a road.
    pub top_view: Option<TopView>,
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
        scene::validate_top_view(tv)?;
    }
    let mut h = String::with_capacity(64 * 1024);
    h.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    h.push_str("<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n");
    writeln!(h, "<title>{} — mptrack report</title>", esc(&input.title))?;
    writeln!(h, "<style>{CSS}</style>\n</head>\n<body>\n<main>")?;
    header(&mut h, input)?;
    h.push_str("<h2 id=\"results\">Key results</h2>\n");
    results::results(&mut h, &input.summary, input.top_view.as_ref())?;
    plan_summary(&mut h, &input.plan_summary)?;
    match &input.top_view {
        Some(tv) if !tv.t.is_empty() => {
            h.push_str("<h2 id=\"top-view\">Top view</h2>\n");
            scene::scene_table(&mut h, tv)?;
            if tv.road.is_default_geometry() {
                top_view::static_top_view(&mut h, tv)?;
                h.push_str("<h2 id=\"animation\">Animated top view</h2>\n");
                animation::animation(&mut h, tv)?;
            } else {
                top_view::world_view(&mut h, tv)?;
                h.push_str(
                    "<p>The same run in the road frame, straightened: station s along the \
                     reference line (the right road edge) and offset y to its left.</p>\n",
                );
                let st = scene::straightened(tv);
                top_view::static_top_view(&mut h, &st)?;
                h.push_str("<h2 id=\"animation\">Animated top view</h2>\n");
                animation::animation(&mut h, &st)?;
            }
        }
        Some(_) => h.push_str(
            "<h2 id=\"top-view\">Top view</h2>\n<p class=\"note\">The run has no samples.</p>\n",
        ),
        None => h.push_str(
            "<h2 id=\"top-view\">Top view</h2>\n\
             <p class=\"note\">The scenario has no road: no top view.</p>\n",
        ),
    }
    figures::figures(&mut h, &input.figures)?;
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
