//! `mptrack sweep`: Monte Carlo over seeds, varied scenario keys and schemes, sharded for
//! job arrays, and the merge of the shards' outputs (see `docs/sweep.md`).
//!
//! A sweep is the list of `(seed, scheme)` pairs over the inclusive seed range and the
//! schemes. Each run edits the scenario as TOML (every `--vary KEY=SPEC` sets one dotted
//! key to a value drawn for the run, `--scheme` sets `controller.scheme`), deserialises and
//! validates it again, sets `simulation.seed` to the run's seed, and runs the closed loop
//! of `mptrack run` (`run::simulate`, `run::safety`) without any per-run file. The values
//! of key `k` for seed `s` come from a ChaCha8 generator seeded with `s` on the stream
//! `fnv1a64(k)`, so a run depends on its seed and its key only: not on the other keys, the
//! thread count or the shard.
//!
//! The reference (the motion plan for a scenario with `[road]` and `[host]`) is computed
//! once and shared by every run unless a varied key lies in a section it depends on (see
//! [`reference_sections`]); then each run computes its own.
//!
//! Every output directory holds `runs.csv` (one row per run, sorted by seed and then by
//! the order of the schemes), `summary.json` (per scheme: nearest-rank p50, p95 and max of
//! every metric, and run, failure and collision counts), `sweep.json` (the manifest that
//! `merge` checks) and `distributions.svg`/`.png`. All four are written by one function
//! from the rows, so a merge of shards writes the same bytes as one unsharded run (but
//! for the wall-clock column `realtime_factor`).

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use mptrack::reference::Reference;
use mptrack_sim::safety::SafetyMetrics;
use mptrack_sim::scenario::Scenario;
use mptrack_sim::sim::{Metrics, percentile};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::io::{self, LoadedScenario};
use crate::plot::{Figure, LegendPosition, LineStyle, Panel, Polygon, Series};
use crate::run::{self, Prepared};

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
        Some(p) => io::load_scenario(p)?,
        None => io::builtin(Scenario::evasive_lane_change()),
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

/// Options of a sweep (the flags of `mptrack sweep`).
pub struct SweepOptions {
    /// Seeds.
    pub seeds: SeedRange,
    /// Varied keys, in the order given.
    pub vary: Vec<Vary>,
    /// Schemes; empty: the scenario's.
    pub schemes: Vec<String>,
    /// Worker threads; `None`: all cores.
    pub jobs: Option<usize>,
    /// Output folder.
    pub out: PathBuf,
    /// The slice to run.
    pub shard: Shard,
}

// ---------------------------------------------------------------------------------------
// Flags: seed range, shard, KEY=SPEC.

/// An inclusive range of seeds, `A..B`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SeedRange {
    /// First seed.
    pub start: u64,
    /// Last seed (inclusive).
    pub end: u64,
}

impl SeedRange {
    /// Number of seeds.
    fn len(self) -> u64 {
        self.end - self.start + 1
    }
}

impl FromStr for SeedRange {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let num = |t: &str| {
            t.trim()
                .parse::<u64>()
                .map_err(|_| format!("`{t}` is not a seed (an integer 0 ..= 2^64 - 1)"))
        };
        let (start, end) = match s.split_once("..") {
            Some((a, b)) => (num(a)?, num(b.strip_prefix('=').unwrap_or(b))?),
            None => {
                let a = num(s)?;
                (a, a)
            }
        };
        if start > end {
            return Err(format!("seed range {s} is empty (first seed > last seed)"));
        }
        if end - start >= MAX_SEEDS {
            return Err(format!("seed range {s} has more than {MAX_SEEDS} seeds"));
        }
        Ok(Self { start, end })
    }
}

impl fmt::Display for SeedRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}..{}", self.start, self.end)
    }
}

/// Most seeds in one range: the run list is held in memory.
const MAX_SEEDS: u64 = 100_000_000;

/// The `index`-th of `count` disjoint slices of the seeds (`i/n`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// `i`, 0-based.
    pub index: u64,
    /// `n`.
    pub count: u64,
}

impl Shard {
    /// Whether the seed at position `k` of the range belongs to this shard.
    fn contains(self, k: u64) -> bool {
        k % self.count == self.index
    }
}

impl FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("shard `{s}` is not `i/n` with integers 0 <= i < n");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: u64 = i.trim().parse().map_err(|_| bad())?;
        let count: u64 = n.trim().parse().map_err(|_| bad())?;
        if index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// How a varied key gets its value.
#[derive(Debug, Clone, PartialEq)]
pub enum Spec {
    /// `uniform(a,b)`: uniform on `[a, b)`.
    Uniform(f64, f64),
    /// `normal(mu,sigma)`: Gaussian.
    Normal(f64, f64),
    /// `choice(v1,...)`: one of the values, each with equal probability.
    Choice(Vec<toml::Value>),
    /// A fixed value.
    Fixed(toml::Value),
}

/// One `--vary KEY=SPEC`.
#[derive(Debug, Clone, PartialEq)]
pub struct Vary {
    /// Dotted TOML path (`plant.noise.delta_std`, `actors[1].speed`).
    pub key: String,
    /// The SPEC as given (trimmed).
    pub spec_text: String,
    /// The parsed SPEC.
    pub spec: Spec,
}

