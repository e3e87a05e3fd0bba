//! The key results: the tables of the run's [`RunSummary`], read field by field.
//!
//! Every struct of the summary is destructured here without `..`, so that a field renamed
//! in, added to or dropped from `metrics.json` is a compile error in the report instead of
//! a cell that silently shows `n/a`. `n/a` now means one thing: a value that is not finite
//! (`null` in `metrics.json`), or safety metrics the run does not have.

use std::fmt::Write as _;

use mptrack_sim::faults::FaultCounts;
use mptrack_sim::safety::SafetyMetrics;
use mptrack_sim::sim::{ErrorStats, LqrStats, Metrics, QpStats, TimeStats};
use mptrack_sim::summary::RunSummary;

use super::format::{esc, fmt_sig};
use super::scene::TopView;

/// Names and units of the four tracking errors, in the order of [`error_values`].
const ERRORS: [(&str, &str); 4] = [
    ("longitudinal", "m"),
    ("lateral", "m"),
    ("heading", "rad"),
    ("speed", "m/s"),
];

/// The four errors in the order of [`ERRORS`].
fn error_values(e: &ErrorStats) -> [f64; 4] {
    let ErrorStats {
        lon,
        lat,
        heading,
        speed,
    } = *e;
    [lon, lat, heading, speed]
}

