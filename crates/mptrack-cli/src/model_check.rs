//! `mptrack model-check`: the model verification figure of Sec. II.B.

use std::path::Path;

use anyhow::Result;
use mptrack::model::{KinematicParams, State, idx};
use mptrack::model_check::{ModelCheck, ModelCheckSettings};

use crate::io;
use crate::plot::{Figure, LineStyle, Panel, Series};

/// Runs the experiment, writes `model_check.csv` and the plot, prints the deviations.
pub fn run(params: &KinematicParams, out: &Path) -> Result<()> {
    let s = ModelCheckSettings::default();
    let mc = ModelCheck::run(params, &s);
    io::ensure_dir(out)?;
    let mut header = vec!["t".to_string()];
    for pre in ["baseline", "euler", "ltv"] {
        for n in idx::NAMES {
            header.push(format!("{pre}_{n}"));
        }
    }
    let h: Vec<&str> = header.iter().map(String::as_str).collect();
    io::write_csv(
        &out.join("model_check.csv"),
        &h,
        (0..mc.t.len()).map(|k| {
            let mut r = vec![mc.t[k]];
            r.extend(mc.baseline[k].iter());
            r.extend(mc.euler[k].iter());
            r.extend(mc.ltv[k].iter());
            r
        }),
    )?;
    let col = |x: &[State], i: usize| -> Vec<f64> { x.iter().map(|v| v[i]).collect() };
    let trio = |title: &str, xl: &str, yl: &str, xi: Option<usize>, yi: usize| {
        let mut p = Panel::new(title, xl, yl);
        for (name, traj, style, c) in [
            (
                "baseline (adaptive RK 5(4))",
                &mc.baseline,
                LineStyle::Solid,
                3usize,
            ),
            ("Euler of eq. 2", &mc.euler, LineStyle::Dashed, 0),
            ("LTV eq. 3", &mc.ltv, LineStyle::DashDot, 2),
        ] {
            let x = match xi {
                Some(i) => col(traj, i),
                None => mc.t.clone(),
            };
            p.series.push(
                Series::new(name, x, col(traj, yi))
                    .with_style(style)
                    .with_color(c),
            );
        }
        p
    };
    let fig = Figure::new(vec![
        trio("Path", "s [m]", "y [m]", Some(idx::S), idx::Y),
        trio("Heading", "t [s]", "theta [rad]", None, idx::THETA),
        trio("Speed", "t [s]", "v [m/s]", None, idx::V),
    ]);
    crate::plot::write_figure(&fig, &out.join("model_check"))?;
    println!(
        "model check: x(0) = [0, 0, 0, 0, 20, 0], delta_in = 0.2 cos(2 pi t/5), alpha_in = 2 cos(pi t/5), dt = {} s, beta = {}",
        s.dt, s.beta
    );
    println!("largest deviation from the baseline   position [m]   heading [rad]   speed [m/s]");
    for (name, traj) in [
        ("explicit Euler of eq. 2", &mc.euler),
        ("LTV model of eq. 3", &mc.ltv),
    ] {
        let d = mc.deviation(traj);
        println!(
            "  {name:<34} {:>12.4e} {:>15.4e} {:>13.4e}",
            d.position, d.heading, d.speed
        );
    }
    println!("wrote {}", out.display());
    Ok(())
}
