//! The runs of a sweep: the scenario edited per run, the reference shared when no varied
//! key touches what it depends on, the `(seed, scheme)` pairs of the shard on a thread
//! pool, and the outputs written.

use std::collections::BTreeSet;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use mptrack::reference::Reference;
use mptrack_sim::scenario::Scenario;
use rayon::prelude::*;

use super::spec::{SeedRange, Shard, Vary, set_dotted, value_text};
use super::stats::{
    MANIFEST_FORMAT, Manifest, NM, Row, columns, metric_values, print_summary, write_outputs,
};
use crate::pipeline::{self, Prepared};
use crate::scenario_file::{self, LoadedScenario};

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
                None => scenario_file::load_reference(&ls, None)?,
            };
            let p = Prepared {
                settings: ls.scenario.closed_loop_settings(),
                reference,
                plan: None,
            };
            let (_, res) = pipeline::simulate(&p, &ls.origin, false)?;
            Ok(metric_values(
                &res.metrics,
                pipeline::safety(&ls, &res).as_ref(),
            ))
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
        setup.reference = Some(scenario_file::load_reference(ls, None)?);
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
