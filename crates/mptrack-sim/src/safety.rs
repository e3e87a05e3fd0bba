//! Safety metrics of a run on a road: clearances to every actor, time headway, overlap.
//!
//! For the host at the world state `x(t)` and each actor `j` at its predicted pose at `t`:
//! `d_j = min_t dist(F_host(x(t)), F_j(t))`, the smallest Euclidean distance between the
//! two world footprint rectangles (0 when they overlap), and the time headway
//! `h(t) = g_lead(t) / v(t)` to the nearest actor ahead in the lanes the host occupies, the
//! lanes and the gap in the road frame (the Frenet coordinates of the footprints' corners,
//! see [`crate::road`]). `min_time_headway_settled` takes the minimum only over the times the
//! host's footprint lies within one lane (outside lane changes), where the headway rule
//! applies.

use serde::Serialize;

use crate::road::{Actor, HostParams, Road, RoadParams, distance, time_headway};
use mptrack::model::State;

/// Margin on the circumcircle bound of a footprint distance \[m\] (absolute, and relative
/// to the centres' distance): the bound and the exact distance each carry a few dozen
/// roundings of coordinates (relative 2^-52 each, ~1e-14 m at 100 m), far below it.
const BOUND_MARGIN: f64 = 1e-9;

/// Safety metrics (`"safety"` in `metrics.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SafetyMetrics {
    /// Smallest footprint distance to each actor over the run \[m\], by actor name.
    pub min_distance: std::collections::BTreeMap<String, f64>,
    /// Smallest time headway over the run \[s\]; `None` (the key left out of
    /// `metrics.json`) when no actor ever leads.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_time_headway: Option<f64>,
    /// Smallest time headway while the host is within one lane \[s\]; `None` (left out)
    /// when no actor leads while the host is in one lane.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_time_headway_settled: Option<f64>,
    /// Whether the host's footprint overlapped an actor's at any logged time.
    pub overlap: bool,
}

/// Evaluates the metrics over `(t, x)` samples of the host's actual (world) trajectory on a
/// validated road.
pub fn evaluate<'a>(
    samples: impl IntoIterator<Item = (f64, &'a State)>,
    road: &RoadParams,
    host: &HostParams,
    actors: &[Actor],
) -> SafetyMetrics {
    let mut min_d = vec![f64::INFINITY; actors.len()];
    let mut h_all = f64::INFINITY;
    let mut h_settled = f64::INFINITY;
    let road = &Road::from_validated(road);
    for (t, x) in samples {
        let fp = host.footprint(x);
        let r_host = fp.circumradius();
        for (j, a) in actors.iter().enumerate() {
            let fa = a.footprint_at(&road.line, t);
            // The footprints lie in their circumscribed circles, so their distance is at
            // least the centres' distance minus both radii: when that bound (less a margin
            // far above its rounding) already exceeds the minimum so far, the exact distance
            // cannot lower it, and the minimum is the same bit for bit without it.
            let c = (fp.center.0 - fa.center.0).hypot(fp.center.1 - fa.center.1);
            let bound = c - r_host - fa.circumradius();
            if bound - (BOUND_MARGIN + BOUND_MARGIN * c) > min_d[j] {
                continue;
            }
            min_d[j] = min_d[j].min(distance(&fp, &fa));
        }
        let h = time_headway(x, host, actors, t, road);
        h_all = h_all.min(h);
        if road
            .lanes_of(&fp)
            .is_some_and(|span| span.first == span.last)
        {
            h_settled = h_settled.min(h);
        }
    }
    let finite = |h: f64| if h.is_finite() { Some(h) } else { None };
    SafetyMetrics {
        overlap: min_d.iter().any(|d| *d <= 0.0),
        min_distance: actors
            .iter()
            .zip(&min_d)
            .map(|(a, d)| (a.name.clone(), *d))
            .collect(),
        min_time_headway: finite(h_all),
        min_time_headway_settled: finite(h_settled),
    }
}
