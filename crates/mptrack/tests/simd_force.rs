//! `kernels::force` switches the level the solvers use, and refuses one the CPU lacks. In
//! its own test binary with a single test: forcing is process-wide state, which the
//! library's unit tests (on parallel threads) must not touch.

use mptrack::kernels::{self, SimdLevel};
use mptrack::lqr::{Gain, LqrSettings, Tvlqr};
use mptrack::model::KinematicParams;
use mptrack::test_support::curving_nominal;

/// The gains of one TVLQR pass about a curving nominal in the path frame (250 steps).
fn gains() -> Vec<Gain> {
    let settings = LqrSettings::default();
    let n = 250;
    let mut lqr = Tvlqr::new(&settings, KinematicParams::default(), n).expect("settings");
    let (x, u, curv) = curving_nominal(settings.dt, n);
    assert!(lqr.update_on_path(&x, &u, Some(&curv)).is_updated());
    lqr.gains().to_vec()
}

/// Levels differ in rounding only: the bound of the library's dense-recursion test
/// (`lqr::tests::EQUIVALENCE_TOL`: 250 steps times a weight spread of 5e4 times eps),
/// relative to the largest gain.
const LEVEL_TOL: f64 = 250.0 * 5e4 * f64::EPSILON;

#[test]
fn force_switches_the_solvers_level_and_refuses_what_the_cpu_lacks() {
    let detected = kernels::detected();
    assert_eq!(kernels::level(), detected);
    let reference = gains();
    let scale = reference.iter().map(|k| k.amax()).fold(0.0, f64::max);
    let mut bitwise_equal = Vec::new();
    for level in kernels::available() {
        kernels::force(level).expect("an available level");
        assert_eq!(kernels::level(), level);
        let g = gains();
        let same = g.iter().zip(&reference).all(|(a, b)| {
            a.iter()
                .zip(b.iter())
                .all(|(x, y)| x.to_bits() == y.to_bits())
        });
        bitwise_equal.push((level, same));
        for (a, b) in g.iter().zip(&reference) {
            assert!((a - b).amax() <= LEVEL_TOL * scale, "{level}");
        }
    }
    // The forced level really ran: on x86-64 without FMA in the target, the portable pass
    // does not fuse while the detected AVX levels do, so their gains differ in rounding.
    if !cfg!(target_feature = "fma") && detected != SimdLevel::Portable {
        assert!(
            bitwise_equal.contains(&(SimdLevel::Portable, false)),
            "{bitwise_equal:?}"
        );
    }
    kernels::unforce();
    assert_eq!(kernels::level(), detected);
    for &level in SimdLevel::ALL {
        if !level.is_supported() {
            let e = kernels::force(level).unwrap_err();
            assert!(e.to_string().contains(level.name()), "{e}");
            assert_eq!(kernels::level(), detected);
        }
    }
    assert!(kernels::force_named("sse2").is_err());
    assert_eq!(kernels::level(), detected);
    // The value of `MPTRACK_SIMD` as a program hands it over.
    let forced = kernels::force_from_env(|_| Some("portable".into()));
    assert_eq!(forced, Ok(Some(SimdLevel::Portable)));
    assert_eq!(kernels::level(), SimdLevel::Portable);
    kernels::unforce();
}
