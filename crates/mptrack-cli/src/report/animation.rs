//! The animated top view: the road in metres (y negated), the vehicles placed by a small
//! player script (`assets/report.js`) from 10 Hz data embedded as JSON.

use std::fmt::Write as _;

use mptrack::model::{State, idx};
use mptrack_sim::road::{actor_footprint, host_footprint};
use serde_json::{Value, json};

use super::format::{esc, fmt_fixed, fmt_plain};
use super::scene::{PATH_ACTUAL, Paint, TopView, actor_paint};

/// Width of the camera window of the animated top view (m).
pub const ANIM_WINDOW_M: f64 = 80.0;
/// Sampling interval of the animation data (s) (10 Hz; the player interpolates between).
pub const ANIM_DT: f64 = 0.1;
/// Lateral window of the animation beyond the left road edge (m).
const ANIM_VERGE_LEFT_M: f64 = 1.2;
/// ... and beyond the right road edge, room for the s tick labels (m).
const ANIM_VERGE_RIGHT_M: f64 = 2.2;
/// Where the host sits in the animation window, as a fraction of its width from the left
/// (a little behind the middle, so more of the road ahead is visible).
const ANIM_HOST_AT: f64 = 0.4;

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
pub(super) fn anim_data(tv: &TopView) -> Value {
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
    let line = tv.road.reference_line();
    let actors: Vec<Value> = tv
        .actors
        .iter()
        .map(|a| {
            if a.trajectory.is_empty() {
                return json!({
                    "name": a.name, "l": a.length, "w": a.width, "s": a.s, "y": a.y,
                    "psi": a.heading, "v": a.speed
                });
            }
            // A given trajectory: its centre and heading at the host's sample times.
            let (mut ax, mut ay, mut ah) = (Vec::new(), Vec::new(), Vec::new());
            let mut prev: Option<f64> = None;
            for &i in &ids {
                let fp = actor_footprint(&line, a, tv.t[i]);
                let mut h = fp.heading;
                if let Some(p) = prev {
                    h = p + (h - p + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI;
                }
                prev = Some(h);
                ax.push(round_to(fp.center.0, 3));
                ay.push(round_to(fp.center.1, 3));
                ah.push(round_to(h, 5));
            }
            json!({
                "name": a.name, "l": a.length, "w": a.width, "cx": ax, "cy": ay, "th": ah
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
pub(super) fn script_json(v: &Value) -> String {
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

pub(super) fn animation(h: &mut String, tv: &TopView) -> anyhow::Result<()> {
    let road = &tv.road;
    let line = road.reference_line();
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
            let c = actor_footprint(&line, a, t).center;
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
    // s ticks every 10 m below the right edge; the player hides a label that the moving
    // window would cut (a clipped "-30 m" read "0 m").
    h.push_str("<g fill=\"#333\" font-size=\"1.05\" text-anchor=\"middle\">");
    let mut s = s_lo;
    while s <= s_hi + 1e-9 {
        write!(
            h,
            "<line x1=\"{x}\" y1=\"0\" x2=\"{x}\" y2=\"0.45\" stroke=\"#555\" stroke-width=\"0.08\"/>\
             <text class=\"mpt-anim-tick\" x=\"{x}\" y=\"1.6\">{x} m</text>",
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
const PLAYER_JS: &str = include_str!("../../assets/report.js");
