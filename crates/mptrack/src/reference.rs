//! Reference trajectories: the planner's `T_hat = {mu_0, ..., mu_N}` on a time grid.
//!
//! A reference holds strictly increasing times `t_k` \[s\] and full states
//! `x_hat_k = [s, y, theta, delta, v, alpha]`: the planner's `[s, y, theta, v]` augmented
//! with `delta = alpha = 0` (the equilibrium, as in the paper) unless the source gives them.
//! Headings are unwrapped on construction so that interpolation never jumps by 2 pi.
//! Sampling interpolates linearly between rows.

use serde::{Deserialize, Serialize};

use crate::error::{Error, ReferenceError};
use crate::model::{NX, State, idx};

/// Slack on the end times of a reference when checking coverage \[s\]: a window that ends
/// within a nanosecond of the last row is treated as covered (grid times are sums of dt).
pub const TIME_SLACK: f64 = 1e-9;

/// Most rows [`Reference::extended_to`] adds (a day at 0.1 s is 864 000).
pub const MAX_EXTENSION_ROWS: usize = 1_000_000;

/// Most rows of a reference (100 MB of states).
pub const MAX_ROWS: usize = 2_000_000;

/// Largest `|speed|` of a reference segment [m/s] (540 km/h, the road's cap). Found by
/// fuzzing: a segment at 1e238 m/s gave an infinite reference acceleration and a NaN log.
pub const MAX_SEGMENT_SPEED: f64 = 150.0;

/// A reference trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    t: Vec<f64>,
    x: Vec<State>,
    /// Path curvature at each row \[1/m\]: present when the states are in path coordinates
    /// (see [`crate::path::Path::frenet_reference`]).
    kappa: Option<Vec<f64>>,
}

/// A piecewise-constant segment of speed and steering (Sec. IV.A of the paper).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// Duration of the segment \[s\], > 0.
    pub duration: f64,
    /// Speed over the segment [m/s].
    pub speed: f64,
    /// Steering angle over the segment \[rad\], |steer| < pi/2.
    pub steer: f64,
}

/// The test trajectory of the paper (Sec. IV.A): five 1 s segments of (speed \[m/s\],
/// steering \[rad\]) = (20, 0), (22, 0.02), (22, -0.02), (20, 0), (18, 0.01), driven from
/// `s = y = theta = 0` ([`Reference::from_segments`]). The one copy that the paper's
/// scenario, the tests, the benchmarks and the examples use.
pub const PAPER_SEGMENTS: [Segment; 5] = [
    paper_segment(20.0, 0.0),
    paper_segment(22.0, 0.02),
    paper_segment(22.0, -0.02),
    paper_segment(20.0, 0.0),
    paper_segment(18.0, 0.01),
];

/// One 1 s segment of [`PAPER_SEGMENTS`].
const fn paper_segment(speed: f64, steer: f64) -> Segment {
    Segment {
        duration: 1.0,
        speed,
        steer,
    }
}

/// The path-frame errors of a state against a reference pose.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathErrors {
    /// Longitudinal error along the reference tangent \[m\] (positive ahead).
    pub lon: f64,
    /// Lateral error along the reference normal \[m\] (positive to the left).
    pub lat: f64,
    /// Heading error `theta - theta_ref`, wrapped to (-pi, pi] \[rad\].
    pub heading: f64,
    /// Speed error `v - v_ref` [m/s].
    pub speed: f64,
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut w = a.rem_euclid(two_pi);
    if w > std::f64::consts::PI {
        w -= two_pi;
    }
    w
}