impl fmt::Display for Vary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}={}", self.key, self.spec_text)
    }
}

impl FromStr for Vary {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (key, spec_text) = s
            .split_once('=')
            .ok_or_else(|| format!("`{s}` is not KEY=SPEC"))?;
        let (key, spec_text) = (key.trim(), spec_text.trim());
        for part in key.split('.') {
            parse_segment(part).map_err(|e| format!("key `{key}` in `{s}`: {e}"))?;
        }
        if key == "simulation.seed" {
            return Err("simulation.seed is each run's seed: set it with --seeds".into());
        }
        let spec = parse_spec(spec_text).map_err(|e| format!("{key}={spec_text}: {e}"))?;
        Ok(Self {
            key: key.to_string(),
            spec_text: spec_text.to_string(),
            spec,
        })
    }
}

impl Vary {
    /// The value for the run with seed `seed`: from ChaCha8 seeded with `seed` on the
    /// stream `fnv1a64(key)`.
    fn draw(&self, seed: u64) -> toml::Value {
        let rng = || {
            let mut r = ChaCha8Rng::seed_from_u64(seed);
            r.set_stream(fnv1a64(&self.key));
            r
        };
        match &self.spec {
            Spec::Uniform(a, b) => {
                let u: f64 = rng().random();
                toml::Value::Float(a + (b - a) * u)
            }
            Spec::Normal(mu, sigma) => {
                let w: f64 = StandardNormal.sample(&mut rng());
                toml::Value::Float(mu + sigma * w)
            }
            Spec::Choice(values) => values[rng().random_range(0..values.len())].clone(),
            Spec::Fixed(v) => v.clone(),
        }
    }

    /// Values checked before the sweep starts: both ends of a uniform, the mean of a
    /// normal, every choice, the fixed value. (A normal draw can still fall outside the
    /// valid range: that run's status says so.)
    fn probes(&self) -> Vec<toml::Value> {
        match &self.spec {
            Spec::Uniform(a, b) => vec![toml::Value::Float(*a), toml::Value::Float(*b)],
            Spec::Normal(mu, _) => vec![toml::Value::Float(*mu)],
            Spec::Choice(v) => v.clone(),
            Spec::Fixed(v) => vec![v.clone()],
        }
    }
}

/// 64-bit FNV-1a of the key: the ChaCha8 stream of its draws (fixed by the FNV spec, so
/// stable across Rust versions, unlike `std`'s hasher).
fn fnv1a64(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn parse_spec(s: &str) -> Result<Spec, String> {
    let call = s
        .find('(')
        .filter(|&i| i > 0 && s[..i].chars().all(|c| c.is_ascii_alphabetic()));
    let Some(open) = call else {
        return Ok(Spec::Fixed(parse_value(s)?));
    };
    let name = &s[..open];
    let args = s[open + 1..]
        .strip_suffix(')')
        .ok_or_else(|| format!("`{name}(` is not closed by `)`"))?;
    let items = split_top_level(args);
    let numbers = |what: &str| -> Result<(f64, f64), String> {
        let v: Vec<f64> = items
            .iter()
            .map(|t| {
                t.trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| format!("`{}` is not a finite number", t.trim()))
            })
            .collect::<Result<_, _>>()?;
        match v[..] {
            [a, b] => Ok((a, b)),
            _ => Err(format!("{name}({what}) takes 2 numbers, got {}", v.len())),
        }
    };
    match name {
        "uniform" => {
            let (a, b) = numbers("a,b")?;
            if a > b {
                return Err(format!("uniform(a,b) needs a <= b, got a = {a} > b = {b}"));
            }
            Ok(Spec::Uniform(a, b))
        }
        "normal" => {
            let (mu, sigma) = numbers("mu,sigma")?;
            if sigma < 0.0 {
                return Err(format!("normal(mu,sigma) needs sigma >= 0, got {sigma}"));
            }
            Ok(Spec::Normal(mu, sigma))
        }
        "choice" => {
            if args.trim().is_empty() {
                return Err("choice() needs at least one value".into());
            }
            Ok(Spec::Choice(
                items
                    .iter()
                    .map(|t| parse_value(t))
                    .collect::<Result<_, _>>()?,
            ))
        }
        _ => Err(format!(
            "unknown distribution `{name}` (uniform(a,b), normal(mu,sigma), choice(v1,...) or a \
             fixed value; quote a string that contains `(`)"
        )),
    }
}

