//! The grammar of `mptrack sweep`'s flags: the seed range `A..B`, the shard `i/n`, and
//! `--vary KEY=SPEC` (a distribution or a fixed TOML value for one dotted scenario key),
//! with the draw of a key's value for a seed and the edit of the scenario as TOML.

use std::fmt;
use std::str::FromStr;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::io;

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
    pub(super) fn len(self) -> u64 {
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
    pub(super) fn contains(self, k: u64) -> bool {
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
    pub(super) fn draw(&self, seed: u64) -> toml::Value {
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
    pub(super) fn probes(&self) -> Vec<toml::Value> {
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
pub(super) fn set_dotted(
    root: &mut toml::Table,
    key: &str,
    value: toml::Value,
) -> Result<(), String> {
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
pub(super) fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::Float(x) => io::format_num(*x),
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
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
