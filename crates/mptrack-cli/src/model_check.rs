//! `mptrack model-check`: the model verification figure of Sec. II.B, and the curve case
//! (the same comparison through the R = 100 m curve, with eq. 3 in both frames).

use std::path::Path;

use anyhow::Result;
use mptrack::model::{KinematicParams, State, idx};
use mptrack_sim::model_check::{CurveCheck, CurveCheckSettings, ModelCheck, ModelCheckSettings};

use crate::io;
use crate::plot::{Figure, LegendPosition, LineStyle, Panel, Series};

/// Runs the experiment and the curve case, writes `model_check.csv`, `model_check_curve.csv`
/// and their plots, prints the deviations.
pub fn run(params: &KinematicParams, out: &Path) -> Result<()> {
    straight(params, out)?;
    curve(params, out)?;
    println!("wrote {}", out.display());
    Ok(())
}

/// The paper's experiment: `model_check.csv` and `model_check.svg/.png`.
fn straight(params: &KinematicParams, out: &Path) -> Result<()> {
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
    Ok(())
}

/// Printed name, plot colour and line style of each approximation of the curve case, by
/// its CSV prefix.
fn curve_label(prefix: &str) -> (&'static str, usize, LineStyle) {
    match prefix {
        "euler" => ("explicit Euler of eq. 2", 0, LineStyle::Dashed),
        "ltv_world" => ("LTV eq. 3, world frame", 3, LineStyle::DashDot),
        "ltv_path" => ("LTV eq. 3, path frame", 2, LineStyle::Solid),
        "jacobian_world" => ("Jacobian stage, world frame", 4, LineStyle::Dashed),
        "jacobian_path" => ("Jacobian stage, path frame", 1, LineStyle::DashDot),
        _ => ("?", 7, LineStyle::Solid),
    }
}

/// The curve case: `model_check_curve.csv` and `model_check_curve.svg/.png`.
fn curve(params: &KinematicParams, out: &Path) -> Result<()> {
    let s = CurveCheckSettings::default();
    let cc = CurveCheck::run(params, &s)?;
    let approx = cc.approximations();
    let mut header = vec!["t".to_string(), "delta_in".into(), "kappa".into()];
    for pre in std::iter::once("baseline").chain(approx.iter().map(|(n, _)| *n)) {
        for n in idx::NAMES {
            header.push(format!("{pre}_{n}"));
        }
    }
    let h: Vec<&str> = header.iter().map(String::as_str).collect();
    io::write_csv(
        &out.join("model_check_curve.csv"),
        &h,
        (0..cc.t.len()).map(|k| {
            let mut r = vec![cc.t[k], cc.u[k][idx::DELTA_IN], cc.kappa[k]];
            r.extend(cc.baseline[k].iter());
            for (_, traj) in &approx {
                r.extend(traj[k].iter());
            }
            r
        }),
    )?;
    let mut path = Panel::new("Path through the curve", "s [m]", "y [m]");
    path.legend = LegendPosition::UpperLeft;
    path.series.push(
        Series::new(
            "baseline (adaptive RK 5(4))",
            cc.baseline.iter().map(|x| x[idx::S]).collect(),
            cc.baseline.iter().map(|x| x[idx::Y]).collect(),
        )
        .with_color(7),
    );
    let mut pos = Panel::new(
        "Position deviation from the baseline",
        "t [s]",
        "distance [m]",
    );
    pos.legend = LegendPosition::UpperLeft;
    let mut head = Panel::new(
        "Heading deviation from the baseline",
        "t [s]",
        "theta - theta_baseline [rad]",
    );
    for (prefix, traj) in &approx {
        let (label, c, style) = curve_label(prefix);
        path.series.push(
            Series::new(
                label,
                traj.iter().map(|x| x[idx::S]).collect(),
                traj.iter().map(|x| x[idx::Y]).collect(),
            )
            .with_style(style)
            .with_color(c),
        );
        let (dp, dh): (Vec<f64>, Vec<f64>) = traj
            .iter()
            .zip(&cc.baseline)
            .map(|(x, b)| {
                (
                    (x[idx::S] - b[idx::S]).hypot(x[idx::Y] - b[idx::Y]),
                    x[idx::THETA] - b[idx::THETA],
                )
            })
            .unzip();
        pos.series.push(
            Series::new(label, cc.t.clone(), dp)
                .with_style(style)
                .with_color(c),
        );
        // No legend here: the panels above name the same lines, and every corner is taken.
        head.series.push(
            Series::new("", cc.t.clone(), dh)
                .with_style(style)
                .with_color(c),
        );
    }
    let fig = Figure::new(vec![path, pos, head]);
    crate::plot::write_figure(&fig, &out.join("model_check_curve"))?;
    let end = cc.baseline.last().map_or(0.0, |x| x[idx::THETA]);
    println!(
        "model check, curve: R = {} m, {} m clothoids, {} rad at {} m/s (baseline turns {:.4} rad), \
         delta_in = atan(L kappa(v t)), alpha_in = 0, {} s, dt = {} s, beta = {}",
        s.radius,
        s.clothoid_length,
        s.heading_change,
        s.speed,
        end,
        s.duration(),
        s.dt,
        s.beta
    );
    println!("largest deviation from the baseline   position [m]   heading [rad]   speed [m/s]");
    for (prefix, traj) in &approx {
        let d = cc.deviation(traj);
        println!(
            "  {:<34} {:>12.4e} {:>15.4e} {:>13.4e}",
            curve_label(prefix).0,
            d.position,
            d.heading,
            d.speed
        );
    }
    Ok(())
}