/// Splits at commas outside brackets, braces and quotes.
fn split_top_level(s: &str) -> Vec<&str> {
    let (mut depth, mut quote, mut start) = (0i32, None, 0);
    let mut out = Vec::new();
    for (i, c) in s.char_indices() {
        match (quote, c) {
            (Some(q), _) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => depth -= 1,
            (None, ',') if depth == 0 => {
                out.push(&s[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    out.push(&s[start..]);
    out
}

/// A TOML value (`3.5`, `true`, `"x"`, `[1, 2]`); a bare word is a string.
fn parse_value(s: &str) -> Result<toml::Value, String> {
    let s = s.trim();
    if s.is_empty() {
        return Err("empty value".into());
    }
    if let Ok(mut t) = toml::from_str::<toml::Table>(&format!("v = {s}"))
        && let Some(v) = t.remove("v")
    {
        return Ok(v);
    }
    if s.chars()
        .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
    {
        return Ok(toml::Value::String(s.to_string()));
    }
    Err(format!("`{s}` is not a TOML value (quote strings)"))
}

/// `name` or `name[i]`.
fn parse_segment(part: &str) -> Result<(&str, Option<usize>), String> {
    let (name, index) = match part.split_once('[') {
        Some((n, rest)) => {
            let i = rest
                .strip_suffix(']')
                .and_then(|i| i.parse::<usize>().ok())
                .ok_or_else(|| format!("`{part}` is not `name[index]`"))?;
            (n, Some(i))
        }
        None => (part, None),
    };
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        return Err(format!("`{part}` is not a key name"));
    }
    Ok((name, index))
}

/// Sets the dotted `key` in `root`, creating tables as needed. An integer written over a
/// float becomes a float (`plant.steer_lag=4`).
fn set_dotted(root: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    let mut table = root;
    for (k, part) in parts.iter().enumerate() {
        let (name, index) = parse_segment(part)?;
        let path = parts[..=k].join(".");
        let last = k + 1 == parts.len();
        let slot: &mut toml::Value = match index {
            None if last => {
                let v = coerce(table.get(name), value);
                table.insert(name.to_string(), v);
                return Ok(());
            }
            None => table
                .entry(name.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new())),
            Some(i) => {
                let arr = match table.get_mut(name) {
                    Some(toml::Value::Array(a)) => a,
                    Some(other) => {
                        return Err(format!(
                            "`{}` is a {}, not an array",
                            path.split('[').next().unwrap_or(&path),
                            other.type_str()
                        ));
                    }
                    None => return Err(format!("`{name}` is not set in the scenario")),
                };
                let len = arr.len();
                let slot = arr
                    .get_mut(i)
                    .ok_or_else(|| format!("`{path}`: index {i} is past the end ({len} items)"))?;
                if last {
                    *slot = coerce(Some(slot), value);
                    return Ok(());
                }
                slot
            }
        };
        table = match slot {
            toml::Value::Table(t) => t,
            other => return Err(format!("`{path}` is a {}, not a table", other.type_str())),
        };
    }
    Ok(())
}

fn coerce(old: Option<&toml::Value>, new: toml::Value) -> toml::Value {
    match (old, new) {
        (Some(toml::Value::Float(_)), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
        (_, v) => v,
    }
}

/// The text of a value in `runs.csv`: numbers round-trip, strings unquoted.
fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::Float(x) => io::format_num(*x),
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

// ---------------------------------------------------------------------------------------
// Runs.

/// The metric columns of `runs.csv`, in order, with their units (docs/sweep.md).
pub const METRICS: [(&str, &str); 15] = [
    ("rms_lat", "m"),
    ("max_lat", "m"),
    ("rms_lon", "m"),
    ("rms_heading", "rad"),
    ("rms_speed", "m/s"),
    ("max_lateral_accel", "m/s^2"),
    ("max_jerk", "m/s^3"),
    ("max_steer_rate", "rad/s"),
    ("saturated_steps", "-"),
    ("qp_solves", "-"),
    ("qp_failures", "-"),
    ("resets", "-"),
    ("min_clearance", "m"),
    ("collision", "0/1"),
    ("realtime_factor", "-"),
];
const NM: usize = METRICS.len();
const QP_FAILURES: usize = 10;
const COLLISION: usize = 13;

fn metric_values(m: &Metrics, s: Option<&SafetyMetrics>) -> [Option<f64>; NM] {
    let count = |n: usize| Some(n as f64);
    [
        Some(m.rms.lat),
        Some(m.max.lat),
        Some(m.rms.lon),
        Some(m.rms.heading),
        Some(m.rms.speed),
        Some(m.max_abs_lateral_accel),
        Some(m.max_abs_jerk),
        Some(m.max_abs_steer_rate),
        count(m.input_limit_violations),
        count(m.qp.solves),
        count(m.qp.failures),
        count(m.resets),
        s.and_then(|s| s.min_distance.values().copied().reduce(f64::min)),
        s.map(|s| f64::from(u8::from(s.overlap))),
        Some(m.realtime_factor),
    ]
}

/// One row of `runs.csv`.
#[derive(Debug, Clone, PartialEq)]
struct Row {
    seed: u64,
    scheme: String,
    /// The varied keys' values as written.
    params: Vec<String>,
    /// `ok` or `error: ...`.
    status: String,
    metrics: [Option<f64>; NM],
}

impl Row {
    fn ok(&self) -> bool {
        self.status == "ok"
    }
}

/// The manifest `sweep.json`: what `merge` checks for consistency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Manifest {
    /// Version of this file's layout.
    format: u32,
    /// mptrack version that wrote it.
    mptrack_version: String,
    /// Where the scenario came from (for people; not compared).
    scenario: String,
    /// The scenario as TOML, as parsed (compared by `merge`).
    scenario_toml: String,
    /// `A..B`.
    seeds: String,
    /// `KEY=SPEC`, in order.
    vary: Vec<String>,
    /// Schemes, in order.
    schemes: Vec<String>,
    /// `i/n`.
    shard: String,
    /// Whether all runs shared one reference (plan).
    reference_shared: bool,
    /// The header of `runs.csv`.
    columns: Vec<String>,
}

const MANIFEST_FORMAT: u32 = 1;

fn columns(vary_keys: &[&str]) -> Vec<String> {
    let mut c = vec!["seed".to_string(), "scheme".to_string()];
    c.extend(vary_keys.iter().map(|k| k.to_string()));
    c.push("status".into());
    c.extend(METRICS.iter().map(|(n, _)| n.to_string()));
    c
}

/// The sections the reference depends on: a varied key in one of them makes every run
/// compute its own reference. Planned scenarios: the planner's inputs (`road`, `host`,
/// `actors`, `planner`) and `vehicle`; others: `reference`, `optimizer` (its `dt` samples
/// segments), `vehicle` (the wheelbase), and `road`/`host` (which would make it planned).
pub fn reference_sections(planned: bool) -> &'static [&'static str] {
    if planned {
        &["road", "host", "actors", "planner", "vehicle"]
    } else {
        &["reference", "optimizer", "vehicle", "road", "host"]
    }
}

fn top_section(key: &str) -> &str {
    let first = key.split('.').next().unwrap_or(key);
    first.split('[').next().unwrap_or(first)
}

/// Everything fixed across the runs.
struct Setup<'a> {
    ls: &'a LoadedScenario,
    base: toml::Table,
    vary: &'a [Vary],
    /// The shared reference, when no varied key touches [`reference_sections`].
    reference: Option<Reference>,
}

impl Setup<'_> {
    /// The scenario with `edits` applied, validated.
    fn scenario(&self, edits: &[(&str, toml::Value)]) -> Result<Scenario> {
        let mut t = self.base.clone();
        for (k, v) in edits {
            set_dotted(&mut t, k, v.clone()).map_err(|e| anyhow!(e))?;
        }
        let sc: Scenario = toml::Value::Table(t)
            .try_into()
            .map_err(|e: toml::de::Error| anyhow!("{}", e.message().trim()))?;
        sc.validate()?;
        Ok(sc)
    }

    /// One run.
    fn run(&self, seed: u64, scheme: &str) -> Row {
        let values: Vec<toml::Value> = self.vary.iter().map(|v| v.draw(seed)).collect();
        let result = (|| -> Result<[Option<f64>; NM]> {
            let mut edits: Vec<(&str, toml::Value)> = self
                .vary
                .iter()
                .zip(&values)
                .map(|(v, x)| (v.key.as_str(), x.clone()))
                .collect();
            edits.push(("controller.scheme", toml::Value::String(scheme.into())));
            let mut scenario = self.scenario(&edits)?;
            scenario.simulation.seed = seed;
            let ls = LoadedScenario {
                scenario,
                base: self.ls.base.clone(),
                origin: format!("{} (seed {seed}, scheme {scheme})", self.ls.origin),
                commonroad: None,
            };
            let reference = match &self.reference {
                Some(r) => r.clone(),
                None => io::load_reference(&ls, None)?,
            };
            let p = Prepared {
                settings: ls.scenario.closed_loop_settings(),
                reference,
                plan: None,
            };
            let (_, res) = run::simulate(&p, &ls.origin, false)?;
            Ok(metric_values(&res.metrics, run::safety(&ls, &res).as_ref()))
        })();
        let (status, metrics) = match result {
            Ok(m) => ("ok".to_string(), m),
            Err(e) => (
                format!("error: {e:#}").replace(['\n', '\r'], " "),
                [None; NM],
            ),
        };
        Row {
            seed,
            scheme: scheme.to_string(),
            params: values.iter().map(value_text).collect(),
            status,
            metrics,
        }
    }
}

