//! The road scene of a run ([`TopView`]) and what both top views share: validation,
//! interpolation, snapshot times, vehicle paints and path styles, the scene table.

use std::fmt::Write as _;

use anyhow::bail;
use mptrack::model::{State, idx};
use mptrack_sim::road::{Actor, HostParams, RoadParams};

use super::format::{esc, fmt_fixed, fmt_plain};

/// The road scene over the run.
pub struct TopView {
    /// Road.
    pub road: RoadParams,
    /// Actors (their world footprints at time t come from
    /// `mptrack_sim::road::actor_footprint`).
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

/// Most intervals between footprint snapshots in the static top view (so at most 7
/// snapshots: t = 0, 3, ..., 15 s on a 15 s run).
pub const MAX_SNAPSHOT_INTERVALS: f64 = 6.0;

/// How a vehicle is drawn: fill, outline, and the text colour of its labels (on white
/// in the static view, on the fill in the animation).
#[derive(Clone, Copy)]
pub(super) struct Paint {
    pub(super) fill: &'static str,
    pub(super) stroke: &'static str,
    /// Labels on white (a dark shade of the fill, readable).
    pub(super) text: &'static str,
    /// Text drawn on the fill.
    pub(super) on_fill: &'static str,
}

/// The host: the grey sedan of the paper's screenshots.
pub(super) const HOST_PAINT: Paint = Paint {
    fill: "#a6a6a6",
    stroke: "#2b2b2b",
    text: "#333333",
    on_fill: "#111111",
};
/// Actors in order: the blue van and the yellow sedan of the screenshots, then others.
pub(super) const ACTOR_PAINTS: [Paint; 6] = [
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
pub(super) const PATH_PLANNED: (&str, &str, &str) =
    ("planned (planner reference)", "#111111", "7 5");
pub(super) const PATH_NOMINAL: (&str, &str, &str) =
    ("nominal (trajectory optimization)", "#1b9e77", "2 3");
pub(super) const PATH_ACTUAL: (&str, &str, &str) = ("actual (plant)", "#d62728", "");

/// The paint of actor `i` in scenario order (the six paints repeat).
pub(super) fn actor_paint(i: usize) -> Paint {
    ACTOR_PAINTS[i % ACTOR_PAINTS.len()]
}

/// `Err` on an inconsistent scene: a road without lanes, vectors of different lengths,
/// non-finite or decreasing times.
pub(super) fn validate_top_view(tv: &TopView) -> anyhow::Result<()> {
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
pub(super) fn state_at(ts: &[f64], xs: &[State], t: f64) -> State {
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
pub(super) fn snapshot_times(t_first: f64, t_last: f64, tol: f64) -> Vec<f64> {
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
pub(super) fn is_parked(a: &Actor) -> bool {
    a.trajectory.is_empty() && a.speed.abs() < 1e-9
}

/// Sampling interval of the actors' road-frame trajectories in a straightened scene (s).
pub const STRAIGHTENED_DT: f64 = 0.1;

/// The scene of a curved road in its road frame, "straightened": every world state mapped
/// to `(s, y, theta - phi(s))` on the reference line, every moving actor replaced by its
/// road-frame trajectory sampled every [`STRAIGHTENED_DT`] over the run (parked actors keep
/// their road-frame pose), on the straight road of the same lanes. A straight road's scene
/// is returned as it is.
pub fn straightened(tv: &TopView) -> TopView {
    let line = tv.road.reference_line();
    let road = RoadParams {
        origin: [0.0; 3],
        segments: Vec::new(),
        points: Vec::new(),
        ..tv.road.clone()
    };
    let to_road = |x: &State| {
        let (s, y) = line.to_frenet(x[idx::S], x[idx::Y]);
        let mut r = *x;
        r[idx::S] = s;
        r[idx::Y] = y;
        r[idx::THETA] = x[idx::THETA] - line.heading_at(s);
        r
    };
    let (t0, t1) = match (tv.t.first(), tv.t.last()) {
        (Some(a), Some(b)) => (*a, *b),
        _ => (0.0, 0.0),
    };
    let n = (((t1 - t0) / STRAIGHTENED_DT).ceil().max(0.0) as usize).min(1_000_000);
    let actors = tv
        .actors
        .iter()
        .map(|a| {
            if is_parked(a) {
                return a.clone();
            }
            let traj = (0..=n)
                .map(|k| {
                    let t = (t0 + k as f64 * STRAIGHTENED_DT).min(t1);
                    let fp = a.footprint_at(&line, t);
                    let (s, y) = line.to_frenet(fp.center.0, fp.center.1);
                    let v = a.speed_along_road_at(&line, t);
                    [t, s, y, fp.heading - line.heading_at(s), v]
                })
                .collect::<Vec<_>>();
            let mut traj: Vec<[f64; 5]> = traj;
            traj.dedup_by(|b, a| b[0] <= a[0]);
            Actor {
                trajectory: traj,
                s: f64::NAN,
                y: f64::NAN,
                heading: 0.0,
                speed: 0.0,
                ..a.clone()
            }
        })
        .collect();
    TopView {
        road,
        actors,
        host: tv.host,
        t: tv.t.clone(),
        actual: tv.actual.iter().map(to_road).collect(),
        nominal: tv.nominal.iter().map(to_road).collect(),
        planned_t: tv.planned_t.clone(),
        planned: tv.planned.iter().map(to_road).collect(),
    }
}

/// A time label: `"3 s"`, `"7.5 s"` (rounded to 0.1 s).
pub(super) fn time_label(t: f64) -> String {
    format!("{} s", fmt_fixed(t, 1))
}

/// The road and host sentence and the table of the actors.
pub(super) fn scene_table(h: &mut String, tv: &TopView) -> anyhow::Result<()> {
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
    if !road.is_default_geometry() {
        let line = road.reference_line();
        let k = line.max_abs_curvature(0.0, line.length());
        writeln!(
            h,
            "<p>The road is curved: its reference line (the right edge) has {} m of {}; \
             tightest radius {} m. Positions s, y are station and offset on it.</p>",
            fmt_fixed(line.length(), 1),
            if road.points.is_empty() {
                "lines, arcs and clothoids"
            } else {
                "a smoothed polyline"
            },
            if k > 0.0 {
                fmt_fixed(1.0 / k, 1)
            } else {
                "∞".to_owned()
            }
        )?;
    }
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
        if !a.trajectory.is_empty() {
            let r0 = a.trajectory[0];
            writeln!(
                h,
                "<tr><td><span style=\"color:{}\">■</span> {}</td><td class=\"num\">{} × {}</td>\
                 <td colspan=\"5\">given trajectory of {} rows from t = {} s at x = {} m, y = {} m (world)</td></tr>",
                actor_paint(i).fill,
                esc(&a.name),
                fmt_plain(a.length),
                fmt_plain(a.width),
                a.trajectory.len(),
                fmt_plain(r0[0]),
                fmt_plain(r0[1]),
                fmt_plain(r0[2]),
            )?;
            continue;
        }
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
