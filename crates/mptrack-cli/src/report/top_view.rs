//! The static top view: the road to true scale, cut into strips stacked top to bottom,
//! with footprints at the snapshot times and the planned, nominal and actual paths.

use std::fmt::Write as _;

use anyhow::bail;
use mptrack::model::{State, idx};
use mptrack_sim::road::{Footprint, ReferenceLine, actor_footprint, distance, host_footprint};

use super::format::{esc, fmt_fixed};
use super::scene::{
    HOST_PAINT, PATH_ACTUAL, PATH_NOMINAL, PATH_PLANNED, Paint, TopView, actor_paint, is_parked,
    snapshot_times, state_at, time_label,
};

/// Target length of one strip of the static top view (m); the run is cut into strips of
/// about this length so that the view stays at true scale on a page.
pub const STRIP_TARGET_M: f64 = 120.0;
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
/// The captions' note on dashed footprints ([`shared_at_other_times`]).
const GHOST_CAPTION: &str = " Dashed outlines: footprints of two vehicles on the same place \
                             at different times (they were not there together).";
/// Smallest drawn length of the host in the world overview, px: below it the footprints
/// are drawn enlarged (a 4.6 m car over a 400 m region would be a 10 px speck).
const WORLD_MIN_HOST_PX: f64 = 24.0;
/// Verge drawn beside the road on each side (m).
const VERGE_M: f64 = 1.0;
/// Tolerance of the path simplification in the static top view, px: a quarter pixel is
/// below what a screen shows.
const SIMPLIFY_PX: f64 = 0.25;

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

/// Which footprints share their place with another vehicle's footprint drawn at another
/// time. Each item is `(vehicle, snapshot, footprint)`, `snapshot` `None` for a parked
/// actor (there at every time). Two footprints of different vehicles that overlap at
/// different snapshots were not there together, yet filled they read as a collision: they
/// are drawn as dashed outlines. At the same snapshot, or with a parked actor, an overlap
/// is a collision and stays filled; a vehicle's own successive footprints may overlap.
fn shared_at_other_times(items: &[(usize, Option<usize>, Footprint)]) -> Vec<bool> {
    items
        .iter()
        .map(|(who, when, fp)| {
            items.iter().any(|(who_b, when_b, fp_b)| {
                who != who_b
                    && matches!((when, when_b), (Some(a), Some(b)) if a != b)
                    && distance(fp, fp_b) == 0.0
            })
        })
        .collect()
}

/// The footprint `fp` enlarged `k` times about its centre.
fn enlarged(fp: Footprint, k: f64) -> Footprint {
    Footprint {
        length: k * fp.length,
        width: k * fp.width,
        ..fp
    }
}