/// Runs the sweep and writes its outputs.
pub fn sweep(ls: &LoadedScenario, o: &SweepOptions) -> Result<()> {
    let mut keys = BTreeSet::new();
    for v in &o.vary {
        if !keys.insert(v.key.as_str()) {
            bail!("--vary {}: the key is varied twice", v.key);
        }
    }
    let base = toml::Table::try_from(&ls.scenario).context("the scenario as TOML")?;
    let mut setup = Setup {
        ls,
        base,
        vary: &o.vary,
        reference: None,
    };
    // Every key and value is checked once on its own, so that a typo stops the sweep
    // before it starts, with the key and the SPEC named.
    for v in &o.vary {
        for probe in v.probes() {
            setup
                .scenario(&[(&v.key, probe.clone())])
                .with_context(|| {
                    format!(
                        "--vary {v}: {} = {} is not accepted",
                        v.key,
                        value_text(&probe)
                    )
                })?;
        }
    }
    let schemes = if o.schemes.is_empty() {
        let s = setup
            .base
            .get("controller")
            .and_then(|c| c.get("scheme"))
            .and_then(toml::Value::as_str)
            .context("the scenario has no controller.scheme")?;
        vec![s.to_string()]
    } else {
        o.schemes.clone()
    };
    let mut seen = BTreeSet::new();
    for s in &schemes {
        if !seen.insert(s.as_str()) {
            bail!("--scheme {s} is given twice");
        }
        setup
            .scenario(&[("controller.scheme", toml::Value::String(s.clone()))])
            .with_context(|| format!("--scheme {s}: not a scheme of controller.scheme"))?;
    }
    let sections = reference_sections(ls.scenario.is_planned());
    let shared = !o
        .vary
        .iter()
        .any(|v| sections.contains(&top_section(&v.key)));
    if shared {
        let t = Instant::now();
        setup.reference = Some(io::load_reference(ls, None)?);
        eprintln!(
            "reference computed once in {:.2} s and shared by all runs",
            t.elapsed().as_secs_f64()
        );
    } else {
        eprintln!(
            "a varied key lies in [{}]: each run computes its own reference",
            sections.join("], [")
        );
    }
    let tasks: Vec<(u64, &str)> = (0..o.seeds.len())
        .filter(|&k| o.shard.contains(k))
        .flat_map(|k| {
            let seed = o.seeds.start + k;
            schemes.iter().map(move |s| (seed, s.as_str()))
        })
        .collect();
    let pool = match o.jobs {
        Some(0) => bail!("--jobs must be at least 1"),
        Some(n) => rayon::ThreadPoolBuilder::new().num_threads(n),
        None => rayon::ThreadPoolBuilder::new(),
    }
    .build()
    .context("cannot start the worker threads")?;
    let bar = progress_bar(tasks.len() as u64);
    let t = Instant::now();
    let rows: Vec<Row> = pool.install(|| {
        tasks
            .par_iter()
            .map(|&(seed, scheme)| {
                let row = setup.run(seed, scheme);
                bar.inc(1);
                row
            })
            .collect()
    });
    bar.finish_and_clear();
    let wall = t.elapsed().as_secs_f64();
    let manifest = Manifest {
        format: MANIFEST_FORMAT,
        mptrack_version: env!("CARGO_PKG_VERSION").to_string(),
        scenario: ls.origin.clone(),
        scenario_toml: toml::to_string(&ls.scenario).context("the scenario as TOML")?,
        seeds: o.seeds.to_string(),
        vary: o.vary.iter().map(ToString::to_string).collect(),
        schemes: schemes.clone(),
        shard: o.shard.to_string(),
        reference_shared: shared,
        columns: columns(&o.vary.iter().map(|v| v.key.as_str()).collect::<Vec<_>>()),
    };
    let summary = write_outputs(&o.out, &manifest, rows)?;
    println!(
        "{}: {} runs in {wall:.2} s on {} threads (shard {})",
        ls.origin,
        tasks.len(),
        pool.current_num_threads(),
        o.shard
    );
    print_summary(&summary);
    println!("wrote {}", o.out.display());
    Ok(())
}

