//! `mptrack sweep merge`: the output folders of `--shard i/n` sweeps, checked to be the
//! shards of one sweep, complete and disjoint, written as one unsharded sweep.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};

use super::spec::{SeedRange, Shard};
use super::stats::{MANIFEST_FORMAT, METRICS, Manifest, NM, Row, print_summary, write_outputs};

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