impl Reference {
    /// A reference from times \[s\] and full states. Checks: at least two rows, equal
    /// lengths, finite values, strictly increasing times. Headings are unwrapped.
    pub fn new(t: Vec<f64>, mut x: Vec<State>) -> Result<Self, Error> {
        if t.len() != x.len() {
            return Err(Error::reference(format!(
                "{} times but {} states",
                t.len(),
                x.len()
            )));
        }
        if t.len() < 2 {
            return Err(Error::reference(format!(
                "needs at least 2 rows, got {}",
                t.len()
            )));
        }
        if t.len() > MAX_ROWS {
            return Err(Error::reference(format!(
                "at most {MAX_ROWS} rows, got {}",
                t.len()
            )));
        }
        for (k, tk) in t.iter().enumerate() {
            if !tk.is_finite() {
                return Err(ReferenceError::at(k + 1, "t", "t is not finite").into());
            }
            if k > 0 && *tk <= t[k - 1] {
                return Err(ReferenceError::at(
                    k + 1,
                    "t",
                    format!("t = {} does not increase (previous t = {})", tk, t[k - 1]),
                )
                .into());
            }
        }
        for (k, xk) in x.iter().enumerate() {
            if let Some(i) = (0..NX).find(|&i| !xk[i].is_finite()) {
                return Err(ReferenceError::at(
                    k + 1,
                    idx::NAMES[i],
                    format!("{} is not finite", idx::NAMES[i]),
                )
                .into());
            }
        }
        for k in 1..x.len() {
            let d = x[k][idx::THETA] - x[k - 1][idx::THETA];
            x[k][idx::THETA] = x[k - 1][idx::THETA] + wrap_angle(d);
        }
        Ok(Self { t, x, kappa: None })
    }

    /// The same reference marked as being in path coordinates, with the path curvature
    /// `kappa_k` \[1/m\] at each row. Errors on a length mismatch or a non-finite value.
    pub fn with_curvature(mut self, kappa: Vec<f64>) -> Result<Self, Error> {
        if kappa.len() != self.t.len() {
            return Err(Error::reference(format!(
                "{} curvatures for {} rows",
                kappa.len(),
                self.t.len()
            )));
        }
        if let Some(k) = kappa.iter().position(|v| !v.is_finite()) {
            return Err(ReferenceError::at(k + 1, "curvature", "curvature is not finite").into());
        }
        self.kappa = Some(kappa);
        Ok(self)
    }

    /// Whether the states are in path coordinates (the reference carries a curvature).
    pub fn is_path_frame(&self) -> bool {
        self.kappa.is_some()
    }

    /// The path curvature at time `t` \[1/m\] (interpolated like [`Reference::sample`]), and
    /// its slope along the arc length `d kappa / d sigma` \[1/m^2\] on the interval holding
    /// `t`; `None` for a reference in world coordinates.
    pub fn curvature(&self, t: f64) -> Option<(f64, f64)> {
        let kappa = self.kappa.as_ref()?;
        let n = self.t.len();
        let hi = self.t.partition_point(|&ti| ti <= t).clamp(1, n - 1);
        let lo = hi - 1;
        let w = ((t - self.t[lo]) / (self.t[hi] - self.t[lo])).clamp(0.0, 1.0);
        let ds = self.x[hi][idx::S] - self.x[lo][idx::S];
        let slope = if ds.abs() > 1e-9 {
            (kappa[hi] - kappa[lo]) / ds
        } else {
            0.0
        };
        Some((kappa[lo] + (kappa[hi] - kappa[lo]) * w, slope))
    }