fn progress_bar(len: u64) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
    b.set_style(
        ProgressStyle::with_template(
            "{spinner} sweep [{bar:40}] {pos}/{len} runs {elapsed_precise} eta {eta}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    b
}

// ---------------------------------------------------------------------------------------
// Outputs: runs.csv, summary.json, sweep.json, distributions.svg/png.

/// Sorts the rows and writes every output; returns the summary.
fn write_outputs(out: &Path, m: &Manifest, mut rows: Vec<Row>) -> Result<serde_json::Value> {
    let order: BTreeMap<&str, usize> = m
        .schemes
        .iter()
        .enumerate()
        .map(|(i, s)| (s.as_str(), i))
        .collect();
    rows.sort_by_key(|r| (r.seed, order.get(r.scheme.as_str()).copied()));
    io::ensure_dir(out)?;
    let path = out.join("runs.csv");
    let mut w = csv::Writer::from_path(&path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    w.write_record(&m.columns)?;
    for r in &rows {
        let mut rec = vec![r.seed.to_string(), r.scheme.clone()];
        rec.extend(r.params.iter().cloned());
        rec.push(r.status.clone());
        rec.extend(
            r.metrics
                .iter()
                .map(|v| v.map(io::format_num).unwrap_or_default()),
        );
        w.write_record(&rec)?;
    }
    w.flush()
        .with_context(|| format!("cannot write {}", path.display()))?;
    let summary = summary(m, &rows);
    io::write_json(&out.join("summary.json"), &summary)?;
    io::write_json(&out.join("sweep.json"), &serde_json::to_value(m)?)?;
    if let Some(fig) = distributions(m, &rows) {
        crate::plot::write_figure(&fig, &out.join("distributions"))?;
    }
    Ok(summary)
}

/// Sorted finite values of metric `i` over the successful rows of `scheme`.
fn sample(rows: &[Row], scheme: &str, i: usize) -> Vec<f64> {
    let mut v: Vec<f64> = rows
        .iter()
        .filter(|r| r.scheme == scheme && r.ok())
        .filter_map(|r| r.metrics[i])
        .filter(|x| x.is_finite())
        .collect();
    v.sort_by(f64::total_cmp);
    v
}

/// `summary.json`.
fn summary(m: &Manifest, rows: &[Row]) -> serde_json::Value {
    let schemes: Vec<serde_json::Value> = m
        .schemes
        .iter()
        .map(|s| {
            let mine: Vec<&Row> = rows.iter().filter(|r| &r.scheme == s).collect();
            let errors = mine.iter().filter(|r| !r.ok()).count();
            let failures = mine
                .iter()
                .filter(|r| !r.ok() || r.metrics[QP_FAILURES].is_some_and(|f| f > 0.0))
                .count();
            let collisions = mine
                .iter()
                .filter(|r| r.metrics[COLLISION].is_some_and(|c| c > 0.0))
                .count();
            let metrics: serde_json::Map<String, serde_json::Value> = METRICS
                .iter()
                .enumerate()
                .map(|(i, (name, unit))| {
                    let v = sample(rows, s, i);
                    let stat = |p: f64| {
                        if v.is_empty() {
                            serde_json::Value::Null
                        } else {
                            json!(percentile(&v, p))
                        }
                    };
                    (
                        name.to_string(),
                        json!({"unit": unit, "n": v.len(), "p50": stat(0.5), "p95": stat(0.95), "max": stat(1.0)}),
                    )
                })
                .collect();
            json!({
                "scheme": s,
                "runs": mine.len(),
                "errors": errors,
                "failures": failures,
                "collisions": collisions,
                "metrics": metrics,
            })
        })
        .collect();
    json!({
        "scenario": m.scenario,
        "seeds": m.seeds,
        "vary": m.vary,
        "percentile": "nearest rank",
        "schemes": schemes,
    })
}

fn print_summary(s: &serde_json::Value) {
    let Some(schemes) = s["schemes"].as_array() else {
        return;
    };
    println!(
        "{:<14} {:>6} {:>8} {:>10} {:>11} {:>11} {:>11} {:>11}",
        "scheme",
        "runs",
        "failed",
        "collisions",
        "lat RMS p50",
        "lat RMS p95",
        "lat RMS max",
        "jerk p95"
    );
    println!(
        "{:<14} {:>6} {:>8} {:>10} {:>11} {:>11} {:>11} {:>11}",
        "", "", "", "", "[m]", "[m]", "[m]", "[m/s^3]"
    );
    let f = |v: &serde_json::Value| v.as_f64().map_or("-".into(), |x| format!("{x:.4}"));
    for sc in schemes {
        let lat = &sc["metrics"]["rms_lat"];
        println!(
            "{:<14} {:>6} {:>8} {:>10} {:>11} {:>11} {:>11} {:>11}",
            sc["scheme"].as_str().unwrap_or(""),
            sc["runs"].as_u64().unwrap_or(0),
            sc["failures"].as_u64().unwrap_or(0),
            sc["collisions"].as_u64().unwrap_or(0),
            f(&lat["p50"]),
            f(&lat["p95"]),
            f(&lat["max"]),
            f(&sc["metrics"]["max_jerk"]["p95"]),
        );
    }
}

/// The metrics drawn in `distributions.svg`, with their axis labels.
const PLOTTED: [(&str, &str); 7] = [
    ("rms_lat", "lateral RMS [m]"),
    ("max_lat", "max |lateral error| [m]"),
    ("rms_heading", "heading RMS [rad]"),
    ("rms_speed", "speed RMS [m/s]"),
    ("max_jerk", "max |jerk| [m/s^3]"),
    ("max_steer_rate", "max |steer rate| [rad/s]"),
    ("min_clearance", "min clearance [m]"),
];
/// Half width of a scheme's box, in scheme slots.
const BOX_HALF_WIDTH: f64 = 0.3;
/// Half width of the points' horizontal scatter, in scheme slots.
const JITTER_HALF_WIDTH: f64 = 0.22;
/// Height of one distribution panel, px.
const PANEL_HEIGHT_PX: u32 = 280;

/// Strip plots with boxes (quartiles by nearest rank, median line) per metric, the
/// schemes side by side; `None` when no run succeeded.
fn distributions(m: &Manifest, rows: &[Row]) -> Option<Figure> {
    let names = m
        .schemes
        .iter()
        .enumerate()
        .map(|(i, s)| format!("{i} = {s}"))
        .collect::<Vec<_>>()
        .join(", ");
    let mut panels = Vec::new();
    for (name, label) in PLOTTED {
        let i = METRICS.iter().position(|(n, _)| *n == name)?;
        let samples: Vec<Vec<f64>> = m.schemes.iter().map(|s| sample(rows, s, i)).collect();
        if samples.iter().all(Vec::is_empty) {
            continue;
        }
        let mut p = Panel::new(
            format!("{label} over {} seeds", m.seeds),
            format!("scheme ({names})"),
            label,
        );
        for (j, v) in samples.iter().enumerate() {
            if v.is_empty() {
                continue;
            }
            let x0 = j as f64;
            // Golden-ratio spread: deterministic, even, and independent of the values.
            let jitter = |k: usize| ((k as f64 * 0.618_033_988_75).fract() - 0.5) * 2.0;
            let xs = (0..v.len())
                .map(|k| x0 + JITTER_HALF_WIDTH * jitter(k))
                .collect();
            let lbl = if panels.is_empty() {
                m.schemes[j].clone()
            } else {
                String::new()
            };
            p.series.push(
                Series::new(lbl, xs, v.clone())
                    .with_style(LineStyle::Points)
                    .with_color(j),
            );
            let (q1, q2, q3) = (percentile(v, 0.25), percentile(v, 0.5), percentile(v, 0.75));
            let (l, r) = (x0 - BOX_HALF_WIDTH, x0 + BOX_HALF_WIDTH);
            p.polygons.push(Polygon {
                points: vec![(l, q1), (r, q1), (r, q3), (l, q3)],
                color: Some(j),
                filled: true,
                label: None,
            });
            p.series
                .push(Series::new("", vec![l, r], vec![q2, q2]).with_color(7));
        }
        p.x_range = Some((-0.5, m.schemes.len() as f64 - 0.5));
        p.legend = LegendPosition::UpperRight;
        panels.push(p);
    }
    if panels.is_empty() {
        return None;
    }
    let mut fig = Figure::new(panels);
    fig.height = PANEL_HEIGHT_PX * fig.panels.len() as u32;
    Some(fig)
}

// ---------------------------------------------------------------------------------------
// Merge.

fn read_manifest(dir: &Path) -> Result<Manifest> {
    let path = dir.join("sweep.json");
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "cannot read {} (is {} the output of `mptrack sweep`?)",
            path.display(),
            dir.display()
        )
    })?;
    let m: Manifest =
        serde_json::from_str(&text).with_context(|| format!("in {}", path.display()))?;
    if m.format != MANIFEST_FORMAT {
        bail!(
            "{}: format {} is not {MANIFEST_FORMAT}",
            path.display(),
            m.format
        );
    }
    Ok(m)
}

