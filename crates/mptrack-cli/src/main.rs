//! `mptrack`: model predictive trajectory optimization and tracking (Liu, Paden, Ozguner).
//!
//! With no arguments it runs the built-in default; see `mptrack --help`.

mod bench;
mod commonroad;
mod compare;
mod io;
mod mcap_log;
mod model_check;
mod optimize;
mod pipeline;
mod plot;
mod report;
mod run;
mod scenario_file;
mod sweep;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use mptrack::qp::SolverKind;
use mptrack_sim::scenario::Scenario;

#[derive(Parser)]
#[command(
    name = "mptrack",
    version,
    about = "Model predictive trajectory optimization and TVLQR tracking for on-road vehicles",
    long_about = "Model predictive trajectory optimization and tracking for on-road autonomous \
                  vehicles, after Liu, Paden and Ozguner. With no command, runs the built-in \
                  default: `run` on the evasive lane change of Sec. IV.B, into ./out/run."
)]
struct Cli {
    /// How errors are printed on stderr: `text`, or `json` (one object with `error`,
    /// `kind`, `file`, `field`, `line`, `column`, `row` (of a reference), `value` and
    /// `causes`, for programs that act on them).
    #[arg(long, global = true, value_enum, default_value = "text")]
    error_format: ErrorFormat,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ErrorFormat {
    /// `error: <message>: <cause>: ...`.
    Text,
    /// One JSON object on one line.
    Json,
}

/// The error of a failed command as one JSON object: the message, what kind of error it
/// is, and the file, field, line, column and value it concerns where the chain knows them
/// (from the library's structured errors, never by reading the message).
fn error_json(e: &anyhow::Error) -> serde_json::Value {
    #[derive(Default)]
    struct Found {
        kind: Option<&'static str>,
        field: Option<String>,
        line: Option<usize>,
        column: Option<usize>,
        row: Option<usize>,
        value: Option<serde_json::Value>,
    }
    fn number(v: f64) -> serde_json::Value {
        // JSON has no NaN or infinity: those are given as text.
        serde_json::Number::from_f64(v)
            .map(serde_json::Value::Number)
            .unwrap_or_else(|| serde_json::Value::String(v.to_string()))
    }
    let mut f = Found::default();
    let settings = |f: &mut Found, s: &mptrack::SettingsError| {
        f.kind.get_or_insert("settings");
        f.field.get_or_insert_with(|| s.field.clone());
        f.line = f.line.or(s.line);
        if f.value.is_none() {
            f.value = s.value.map(number);
        }
    };
    let parse = |f: &mut Found, p: &mptrack_sim::ParseError| {
        f.kind.get_or_insert("parse");
        f.field = f.field.take().or_else(|| p.field.clone());
        f.line = f.line.or(p.line);
        f.column = f.column.or(p.column);
        if f.value.is_none() {
            f.value = p.value.clone().map(serde_json::Value::String);
        }
    };
    let controller = |f: &mut Found, m: &mptrack::Error| match m {
        mptrack::Error::Settings(s) => settings(f, s),
        mptrack::Error::Reference(r) => {
            f.kind.get_or_insert("reference");
            f.field = f.field.take().or_else(|| r.field.clone());
            f.row = f.row.or(r.row);
        }
        mptrack::Error::ReferenceTooShort { .. } => {
            f.kind.get_or_insert("reference_too_short");
        }
        mptrack::Error::NotStrictlyConvex(c) => {
            f.kind.get_or_insert("not_strictly_convex");
            f.field.get_or_insert_with(|| c.field.clone());
        }
        // A kind newer than this binary knows: the message says it all.
        _ => {}
    };
    for cause in e.chain() {
        if let Some(s) = cause.downcast_ref::<mptrack::SettingsError>() {
            settings(&mut f, s);
        }
        if let Some(p) = cause.downcast_ref::<mptrack_sim::ParseError>() {
            parse(&mut f, p);
        }
        if let Some(m) = cause.downcast_ref::<mptrack::Error>() {
            controller(&mut f, m);
        }
        // What reading a scenario or a reference text failed with (its variants are
        // transparent: the inner error is not a cause of its own in the chain).
        if let Some(w) = cause.downcast_ref::<mptrack_sim::Error>() {
            match w {
                mptrack_sim::Error::Controller(m) => controller(&mut f, m),
                mptrack_sim::Error::Parse(p) => parse(&mut f, p),
                _ => {}
            }
        }
        if let Some(b) = cause.downcast_ref::<run::BadOutcome>() {
            f.kind.get_or_insert(b.outcome.outcome.as_str());
        }
        if cause.downcast_ref::<run::GoalMissed>().is_some() {
            f.kind.get_or_insert("goal_missed");
        }
        if cause.downcast_ref::<std::io::Error>().is_some() {
            f.kind.get_or_insert("io");
        }
    }
    // anyhow finds a context type anywhere in the chain.
    let file = e
        .downcast_ref::<io::InFile>()
        .map(|f| f.path.display().to_string());
    serde_json::json!({
        "error": format!("{e:#}"),
        "kind": f.kind.unwrap_or("other"),
        "file": file,
        "field": f.field,
        "line": f.line,
        "column": f.column,
        "row": f.row,
        "value": f.value,
        "causes": e.chain().map(|c| c.to_string()).collect::<Vec<_>>(),
    })
}

#[derive(Clone, Copy, ValueEnum)]
enum SolverArg {
    /// Our dual active-set solver (Goldfarb-Idnani).
    Own,
    /// Clarabel's interior-point solver.
    Clarabel,
    /// Our dual active-set solver on the Riccati factorisation of the stages (P not formed).
    Riccati,
}

impl From<SolverArg> for SolverKind {
    fn from(s: SolverArg) -> Self {
        match s {
            SolverArg::Own => SolverKind::Own,
            SolverArg::Clarabel => SolverKind::Clarabel,
            SolverArg::Riccati => SolverKind::Riccati,
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// One trajectory optimization (Sec. III.A): reference in, nominal + feedforward out.
    Optimize {
        /// Scenario TOML file; default: the paper's test (Sec. IV.A).
        scenario: Option<PathBuf>,
        /// Reference CSV (columns t,s,y,theta,v [+delta,alpha]) overriding the scenario's.
        #[arg(long)]
        reference: Option<PathBuf>,
        /// Output folder.
        #[arg(long, default_value = "out/optimize")]
        out: PathBuf,
        /// QP backend (overrides optimizer.solver).
        #[arg(long, value_enum)]
        solver: Option<SolverArg>,
        /// Also write the QP as qp.json.
        #[arg(long)]
        dump_qp: bool,
    },
    /// The model verification figure: eq. 2 (baseline, Euler) against the LTV model eq. 3.
    ModelCheck {
        /// Output folder.
        #[arg(long, default_value = "out/model_check")]
        out: PathBuf,
    },
    /// The closed loop (Sec. IV.B): optimizer + TVLQR against the nonlinear plant.
    Run {
        /// Scenario TOML file; default: the built-in evasive lane change (Sec. IV.B).
        scenario: Option<PathBuf>,
        /// Output folder.
        #[arg(long, default_value = "out/run")]
        out: PathBuf,
        /// Seed of the measurement noise (overrides simulation.seed).
        #[arg(long)]
        seed: Option<u64>,
        /// QP backend (overrides optimizer.solver).
        #[arg(long, value_enum)]
        solver: Option<SolverArg>,
        /// Reference CSV overriding the scenario's.
        #[arg(long)]
        reference: Option<PathBuf>,
        /// Also run every scheme (as `compare` does) and print and save one table.
        #[arg(long)]
        compare: bool,
        /// Also write the run as DIR/run.mcap for Foxglove (docs/foxglove.md).
        #[arg(long)]
        mcap: bool,
        /// Vehicle model of solution.xml, CommonRoad XML scenarios only (docs/commonroad.md).
        /// [default: ks]
        #[arg(long, value_enum)]
        commonroad_model: Option<commonroad::ModelArg>,
        /// CommonRoad vehicle type, CommonRoad XML scenarios only: 1 Ford Escort, 2 BMW 320i,
        /// 3 VW Vanagon. [default: 2]
        #[arg(long)]
        commonroad_vehicle: Option<u8>,
        /// What CommonRoad obstacles do after the last state of their trajectory: `drive`
        /// on at their last speed along their last heading, or `hold` their last pose.
        /// [default: drive]
        #[arg(long, value_enum)]
        commonroad_after_trajectory: Option<commonroad::AfterTrajectoryArg>,
        /// Drop the CommonRoad obstacles that overlap the host at the start (a warning
        /// names each) instead of refusing the scenario.
        #[arg(long)]
        commonroad_drop_overlapping: bool,
    },
    /// Every scheme (the paper's three and the baselines) on the same scenario, plant and
    /// seed: one table in compare.csv, compare.json and compare.md.
    Compare {
        /// Scenario TOML file; default: the built-in evasive lane change (Sec. IV.B).
        scenario: Option<PathBuf>,
        /// Output folder.
        #[arg(long, default_value = "out/compare")]
        out: PathBuf,
        /// Seed of the measurement noise (overrides simulation.seed).
        #[arg(long)]
        seed: Option<u64>,
        /// QP backend of the optimizer (overrides optimizer.solver).
        #[arg(long, value_enum)]
        solver: Option<SolverArg>,
        /// Reference CSV overriding the scenario's.
        #[arg(long)]
        reference: Option<PathBuf>,
    },
    /// Benchmarks: build+solve of the paper test for each backend, cold and warm.
    ///
    /// Every command runs the kernels at the CPU's best SIMD level;
    /// `MPTRACK_SIMD=avx512|avx2|portable` forces another (the JSON's `simd_level` names it).
    Bench {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Solves per case (at least 1).
        #[arg(long, default_value_t = 1000, value_parser = at_least_one)]
        solves: usize,
    },
    /// Monte Carlo over seeds, varied scenario keys and schemes; shards and merge
    /// (docs/sweep.md).
    Sweep(sweep::SweepArgs),
}

/// The message of a panic raised by `print!`/`println!` when stdout cannot be written
/// (a closed pipe, a full disk), if that is what the payload is.
fn stdout_failure(payload: &(dyn std::any::Any + Send)) -> Option<String> {
    let msg = payload
        .downcast_ref::<String>()
        .map(String::as_str)
        .or_else(|| payload.downcast_ref::<&str>().copied())?;
    msg.strip_prefix("failed printing to stdout: ")
        .map(str::to_owned)
}

/// Exit status of a program whose reader went away (128 + SIGPIPE), as the shell's tools
/// report it.
const BROKEN_PIPE_STATUS: u8 = 141;

/// Exit status of a command-line argument error (clap's convention).
const ARGUMENT_ERROR_STATUS: u8 = 2;

/// Whether the raw arguments ask for JSON errors (`--error-format json` or
/// `--error-format=json`): read before parsing, for the errors of parsing itself.
fn wants_json_errors(args: &[String]) -> bool {
    args.windows(2)
        .any(|w| w[0] == "--error-format" && w[1] == "json")
        || args.iter().any(|a| a == "--error-format=json")
}

/// A command-line argument error as the JSON object of `--error-format json`: `kind` is
/// `"argument"`, `field` the argument (`--seed <SEED>`), `value` the text given.
fn argument_error_json(e: &clap::Error) -> serde_json::Value {
    use clap::error::{ContextKind, ContextValue};
    let text = |k: ContextKind| match e.get(k) {
        Some(ContextValue::String(s)) => Some(s.clone()),
        Some(ContextValue::Strings(v)) => v.first().cloned(),
        _ => None,
    };
    let full = e.to_string();
    let first = full.lines().next().unwrap_or_default();
    serde_json::json!({
        "error": first.trim_start_matches("error: "),
        "kind": "argument",
        "file": null,
        "field": text(ContextKind::InvalidArg).or_else(|| text(ContextKind::InvalidSubcommand)),
        "line": null,
        "column": null,
        "row": null,
        "value": text(ContextKind::InvalidValue),
        "causes": [first.trim_start_matches("error: ")],
    })
}

fn main() -> ExitCode {
    let lossy: Vec<String> = std::env::args_os()
        .map(|a| a.to_string_lossy().into_owned())
        .collect();
    let cli = match Cli::try_parse_from(std::env::args_os()) {
        Ok(cli) => cli,
        Err(e) if e.use_stderr() && wants_json_errors(&lossy) => {
            eprintln!("{}", argument_error_json(&e));
            return ExitCode::from(ARGUMENT_ERROR_STATUS);
        }
        // --help, --version, and argument errors as text (exit status 2).
        Err(e) => e.exit(),
    };
    let error_format = cli.error_format;
    // A stdout that cannot be written is an error of the run, not a crash: silence the
    // panic message of print!/println! and report it below.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if stdout_failure(info.payload()).is_none() {
            default_hook(info);
        }
    }));
    match std::panic::catch_unwind(move || run(cli)) {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            match error_format {
                ErrorFormat::Text => eprintln!("error: {e:#}"),
                ErrorFormat::Json => eprintln!("{}", error_json(&e)),
            }
            if let Some(b) = e.downcast_ref::<run::BadOutcome>() {
                ExitCode::from(b.exit_status())
            } else if e.downcast_ref::<run::GoalMissed>().is_some() {
                ExitCode::from(run::EXIT_GOAL_MISSED)
            } else {
                ExitCode::FAILURE
            }
        }
        Err(payload) => match stdout_failure(payload.as_ref()) {
            Some(m) if m.contains("Broken pipe") => ExitCode::from(BROKEN_PIPE_STATUS),
            Some(m) => {
                eprintln!("error: cannot write to standard output: {m}");
                ExitCode::FAILURE
            }
            None => std::panic::resume_unwind(payload),
        },
    }
}