    /// The reference of piecewise-constant speed and steering segments (Sec. IV.A),
    /// forward-simulated with the kinematic model (eq. 2a-c with `delta` held at `steer`,
    /// solved in closed form: arcs of curvature `tan(steer) / L`), sampled every `dt` from
    /// `t = 0` to the total duration. `start = [s, y, theta]`. At a segment boundary the
    /// row carries the new segment's speed.
    pub fn from_segments(
        start: [f64; 3],
        segments: &[Segment],
        dt: f64,
        wheelbase: f64,
    ) -> Result<Self, Error> {
        if segments.is_empty() {
            return Err(Error::reference("reference.segments is empty"));
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::reference(format!("dt must be positive, got {dt}")));
        }
        for (i, sg) in segments.iter().enumerate() {
            // Each field on its own, so that the message names the one that is wrong.
            let checks = [
                (
                    "duration",
                    sg.duration,
                    sg.duration.is_finite() && sg.duration > 0.0,
                    "must be finite and > 0 s".to_string(),
                ),
                (
                    "speed",
                    sg.speed,
                    sg.speed.is_finite() && sg.speed.abs() <= MAX_SEGMENT_SPEED,
                    format!("must be finite with |speed| <= {MAX_SEGMENT_SPEED} m/s"),
                ),
                (
                    "steer",
                    sg.steer,
                    sg.steer.is_finite() && sg.steer.abs() < std::f64::consts::FRAC_PI_2,
                    "must be finite with |steer| < pi/2 rad".to_string(),
                ),
            ];
            if let Some((name, v, _, rule)) = checks.iter().find(|c| !c.2) {
                return Err(Error::reference(format!(
                    "reference.segments[{i}].{name}: {rule}, got {v}"
                )));
            }
        }
        let total: f64 = segments.iter().map(|s| s.duration).sum();
        // Checked before allocating (found by fuzzing: durations of ~1e300 s overflowed the
        // row count and would have exhausted memory).
        let rows = (total / dt + 1e-6).floor() + 1.0;
        if rows.is_nan() || rows > MAX_ROWS as f64 {
            return Err(Error::reference(format!(
                "reference.segments last {total} s in all: {rows:.0} rows at dt = {dt} s, \
                 more than {MAX_ROWS}"
            )));
        }
        let n = rows as usize - 1;
        // Pose at the start of each segment.
        let mut starts = Vec::with_capacity(segments.len());
        let mut pose = start;
        let mut t0 = 0.0;
        for sg in segments {
            starts.push((t0, pose));
            pose = arc(pose, sg, wheelbase, sg.duration);
            t0 += sg.duration;
        }
        let mut t = Vec::with_capacity(n + 1);
        let mut x = Vec::with_capacity(n + 1);
        let mut seg = 0;
        for k in 0..=n {
            let tk = k as f64 * dt;
            while seg + 1 < segments.len() && tk >= starts[seg + 1].0 - 1e-9 {
                seg += 1;
            }
            let (ts, p0) = starts[seg];
            let p = arc(p0, &segments[seg], wheelbase, tk - ts);
            t.push(tk);
            x.push(State::new(p[0], p[1], p[2], 0.0, segments[seg].speed, 0.0));
        }
        Self::new(t, x)
    }

    /// Row times \[s\].
    pub fn times(&self) -> &[f64] {
        &self.t
    }

    /// Row states.
    pub fn states(&self) -> &[State] {
        &self.x
    }

    /// First time \[s\].
    pub fn t_start(&self) -> f64 {
        self.t[0]
    }

    /// Last time \[s\].
    pub fn t_end(&self) -> f64 {
        self.t[self.t.len() - 1]
    }

    /// The state at time `t`, linearly interpolated; clamped to the first and last rows
    /// outside the covered interval. A NaN `t` gives the first row (it is not after the
    /// start; found by fuzzing, where it underflowed the interval index).
    pub fn sample(&self, t: f64) -> State {
        let n = self.t.len();
        if t <= self.t[0] || t.is_nan() {
            return self.x[0];
        }
        if t >= self.t[n - 1] {
            return self.x[n - 1];
        }
        // First index with t_i > t.
        let hi = self.t.partition_point(|&ti| ti <= t);
        let lo = hi - 1;
        let w = (t - self.t[lo]) / (self.t[hi] - self.t[lo]);
        self.x[lo] + (self.x[hi] - self.x[lo]) * w
    }

    /// The reference at `t` with the lag states at rest (`delta = alpha = 0`): the default
    /// initial state of the optimizer and of the plant.
    pub fn rest_state(&self, t: f64) -> State {
        let mut x = self.sample(t);
        x[idx::DELTA] = 0.0;
        x[idx::ALPHA] = 0.0;
        x
    }

    /// Whether `[t0, t1]` is covered.
    pub fn covers(&self, t0: f64, t1: f64) -> bool {
        t0 >= self.t_start() - TIME_SLACK && t1 <= self.t_end() + TIME_SLACK
    }

    /// Fills `out[k] = x_hat(t0 + k dt)`, `k = 0..out.len()`. Errors if the window is not
    /// covered. Allocates nothing.
    pub fn window_into(&self, t0: f64, dt: f64, out: &mut [State]) -> Result<(), Error> {
        let t1 = t0 + dt * (out.len().saturating_sub(1)) as f64;
        if !self.covers(t0, t1) {
            return Err(Error::ReferenceTooShort {
                start: self.t_start(),
                end: self.t_end(),
                needed_start: t0,
                needed_end: t1,
            });
        }
        for (k, o) in out.iter_mut().enumerate() {
            *o = self.sample(t0 + dt * k as f64);
        }
        Ok(())
    }

    /// A copy extended at constant speed and heading (delta = alpha = 0) to `t_end`, in
    /// steps of `dt`. Returns the reference unchanged when it already covers `t_end`.
    /// Errors if `dt` or `t_end` is not finite and positive, or if the extension would
    /// need more than [`MAX_EXTENSION_ROWS`] rows.
    pub fn extended_to(&self, t_end: f64, dt: f64) -> Result<Reference, Error> {
        if !(dt.is_finite() && dt > 0.0 && t_end.is_finite()) {
            return Err(Error::reference(format!(
                "cannot extend to t = {t_end} s in steps of {dt} s (both must be finite, the step positive)"
            )));
        }
        if t_end <= self.t_end() + TIME_SLACK {
            return Ok(self.clone());
        }
        let rows = (t_end - self.t_end()) / dt;
        if rows > MAX_EXTENSION_ROWS as f64 {
            return Err(Error::reference(format!(
                "extending to t = {t_end} s in steps of {dt} s needs {rows:.0} rows, more than {MAX_EXTENSION_ROWS}"
            )));
        }
        let mut r = self.clone();
        let last = *r.x.last().expect("non-empty");
        let t_last = r.t_end();
        let (st, ct) = last[idx::THETA].sin_cos();
        let v = last[idx::V];
        let mut k = 1;
        loop {
            let tk = t_last + dt * k as f64;
            let tau = tk - t_last;
            let mut x = last;
            x[idx::S] += v * ct * tau;
            x[idx::Y] += v * st * tau;
            x[idx::DELTA] = 0.0;
            x[idx::ALPHA] = 0.0;
            r.t.push(tk);
            r.x.push(x);
            if let Some(kappa) = r.kappa.as_mut() {
                kappa.push(0.0);
            }
            if tk >= t_end - TIME_SLACK {
                break;
            }
            k += 1;
        }
        Ok(r)
    }

    /// Errors of `x` against the reference at time `t`, in the reference's path frame.
    pub fn path_errors(&self, t: f64, x: &State) -> PathErrors {
        let r = self.sample(t);
        path_errors(&r, x)
    }
}