fn read_rows(dir: &Path, m: &Manifest) -> Result<Vec<Row>> {
    let path = dir.join("runs.csv");
    let mut r =
        csv::Reader::from_path(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let header: Vec<String> = r.headers()?.iter().map(str::to_string).collect();
    if header != m.columns {
        bail!(
            "{}: the header is not the columns of its sweep.json",
            path.display()
        );
    }
    let nv = m.vary.len();
    let mut rows = Vec::new();
    for (line, rec) in r.records().enumerate() {
        let at = || format!("{} row {}", path.display(), line + 2);
        let rec = rec.with_context(at)?;
        let seed: u64 = rec[0].parse().with_context(|| format!("{}: seed", at()))?;
        let mut metrics = [None; NM];
        for (i, slot) in metrics.iter_mut().enumerate() {
            let t = &rec[3 + nv + i];
            if !t.is_empty() {
                *slot = Some(
                    t.parse::<f64>()
                        .with_context(|| format!("{}: {}", at(), METRICS[i].0))?,
                );
            }
        }
        rows.push(Row {
            seed,
            scheme: rec[1].to_string(),
            params: (0..nv).map(|k| rec[2 + k].to_string()).collect(),
            status: rec[2 + nv].to_string(),
            metrics,
        });
    }
    Ok(rows)
}

/// `mptrack sweep merge DIR... --out DIR`.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<()> {
    let mut first: Option<(Manifest, &Path)> = None;
    let mut shards: BTreeMap<u64, &Path> = BTreeMap::new();
    let mut rows = Vec::new();
    for dir in dirs {
        let m = read_manifest(dir)?;
        let shard: Shard = m
            .shard
            .parse()
            .map_err(|e: String| anyhow!("{}/sweep.json: {e}", dir.display()))?;
        if let Some((f, fdir)) = &first {
            let fshard: Shard = f.shard.parse().map_err(|e: String| anyhow!(e))?;
            let differs = [
                ("mptrack_version", f.mptrack_version == m.mptrack_version),
                (
                    "scenario_toml (the scenario)",
                    f.scenario_toml == m.scenario_toml,
                ),
                ("seeds", f.seeds == m.seeds),
                ("vary", f.vary == m.vary),
                ("schemes", f.schemes == m.schemes),
                ("columns", f.columns == m.columns),
                ("the shard count n of i/n", fshard.count == shard.count),
            ]
            .into_iter()
            .find(|(_, same)| !same);
            if let Some((field, _)) = differs {
                bail!(
                    "{} and {} are not shards of one sweep: their sweep.json differ in {field}",
                    fdir.display(),
                    dir.display()
                );
            }
        }
        if let Some(other) = shards.insert(shard.index, dir) {
            bail!(
                "{} and {} are both shard {shard}: their runs overlap",
                other.display(),
                dir.display()
            );
        }
        let seeds: SeedRange = m.seeds.parse().map_err(|e: String| anyhow!(e))?;
        let mine = read_rows(dir, &m)?;
        let expected = (0..seeds.len()).filter(|&k| shard.contains(k)).count() * m.schemes.len();
        for r in &mine {
            let ok = (seeds.start..=seeds.end).contains(&r.seed)
                && shard.contains(r.seed - seeds.start)
                && m.schemes.contains(&r.scheme);
            if !ok {
                bail!(
                    "{}/runs.csv: the row of seed {} and scheme {} is not in shard {shard} of seeds {}",
                    dir.display(),
                    r.seed,
                    r.scheme,
                    m.seeds
                );
            }
        }
        if mine.len() != expected {
            bail!(
                "{}/runs.csv has {} rows, shard {shard} has {expected} runs: incomplete output",
                dir.display(),
                mine.len()
            );
        }
        rows.extend(mine);
        if first.is_none() {
            first = Some((m, dir));
        }
    }
    let (mut m, _) = first.context("no input folders")?;
    let count: Shard = m.shard.parse().map_err(|e: String| anyhow!(e))?;
    let missing: Vec<String> = (0..count.count)
        .filter(|i| !shards.contains_key(i))
        .map(|i| format!("{i}/{}", count.count))
        .collect();
    if !missing.is_empty() {
        // Name what was found too, so that a job array's failed or cancelled tasks can be
        // told apart from a mistyped folder.
        let found: Vec<String> = shards
            .iter()
            .map(|(i, dir)| format!("{i}/{} in {}", count.count, dir.display()))
            .collect();
        let rerun: Vec<String> = missing.iter().map(|s| format!("--shard {s}")).collect();
        bail!(
            "missing shards: {} (the input folders hold {}); run {} and merge again",
            missing.join(", "),
            found.join(", "),
            rerun.join(", ")
        );
    }
    let mut seen = BTreeSet::new();
    for r in &rows {
        if !seen.insert((r.seed, r.scheme.as_str())) {
            bail!(
                "seed {} with scheme {} appears twice in the inputs",
                r.seed,
                r.scheme
            );
        }
    }
    m.shard = Shard { index: 0, count: 1 }.to_string();
    let n = rows.len();
    let summary = write_outputs(out, &m, rows)?;
    println!("merged {n} runs of {} folders", dirs.len());
    print_summary(&summary);
    println!("wrote {}", out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse() {
        assert_eq!(
            parse_spec("uniform(2.8, 5.2)").unwrap(),
            Spec::Uniform(2.8, 5.2)
        );
        assert_eq!(
            parse_spec("normal(0,0.01)").unwrap(),
            Spec::Normal(0.0, 0.01)
        );
        assert_eq!(
            parse_spec("choice(nominal,\"measured\")").unwrap(),
            Spec::Choice(vec!["nominal".into(), "measured".into()])
        );
        assert_eq!(
            parse_spec("choice([1, 2], [3, 4])").unwrap(),
            Spec::Choice(vec![
                toml::Value::Array(vec![1.into(), 2.into()]),
                toml::Value::Array(vec![3.into(), 4.into()]),
            ])
        );
        assert_eq!(parse_spec("4").unwrap(), Spec::Fixed(4.into()));
        assert_eq!(parse_spec("full").unwrap(), Spec::Fixed("full".into()));
        for bad in [
            "uniform(1)",
            "uniform(2,1)",
            "normal(0,-1)",
            "gauss(0,1)",
            "uniform(1,2",
            "choice()",
            "uniform(a,b)",
        ] {
            assert!(parse_spec(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn seed_range_and_shard_parse() {
        assert_eq!(
            "1..100".parse::<SeedRange>().unwrap(),
            SeedRange { start: 1, end: 100 }
        );
        assert_eq!("7".parse::<SeedRange>().unwrap().len(), 1);
        assert!("5..1".parse::<SeedRange>().is_err());
        assert_eq!(
            "3/10".parse::<Shard>().unwrap(),
            Shard {
                index: 3,
                count: 10
            }
        );
        assert!("10/10".parse::<Shard>().is_err());
        assert!("1/0".parse::<Shard>().is_err());
    }

    #[test]
    fn shards_partition_the_seeds() {
        let n = 3;
        for k in 0..20 {
            let owners = (0..n)
                .filter(|&i| Shard { index: i, count: n }.contains(k))
                .count();
            assert_eq!(owners, 1);
        }
    }

    #[test]
    fn set_dotted_creates_tables_and_coerces_integers() {
        let mut t: toml::Table =
            toml::from_str("[plant]\nsteer_lag = 4.0\nlist = [{a = 1}]").unwrap();
        set_dotted(&mut t, "plant.steer_lag", 3.into()).unwrap();
        assert_eq!(t["plant"]["steer_lag"], toml::Value::Float(3.0));
        set_dotted(&mut t, "plant.noise.delta_std", 0.5.into()).unwrap();
        assert_eq!(t["plant"]["noise"]["delta_std"], toml::Value::Float(0.5));
        set_dotted(&mut t, "plant.list[0].a", 2.into()).unwrap();
        assert_eq!(t["plant"]["list"][0]["a"], toml::Value::Integer(2));
        assert!(
            set_dotted(&mut t, "plant.steer_lag.x", 1.into())
                .unwrap_err()
                .contains("plant.steer_lag")
        );
        assert!(set_dotted(&mut t, "plant.list[3].a", 1.into()).is_err());
    }

    #[test]
    fn fnv1a64_matches_the_published_test_vectors() {
        // From the FNV reference test suite (Fowler, Noll, Vo; draft-eastlake-fnv).
        assert_eq!(fnv1a64(""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64("a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64("foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn draws_depend_on_seed_and_key_only() {
        let a: Vary = "plant.steer_lag=uniform(2,4)".parse().unwrap();
        let b: Vary = "plant.accel_lag=uniform(2,4)".parse().unwrap();
        assert_eq!(a.draw(5), a.draw(5));
        assert_ne!(a.draw(5), a.draw(6));
        assert_ne!(a.draw(5), b.draw(5));
        for seed in 0..200 {
            let x = a.draw(seed).as_float().unwrap();
            assert!((2.0..4.0).contains(&x), "{x}");
        }
    }
}