/// The four errors under their `metrics.json` keys, in the keys' sorted order (the order
/// of `metrics.json`).
fn error_entries(e: &ErrorStats) -> [(&'static str, f64); 4] {
    let ErrorStats {
        lon,
        lat,
        heading,
        speed,
    } = *e;
    [
        ("heading", heading),
        ("lat", lat),
        ("lon", lon),
        ("speed", speed),
    ]
}

/// A table cell for a metric: its text and a CSS class.
struct Cell {
    text: String,
    class: &'static str,
}

impl Cell {
    /// A value: four significant digits; `n/a` when it is not finite (`metrics.json`
    /// holds `null` there, JSON having no NaN or infinity).
    fn num(x: f64) -> Self {
        if x.is_finite() {
            Cell {
                text: fmt_sig(x),
                class: "num",
            }
        } else {
            Self::na()
        }
    }

    /// A value the run does not have.
    fn na() -> Self {
        Cell {
            text: "n/a".into(),
            class: "num na",
        }
    }

    /// A count.
    fn count(n: usize) -> Self {
        Cell {
            text: n.to_string(),
            class: "num",
        }
    }

    /// A count that should be zero: highlighted when it is not.
    fn count_warn(n: usize) -> Self {
        let mut c = Self::count(n);
        if n > 0 {
            c.class = "num warn";
        }
        c
    }

    fn td(&self) -> String {
        format!("<td class=\"{}\">{}</td>", self.class, self.text)
    }
}

/// Writes `<tr><td>name</td><td class="unit">unit</td>cell</tr>` for each row.
fn value_rows(h: &mut String, rows: &[(&str, &str, Cell)]) -> anyhow::Result<()> {
    for (name, unit, cell) in rows {
        writeln!(
            h,
            "<tr><td>{name}</td><td class=\"unit\">{unit}</td>{}</tr>",
            cell.td()
        )?;
    }
    Ok(())
}

/// The results tables: tracking errors, vehicle and inputs, optimizer and TVLQR,
/// computation times, safety (when the summary has it or the scenario has a road), and the
/// errors against the nominal.
pub(super) fn results(
    h: &mut String,
    summary: &RunSummary,
    top_view: Option<&TopView>,
) -> anyhow::Result<()> {
    let RunSummary {
        metrics,
        safety,
        outcome,
        goal,
    } = summary;
    let mptrack_sim::summary::RunOutcome {
        outcome,
        verdict,
        final_distance,
    } = outcome;
    writeln!(
        h,
        "<p class=\"outcome\">Outcome: <code>{}</code>: {} (final distance {} m)</p>",
        outcome.as_str(),
        esc(verdict),
        fmt_sig(*final_distance)
    )?;
    if let Some(g) = goal {
        let missed = g.missed();
        writeln!(
            h,
            "<p class=\"outcome\">CommonRoad goal: {} (time step {}{})</p>",
            if g.reached { "reached" } else { "missed" },
            g.time_step,
            if missed.is_empty() {
                String::new()
            } else {
                format!(": {}", esc(&missed.join(", ")))
            }
        )?;
    }
    let Metrics {
        faults,
        rms,
        max,
        rms_to_nominal,
        max_to_nominal,
        qp,
        lqr,
        margins,
        max_abs_lateral_accel,
        max_abs_jerk,
        max_abs_steer_rate,
        input_limit_violations,
        resets,
        realtime_factor,
    } = *metrics;
    let QpStats {
        solves,
        failures,
        iterations_max,
        solve_time_us,
    } = qp;
    let LqrStats { updates, time_us } = lqr;

    h.push_str("<div class=\"grid\">\n");
    // Tracking errors.
    h.push_str(
        "<table><caption>Tracking errors of the plant against the planner reference \
         (path frame)</caption>\n<tr><th>error</th><th>unit</th><th class=\"num\">RMS</th><th class=\"num\">max |·|</th></tr>\n",
    );
    for (((name, unit), r), m) in ERRORS
        .iter()
        .zip(error_values(&rms))
        .zip(error_values(&max))
    {
        writeln!(
            h,
            "<tr><td>{name}</td><td class=\"unit\">{unit}</td>{}{}</tr>",
            Cell::num(r).td(),
            Cell::num(m).td()
        )?;
    }
    h.push_str("</table>\n");

    // Injected faults, when there were any.
    if faults != FaultCounts::default() {
        let FaultCounts {
            solver_failures,
            deadline_misses,
            dropout_steps,
            stuck_steps,
            spikes,
        } = faults;
        h.push_str(
            "<table><caption>Injected faults ([faults])</caption>\n\
             <tr><th>fault</th><th class=\"num\">count</th></tr>\n",
        );
        for (name, n) in [
            ("failed trajectory optimizations", solver_failures),
            ("solves past the deadline", deadline_misses),
            ("steps with a dropped-out sensor", dropout_steps),
            ("steps with the actuator stuck", stuck_steps),
            ("spiked measurements", spikes),
        ] {
            writeln!(h, "<tr><td>{name}</td><td class=\"num\">{n}</td></tr>")?;
        }
        h.push_str("</table>\n");
    }

    // Vehicle and inputs.
    h.push_str(
        "<table><caption>Vehicle and inputs</caption>\n\
         <tr><th>quantity</th><th>unit</th><th class=\"num\">value</th></tr>\n",
    );
    value_rows(
        h,
        &[
            (
                "max |lateral acceleration|",
                "m/s²",
                Cell::num(max_abs_lateral_accel),
            ),
            ("max |jerk|", "m/s³", Cell::num(max_abs_jerk)),
            (
                "max |steering rate|",
                "rad/s",
                Cell::num(max_abs_steer_rate),
            ),
            (
                "feedback steps with the command clipped to the input limits",
                "steps",
                Cell::count_warn(input_limit_violations),
            ),
            (
                "optimizer resets to the measured state",
                "–",
                Cell::count_warn(resets),
            ),
            (
                "real-time factor (simulated / wall time)",
                "×",
                Cell::num(realtime_factor),
            ),
        ],
    )?;
    h.push_str("</table>\n");

    // Optimizer and TVLQR.
    h.push_str(
        "<table><caption>Trajectory optimization (QP) and TVLQR</caption>\n\
         <tr><th>quantity</th><th>unit</th><th class=\"num\">value</th></tr>\n",
    );
    value_rows(
        h,
        &[
            ("QP solves", "–", Cell::count(solves)),
            (
                "QP failures (status not Solved)",
                "–",
                Cell::count_warn(failures),
            ),
            ("QP iterations, max", "–", Cell::count(iterations_max)),
            ("TVLQR backward passes", "–", Cell::count(updates)),
            (
                "TVLQR steering loop: smallest delay margin (design model)",
                "ms",
                Cell::num(margins.min_delay_margin * 1e3),
            ),
            (
                "TVLQR steering loop: smallest phase margin",
                "°",
                Cell::num(margins.min_phase_margin_deg),
            ),
        ],
    )?;
    h.push_str("</table>\n");
    h.push_str(
        "<table><caption>Computation times (this machine)</caption>\n\
         <tr><th>step</th><th>unit</th><th class=\"num\">mean</th><th class=\"num\">p50</th>\
         <th class=\"num\">p99</th><th class=\"num\">max</th></tr>\n",
    );
    for (name, times) in [
        ("QP build + solve", solve_time_us),
        ("TVLQR backward pass", time_us),
    ] {
        let TimeStats {
            mean,
            p50,
            p99,
            max,
        } = times;
        write!(h, "<tr><td>{name}</td><td class=\"unit\">µs</td>")?;
        for v in [mean, p50, p99, max] {
            h.push_str(&Cell::num(v).td());
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n");

    // Safety: whenever the summary has it or the scenario has a road.
    if safety.is_some() || top_view.is_some() {
        safety_table(h, safety.as_ref(), top_view)?;
    }
    h.push_str("</div>\n");

    // The errors against the nominal, under their `metrics.json` keys.
    h.push_str(
        "<table><caption>Other metrics</caption>\n<tr><th>key</th><th class=\"num\">value</th></tr>\n",
    );
    for (key, e) in [
        ("max_to_nominal", &max_to_nominal),
        ("rms_to_nominal", &rms_to_nominal),
    ] {
        for (field, v) in error_entries(e) {
            writeln!(
                h,
                "<tr><td><code>{key}.{field}</code></td>{}</tr>",
                Cell::num(v).td()
            )?;
        }
    }
    h.push_str("</table>\n");
    Ok(())
}

/// The safety table: the distance to every actor (the scenario's actors in order, then
/// any other name the metrics have), the headways and the overlap. Every value is `n/a`
/// when the run has no safety metrics.
fn safety_table(
    h: &mut String,
    safety: Option<&SafetyMetrics>,
    top_view: Option<&TopView>,
) -> anyhow::Result<()> {
    h.push_str(
        "<table><caption>Safety (distances footprint to footprint)</caption>\n<tr><th>quantity</th><th>unit</th><th class=\"num\">value</th></tr>\n",
    );
    let (dist, headway, headway_settled, overlap) = match safety {
        Some(SafetyMetrics {
            min_distance,
            min_time_headway,
            min_time_headway_settled,
            overlap,
        }) => (
            Some(min_distance),
            Some(*min_time_headway),
            Some(*min_time_headway_settled),
            Some(*overlap),
        ),
        None => (None, None, None, None),
    };
    // Minimum distances: the actors in scenario order first, then any other name.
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
            Cell::na().td()
        )?;
    }
    for name in &names {
        let cell = dist
            .and_then(|d| d.get(name))
            .map_or_else(Cell::na, |d| Cell::num(*d));
        writeln!(
            h,
            "<tr><td>min distance to <b>{}</b></td><td class=\"unit\">m</td>{}</tr>",
            esc(name),
            cell.td()
        )?;
    }
    for (name, v) in [
        ("min time headway to the leader", headway),
        ("min time headway while within one lane", headway_settled),
    ] {
        let cell = match v {
            None => Cell::na(),
            // No actor ever led the host.
            Some(None) => Cell {
                text: "no leader".into(),
                class: "num",
            },
            Some(Some(x)) => Cell::num(x),
        };
        writeln!(
            h,
            "<tr><td>{name}</td><td class=\"unit\">s</td>{}</tr>",
            cell.td()
        )?;
    }
    let overlap = match overlap {
        Some(true) => Cell {
            text: "YES: overlap".into(),
            class: "num bad",
        },
        Some(false) => Cell {
            text: "no".into(),
            class: "num",
        },
        None => Cell::na(),
    };
    writeln!(
        h,
        "<tr><td>overlap with an actor</td><td class=\"unit\">–</td>{}</tr>",
        overlap.td()
    )?;
    h.push_str("</table>\n");
    Ok(())
}