/// Errors of `x` against the reference state `r`, in the path frame of `r`.
pub fn path_errors(r: &State, x: &State) -> PathErrors {
    let (st, ct) = r[idx::THETA].sin_cos();
    let ds = x[idx::S] - r[idx::S];
    let dy = x[idx::Y] - r[idx::Y];
    PathErrors {
        lon: ct * ds + st * dy,
        lat: -st * ds + ct * dy,
        heading: wrap_angle(x[idx::THETA] - r[idx::THETA]),
        speed: x[idx::V] - r[idx::V],
    }
}

/// Pose after driving `tau` seconds along a constant-curvature segment from `p`.
fn arc(p: [f64; 3], sg: &Segment, wheelbase: f64, tau: f64) -> [f64; 3] {
    let omega = sg.speed * sg.steer.tan() / wheelbase;
    let th1 = p[2] + omega * tau;
    if (omega * tau).abs() < 1e-9 {
        // Straight (or nearly): second-order expansion of the arc is exact to 1e-18.
        let thm = p[2] + 0.5 * omega * tau;
        return [
            p[0] + sg.speed * tau * thm.cos(),
            p[1] + sg.speed * tau * thm.sin(),
            th1,
        ];
    }
    let rad = sg.speed / omega;
    [
        p[0] + rad * (th1.sin() - p[2].sin()),
        p[1] - rad * (th1.cos() - p[2].cos()),
        th1,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Input, KinematicModel, KinematicParams, integrate::rk4_step};

    /// RK4 at 1 ms over 5 s of arcs: global error ~ (1e-3)^4 * 5 s * |f''''| << 1e-9 m.
    const ARC_TOL: f64 = 1e-8;

    fn paper_segments() -> Vec<Segment> {
        PAPER_SEGMENTS.to_vec()
    }

    #[test]
    fn segments_match_numerical_integration() {
        let p = KinematicParams::default();
        let r =
            Reference::from_segments([0.0, 0.0, 0.0], &paper_segments(), 0.1, p.wheelbase).unwrap();
        assert_eq!(r.times().len(), 51);
        // Independent computation: RK4 of eq. 2a-c at 1 ms with delta held at each steer
        // (the lag dynamics switched off by holding delta_in = delta and lambda = 0).
        let m = KinematicModel::new(KinematicParams {
            steer_lag: 1e-300,
            accel_lag: 1e-300,
            ..p
        });
        let mut x = State::zeros();
        for (i, sg) in paper_segments().iter().enumerate() {
            x[idx::DELTA] = sg.steer;
            x[idx::V] = sg.speed;
            for _ in 0..1000 {
                x = rk4_step(&m, &x, &Input::new(sg.steer, 0.0), 1e-3);
            }
            let row = &r.states()[10 * (i + 1)];
            if i < 4 {
                // Row at the boundary belongs to the next segment but the pose is continuous.
                for j in [idx::S, idx::Y, idx::THETA] {
                    assert!((row[j] - x[j]).abs() < ARC_TOL, "seg {i} comp {j}");
                }
            }
        }
        let last = r.states()[50];
        for j in [idx::S, idx::Y, idx::THETA] {
            assert!((last[j] - x[j]).abs() < ARC_TOL);
        }
        assert_eq!(r.states()[10][idx::V], 22.0);
    }

    #[test]
    fn heading_is_unwrapped_and_interpolated_without_jump() {
        let pi = std::f64::consts::PI;
        let mk = |th: f64| State::new(0.0, 0.0, th, 0.0, 1.0, 0.0);
        let r = Reference::new(vec![0.0, 1.0], vec![mk(pi - 0.1), mk(-pi + 0.1)]).unwrap();
        let mid = r.sample(0.5)[idx::THETA];
        assert!((mid - pi).abs() < 1e-12, "{mid}");
    }

    #[test]
    fn path_errors_in_rotated_frame() {
        let r = State::new(0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 10.0, 0.0);
        let x = State::new(-1.0, 2.0, std::f64::consts::FRAC_PI_2 + 0.1, 0.0, 11.0, 0.0);
        let e = path_errors(&r, &x);
        assert!((e.lon - 2.0).abs() < 1e-12 && (e.lat - 1.0).abs() < 1e-12);
        assert!((e.heading - 0.1).abs() < 1e-12 && (e.speed - 1.0).abs() < 1e-12);
    }

    #[test]
    fn window_too_short_is_an_error() {
        let r = Reference::from_segments([0.0; 3], &paper_segments(), 0.1, 2.8).unwrap();
        let mut out = vec![State::zeros(); 51];
        assert!(r.window_into(0.0, 0.1, &mut out).is_ok());
        assert!(r.window_into(0.1, 0.1, &mut out).is_err());
        let ext = r.extended_to(6.0, 0.1).unwrap();
        assert!(
            r.extended_to(6.0, 0.0).is_err(),
            "a zero step must not loop"
        );
        assert!(r.extended_to(1e9, 1e-3).is_err(), "the row cap must bite");
        assert!(ext.window_into(1.0, 0.1, &mut out).is_ok());
    }
}
