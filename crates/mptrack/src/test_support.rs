//! Data shared by the tests, benchmarks and examples of the workspace (hidden from the
//! documentation; not part of the API).

use crate::model::{Input, State};

/// The TVLQR's test nominal in the path frame: `n + 1` states at the feedback interval
/// `dt` \[s\] about a curving, accelerating path (`s = 15 t`, `y = 0.5 sin(0.7 t)`, speed
/// `15 + 0.3 t`, so that `A_fb(k)` has all its nonzeros and changes every step), `n`
/// inputs `(0.01 rad, 0.1 m/s^2)` and `n` curvatures `(kappa, d kappa / d sigma)` =
/// `(0.01 + 1e-4 k, 1e-4)`, for [`crate::lqr::Tvlqr::update_on_path`].
#[allow(clippy::type_complexity)]
pub fn curving_nominal(dt: f64, n: usize) -> (Vec<State>, Vec<Input>, Vec<(f64, f64)>) {
    let x = (0..=n)
        .map(|k| {
            let t = k as f64 * dt;
            State::new(
                15.0 * t,
                0.5 * (0.7 * t).sin(),
                0.05 * (0.7 * t).cos(),
                0.02 * (0.5 * t).sin(),
                15.0 + 0.3 * t,
                0.1,
            )
        })
        .collect();
    let u = vec![Input::new(0.01, 0.1); n];
    let curvature = (0..n).map(|k| (0.01 + 1e-4 * k as f64, 1e-4)).collect();
    (x, u, curvature)
}