/// Applies `MPTRACK_SIMD=avx512|avx2|portable` (unset or empty: the detected level); an
/// unknown name or a level this CPU lacks is an error that names the variable.
fn apply_simd_env() -> anyhow::Result<()> {
    mptrack::kernels::force_from_env(std::env::var_os)?;
    Ok(())
}

fn run(cli: Cli) -> anyhow::Result<()> {
    apply_simd_env()?;
    let command = cli.command.unwrap_or(Command::Run {
        scenario: None,
        out: PathBuf::from("out/run"),
        seed: None,
        solver: None,
        reference: None,
        compare: false,
        mcap: false,
        commonroad_model: None,
        commonroad_vehicle: None,
        commonroad_after_trajectory: None,
        commonroad_drop_overlapping: false,
    });
    match command {
        Command::Optimize {
            scenario,
            reference,
            out,
            solver,
            dump_qp,
        } => {
            let ls = scenario_file::scenario_or(
                scenario.as_deref(),
                Scenario::paper_trajectory_optimization,
            )?;
            optimize::run(
                &ls,
                &optimize::OptimizeOptions {
                    reference,
                    out,
                    solver: solver.map(Into::into),
                    dump_qp,
                },
            )
        }
        Command::ModelCheck { out } => {
            model_check::run(&mptrack::model::KinematicParams::default(), &out)
        }
        Command::Bench { json, solves } => bench::run(solves, json),
        Command::Sweep(args) => sweep::main(args),
        Command::Compare {
            scenario,
            out,
            seed,
            solver,
            reference,
        } => {
            let ls =
                scenario_file::scenario_or(scenario.as_deref(), Scenario::evasive_lane_change)?;
            compare::run(
                &ls,
                &compare::CompareOptions {
                    out,
                    seed,
                    solver: solver.map(Into::into),
                    reference,
                },
            )
        }
        Command::Run {
            scenario,
            out,
            seed,
            solver,
            reference,
            compare,
            mcap,
            commonroad_model,
            commonroad_vehicle,
            commonroad_after_trajectory,
            commonroad_drop_overlapping,
        } => {
            let map = commonroad::map_options(
                commonroad_after_trajectory.unwrap_or_default(),
                commonroad_drop_overlapping,
            );
            let ls = match scenario.as_deref() {
                Some(p) => scenario_file::load_scenario_with(p, &map)?,
                None => scenario_file::builtin(Scenario::evasive_lane_change()),
            };
            if ls.commonroad.is_none() {
                let given = [
                    ("--commonroad-model", commonroad_model.is_some()),
                    ("--commonroad-vehicle", commonroad_vehicle.is_some()),
                    (
                        "--commonroad-after-trajectory",
                        commonroad_after_trajectory.is_some(),
                    ),
                    ("--commonroad-drop-overlapping", commonroad_drop_overlapping),
                ];
                if let Some((flag, _)) = given.iter().find(|(_, g)| *g) {
                    anyhow::bail!(
                        "{flag} applies to CommonRoad XML scenarios only ({} is not one)",
                        ls.origin
                    );
                }
            }
            let commonroad = commonroad::CommonRoadOptions::new(
                commonroad_model.unwrap_or(commonroad::ModelArg::Ks),
                commonroad_vehicle.unwrap_or(2),
                map,
            )?;
            run::run(
                &ls,
                &run::RunOptions {
                    out,
                    seed,
                    solver: solver.map(Into::into),
                    compare,
                    reference,
                    mcap,
                    commonroad,
                },
            )
        }
    }
}

/// A count of at least 1 (`bench --solves`: a percentile of no samples is undefined).
fn at_least_one(text: &str) -> Result<usize, String> {
    match text.parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        Ok(_) => Err("must be at least 1".to_string()),
        Err(e) => Err(e.to_string()),
    }
}
