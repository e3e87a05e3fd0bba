//! `mptrack sweep`: Monte Carlo over seeds, varied scenario keys and schemes, sharded for
//! job arrays, and the merge of the shards' outputs (see `docs/sweep.md`).
//!
//! A sweep is the list of `(seed, scheme)` pairs over the inclusive seed range and the
//! schemes. Each run edits the scenario as TOML (every `--vary KEY=SPEC` sets one dotted
//! key to a value drawn for the run, `--scheme` sets `controller.scheme`), deserialises and
//! validates it again, sets `simulation.seed` to the run's seed, and runs the closed loop
//! of `mptrack run` (`pipeline::simulate`, `pipeline::safety`) without any per-run file. The values
//! of key `k` for seed `s` come from a ChaCha8 generator seeded with `s` on the stream
//! `fnv1a64(k)`, so a run depends on its seed and its key only: not on the other keys, the
//! thread count or the shard.
//!
//! The reference (the motion plan for a scenario with `[road]` and `[host]`) is computed
//! once and shared by every run unless a varied key lies in a section it depends on (see
//! [`run::reference_sections`]); then each run computes its own.
//!
//! Every output directory holds `runs.csv` (one row per run, sorted by seed and then by
//! the order of the schemes), `summary.json` (per scheme: nearest-rank p50, p95 and max of
//! every metric, and run, failure and collision counts), `sweep.json` (the manifest that
//! `merge` checks) and `distributions.svg`/`.png`. All four are written by one function
//! from the rows, so a merge of shards writes the same bytes as one unsharded run (but
//! for the wall-clock column `realtime_factor`).
//!
//! The files, each depending only on those before it: [`spec`] (the flags' grammar:
//! seed range, shard, `KEY=SPEC`, and the dotted-key edit of the scenario), [`stats`] (the
//! rows, the manifest, the statistics and every output file), [`run`] (the runs) and
//! [`merge`] (the shards' outputs combined).

mod merge;
mod run;
mod spec;
mod stats;

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, Subcommand};
use mptrack_sim::scenario::Scenario;

use crate::scenario_file;
pub use merge::merge;
pub use run::{SweepOptions, sweep};
pub use spec::{SeedRange, Shard, Vary};

/// `mptrack sweep`'s arguments.
#[derive(Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    command: Option<SweepCommand>,
    /// Scenario TOML file; default: the built-in evasive lane change (Sec. IV.B).
    scenario: Option<PathBuf>,
    /// Inclusive seed range `A..B` (or one seed `A`): each run's `simulation.seed` and
    /// the seed of its `--vary` draws.
    #[arg(long, default_value = "1..100")]
    seeds: SeedRange,
    /// Sets the dotted scenario key KEY for each run to SPEC: `uniform(a,b)`,
    /// `normal(mu,sigma)`, `choice(v1,v2,...)` or a fixed TOML value (bare words are
    /// strings). Repeatable. Example: `plant.steer_lag=uniform(2.8,5.2)`.
    #[arg(long = "vary", value_name = "KEY=SPEC")]
    vary: Vec<Vary>,
    /// `controller.scheme` of the runs; repeatable (each seed runs every scheme).
    /// Default: the scenario's scheme.
    #[arg(long = "scheme", value_name = "S")]
    schemes: Vec<String>,
    /// Worker threads; default: all cores.
    #[arg(long)]
    jobs: Option<usize>,
    /// Output folder.
    #[arg(long, default_value = "out/sweep")]
    out: PathBuf,
    /// Runs only the seeds whose index in the range is `i` modulo `n` (0-based `i < n`),
    /// for job arrays; combine the outputs with `mptrack sweep merge`.
    #[arg(long, default_value = "0/1", value_name = "i/n")]
    shard: Shard,
}

#[derive(Subcommand)]
enum SweepCommand {
    /// Combines the output folders of `--shard i/n` sweeps into the `runs.csv` and
    /// `summary.json` of one unsharded sweep.
    Merge {
        /// Shard output folders (each with sweep.json and runs.csv).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output folder of the merged sweep.
        #[arg(long)]
        out: PathBuf,
    },
}

/// Runs `mptrack sweep` or `mptrack sweep merge`.
pub fn main(args: SweepArgs) -> Result<()> {
    if let Some(SweepCommand::Merge { dirs, out }) = args.command {
        return merge(&dirs, &out);
    }
    let ls = match &args.scenario {
        Some(p) => scenario_file::load_scenario(p)?,
        None => scenario_file::builtin(Scenario::evasive_lane_change()),
    };
    sweep(
        &ls,
        &SweepOptions {
            seeds: args.seeds,
            vary: args.vary,
            schemes: args.schemes,
            jobs: args.jobs,
            out: args.out,
            shard: args.shard,
        },
    )
}