/// Draws the actors' footprints at the snapshot times `snaps` (a parked actor once), then
/// the host's on top, each faded by `fade(k)` with the snapshot's index and drawn `enlarge`
/// times its size (1: true scale); `attrs` is added to every polygon. Returns how many were
/// drawn as dashed outlines ([`shared_at_other_times`], decided at true scale).
#[allow(clippy::too_many_arguments)] // the drawing's parts are independent inputs
fn footprints(
    h: &mut String,
    tv: &TopView,
    line: &ReferenceLine,
    snaps: &[f64],
    fade: &dyn Fn(usize) -> f64,
    px: &dyn Fn(f64, f64) -> (f64, f64),
    attrs: &str,
    enlarge: f64,
) -> anyhow::Result<usize> {
    // (vehicle: 0 the host, 1 + i actor i; snapshot; footprint; paint; opacity)
    let mut items: Vec<(usize, Option<usize>, Footprint)> = Vec::new();
    let mut paints: Vec<((&str, &str), f64)> = Vec::new();
    for (i, a) in tv.actors.iter().enumerate() {
        let Paint { fill, stroke, .. } = actor_paint(i);
        if is_parked(a) {
            items.push((1 + i, None, actor_footprint(line, a, snaps[0])));
            paints.push(((fill, stroke), 1.0));
            continue;
        }
        for (j, &t) in snaps.iter().enumerate() {
            items.push((1 + i, Some(j), actor_footprint(line, a, t)));
            paints.push(((fill, stroke), fade(j)));
        }
    }
    for (j, &t) in snaps.iter().enumerate() {
        let x = state_at(&tv.t, &tv.actual, t);
        items.push((0, Some(j), host_footprint(&tv.host, &x)));
        paints.push(((HOST_PAINT.fill, HOST_PAINT.stroke), fade(j)));
    }
    let ghost = shared_at_other_times(&items);
    for (((_, _, fp), (paint, op)), &ghost) in items.iter().zip(&paints).zip(&ghost) {
        let fp = enlarged(*fp, enlarge);
        if ghost {
            writeln!(
                h,
                "<polygon points=\"{}\" fill=\"none\" stroke=\"{}\" stroke-opacity=\"{}\" \
                 stroke-dasharray=\"4 3\"{attrs}/>",
                polygon(&fp, px),
                paint.1,
                fmt_fixed(*op, 2)
            )?;
        } else {
            writeln!(
                h,
                "<polygon points=\"{}\" fill=\"{}\" fill-opacity=\"{}\" stroke=\"{}\" \
                 stroke-opacity=\"{}\"{attrs}/>",
                polygon(&fp, px),
                paint.0,
                fmt_fixed(0.75 * op, 2),
                paint.1,
                fmt_fixed(*op, 2)
            )?;
        }
    }
    Ok(ghost.iter().filter(|&&g| g).count())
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

pub(super) fn static_top_view(h: &mut String, tv: &TopView) -> anyhow::Result<()> {
    let road = &tv.road;
    let line = road.reference_line();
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
            for (s, _) in actor_footprint(&line, a, t).corners() {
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
    let mut ghosts = 0;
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
        ghosts += footprints(h, tv, &line, &snaps, &fade, &to_px, "", 1.0)?;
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
                let c = actor_footprint(&line, a, snaps[0]).center;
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
                let c = actor_footprint(&line, a, t).center;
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
         this scale cannot show: see the tracking-error figure.{}</figcaption>\n</figure>",
        if strips == 1 { "" } else { "s" },
        fmt_fixed(strip_len, 0),
        times.join(", "),
        if ghosts > 0 { GHOST_CAPTION } else { "" }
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

/// Largest height of the world overview's drawing, px (a tall region is scaled down).
const WORLD_MAX_H_PX: f64 = 760.0;
/// Margin around the driven region in the world overview (m).
const WORLD_MARGIN_M: f64 = 6.0;
/// Road drawn beyond the driven stations on each side in the world overview (m).
const WORLD_ROAD_EXTRA_M: f64 = 40.0;
/// Station step of the road polylines of the world overview (m): on R = 100 m the chord
/// of a 1 m step is 1.25 mm off the arc.
const WORLD_ROAD_STEP_M: f64 = 1.0;

fn points_attr(pts: &[(f64, f64)]) -> String {
    let mut p = String::new();
    for (k, q) in pts.iter().enumerate() {
        if k > 0 {
            p.push(' ');
        }
        let _ = write!(p, "{},{}", fmt_fixed(q.0, 1), fmt_fixed(q.1, 1));
    }
    p
}

/// The world overview of a curved road: the road edges and lane lines as world polylines,
/// the footprints at the snapshot times and the three rear-axle paths, to true scale and
/// fitted to the driven region (x to the right, y up).
pub(super) fn world_view(h: &mut String, tv: &TopView) -> anyhow::Result<()> {
    let road = &tv.road;
    let line = road.reference_line();
    let n = tv.t.len();
    let (t_first, t_last) = (tv.t[0], tv.t[n - 1]);
    let tol = if n > 1 {
        (tv.t[n - 1] - tv.t[n - 2]) * 1.5
    } else {
        0.0
    };
    let snaps = snapshot_times(t_first, t_last, tol);
    let planned = planned_in_run(tv);

    // The driven region: host footprints of the run and the actors at the snapshots.
    let (mut x_lo, mut x_hi, mut y_lo, mut y_hi) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    let (mut st_lo, mut st_hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut take = |x: f64, y: f64| {
        if x.is_finite() && y.is_finite() {
            x_lo = x_lo.min(x);
            x_hi = x_hi.max(x);
            y_lo = y_lo.min(y);
            y_hi = y_hi.max(y);
            let (s, _) = line.to_frenet(x, y);
            st_lo = st_lo.min(s);
            st_hi = st_hi.max(s);
        }
    };
    for x in tv.actual.iter().chain(&planned) {
        for (px, py) in host_footprint(&tv.host, x).corners() {
            take(px, py);
        }
    }
    for a in &tv.actors {
        for &t in &snaps {
            for (px, py) in actor_footprint(&line, a, t).corners() {
                take(px, py);
            }
        }
    }
    if !(x_lo.is_finite() && y_lo.is_finite()) {
        bail!("top view: no finite positions to draw");
    }
    let (x_lo, x_hi) = (x_lo - WORLD_MARGIN_M, x_hi + WORLD_MARGIN_M);
    let (y_lo, y_hi) = (y_lo - WORLD_MARGIN_M, y_hi + WORLD_MARGIN_M);
    let plot_w = VIEW_W_PX - VIEW_LEFT_PX - VIEW_RIGHT_PX;
    let ppm = (plot_w / (x_hi - x_lo)).min(WORLD_MAX_H_PX / (y_hi - y_lo));
    let (w_px, h_px) = ((x_hi - x_lo) * ppm, (y_hi - y_lo) * ppm);
    let left = VIEW_LEFT_PX + 0.5 * (plot_w - w_px);
    let top = LEGEND_H_PX;
    let total_h = top + h_px + TICKS_H_PX + 8.0;
    let px = |x: f64, y: f64| (left + (x - x_lo) * ppm, top + (y_hi - y) * ppm);

    h.push_str("<figure>\n");
    writeln!(
        h,
        "<svg viewBox=\"0 0 {} {}\" width=\"{}\" role=\"img\" aria-label=\"world top view\" \
         font-family=\"system-ui,'DejaVu Sans',Arial,sans-serif\" font-size=\"12\">",
        fmt_fixed(VIEW_W_PX, 0),
        fmt_fixed(total_h, 0),
        fmt_fixed(VIEW_W_PX, 0)
    )?;
    legend(h, tv)?;
    writeln!(
        h,
        "<clipPath id=\"mpt-wv-clip\"><rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\"/></clipPath>\
         <rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"#eef2e8\"/>\
         <g clip-path=\"url(#mpt-wv-clip)\">",
        fmt_fixed(left, 1),
        fmt_fixed(top, 1),
        fmt_fixed(w_px, 1),
        fmt_fixed(h_px, 1),
        fmt_fixed(left, 1),
        fmt_fixed(top, 1),
        fmt_fixed(w_px, 1),
        fmt_fixed(h_px, 1)
    )?;
    let bounds = road.boundary_polylines(
        st_lo - WORLD_ROAD_EXTRA_M,
        st_hi + WORLD_ROAD_EXTRA_M,
        WORLD_ROAD_STEP_M,
    );
    let to_px = |pl: &[(f64, f64)]| -> Vec<(f64, f64)> {
        let p: Vec<(f64, f64)> = pl.iter().map(|&(x, y)| px(x, y)).collect();
        simplify(&p, SIMPLIFY_PX)
    };
    if let (Some(right), Some(left_edge)) = (bounds.first(), bounds.last()) {
        // The road surface: the right edge out, the left edge back.
        let mut surface: Vec<(f64, f64)> = right.clone();
        surface.extend(left_edge.iter().rev());
        writeln!(
            h,
            "<polygon points=\"{}\" fill=\"#e4e4e4\"/>",
            points_attr(&to_px(&surface))
        )?;
    }
    for (i, pl) in bounds.iter().enumerate() {
        let edge = i == 0 || i + 1 == bounds.len();
        let style = if edge {
            "stroke=\"#222\" stroke-width=\"2\"".to_owned()
        } else {
            format!(
                "stroke=\"#555\" stroke-width=\"1.5\" stroke-dasharray=\"{} {}\"",
                fmt_fixed((3.0 * ppm).max(1.0), 1),
                fmt_fixed((9.0 * ppm).max(2.0), 1)
            )
        };
        writeln!(
            h,
            "<polyline points=\"{}\" fill=\"none\" {style}/>",
            points_attr(&to_px(pl))
        )?;
    }
    let fade = |k: usize| {
        if snaps.len() > 1 {
            0.3 + 0.7 * k as f64 / (snaps.len() - 1) as f64
        } else {
            1.0
        }
    };
    let enlarge = (WORLD_MIN_HOST_PX / (tv.host.length * ppm)).max(1.0);
    let ghosts = footprints(
        h,
        tv,
        &line,
        &snaps,
        &fade,
        &px,
        " stroke-width=\"1\"",
        enlarge,
    )?;
    for (xs, (_, color, dash), width) in [
        (&planned, PATH_PLANNED, 1.6),
        (&tv.nominal, PATH_NOMINAL, 2.0),
        (&tv.actual, PATH_ACTUAL, 1.4),
    ] {
        let pts: Vec<(f64, f64)> = xs.iter().map(|x| px(x[idx::S], x[idx::Y])).collect();
        if pts.len() > 1 {
            writeln!(
                h,
                "<polyline points=\"{}\" fill=\"none\" stroke=\"{color}\" stroke-width=\"{width}\"{}/>",
                points_attr(&simplify(&pts, SIMPLIFY_PX)),
                dash_attr(dash)
            )?;
        }
    }
    h.push_str("</g>\n");
    // Frame and a scale bar.
    writeln!(
        h,
        "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#888\"/>",
        fmt_fixed(left, 1),
        fmt_fixed(top, 1),
        fmt_fixed(w_px, 1),
        fmt_fixed(h_px, 1)
    )?;
    let bar = tick_step(x_hi - x_lo, 6.0);
    let (bx, by) = (left, top + h_px + 14.0);
    writeln!(
        h,
        "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#333\" stroke-width=\"2\"/>\
         <text x=\"{}\" y=\"{}\" fill=\"#333\">{} m</text>",
        fmt_fixed(bx, 1),
        fmt_fixed(by, 1),
        fmt_fixed(bx + bar * ppm, 1),
        fmt_fixed(by, 1),
        fmt_fixed(bx + bar * ppm + 6.0, 1),
        fmt_fixed(by + 4.0, 1),
        fmt_fixed(bar, 0)
    )?;
    h.push_str("</svg>\n");
    let times: Vec<String> = snaps.iter().map(|&t| fmt_fixed(t, 1)).collect();
    writeln!(
        h,
        "<figcaption><b>World top view</b> to true scale (x to the right, y up), fitted to the \
         driven region: the road edges (solid) and lane lines (dashed) of the curved road, \
         footprints of the host and the actors at t = {} s, older ones fainter{}, and the \
         planned, nominal and actual rear-axle paths.{}</figcaption>\n</figure>",
        times.join(", "),
        if enlarge > 1.0 {
            format!(
                " (drawn {}× their size to be seen; the straightened view is to true scale)",
                fmt_fixed(enlarge, 1)
            )
        } else {
            String::new()
        },
        if ghosts > 0 { GHOST_CAPTION } else { "" }
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn car(s: f64, y: f64) -> Footprint {
        Footprint {
            center: (s, y),
            heading: 0.0,
            length: 4.6,
            width: 1.8,
        }
    }

    #[test]
    fn report_dashes_footprints_that_share_a_place_only_at_different_times() {
        // Vehicles 0 and 1 on the same place at snapshots 0 and 1: not together, dashed.
        let items = [(0, Some(0), car(10.0, 0.0)), (1, Some(1), car(12.0, 0.5))];
        assert_eq!(shared_at_other_times(&items), vec![true, true]);
        // At the same snapshot it is a collision: filled.
        let items = [(0, Some(1), car(10.0, 0.0)), (1, Some(1), car(12.0, 0.5))];
        assert_eq!(shared_at_other_times(&items), vec![false, false]);
        // A parked actor is there at every time: filled.
        let items = [(0, Some(3), car(10.0, 0.0)), (1, None, car(12.0, 0.5))];
        assert_eq!(shared_at_other_times(&items), vec![false, false]);
        // A vehicle's own successive footprints may overlap; apart (4.6 m + 1 cm) no dash.
        let items = [
            (0, Some(0), car(10.0, 0.0)),
            (0, Some(1), car(12.0, 0.0)),
            (1, Some(0), car(16.61, 0.0)),
        ];
        assert_eq!(shared_at_other_times(&items), vec![false, false, false]);
        // Touching counts as the same place (distance 0).
        let items = [(0, Some(0), car(10.0, 0.0)), (1, Some(1), car(14.6, 0.0))];
        assert_eq!(shared_at_other_times(&items), vec![true, true]);
    }

    #[test]
    fn report_enlarges_about_the_centre() {
        let fp = enlarged(car(10.0, 2.0), 3.0);
        assert_eq!((fp.center, fp.heading), ((10.0, 2.0), 0.0));
        assert_eq!((fp.length, fp.width), (3.0 * 4.6, 3.0 * 1.8));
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
}
