//! The controller's TOML text → [`ControllerConfig`], validated, with every error naming
//! its field (`section.field`) and, when the field is written in the text, its line.
//!
//! The text is parsed twice by the `toml` crate: once into its spanned document
//! ([`DeTable`]), to locate keys, and once into the settings. A parser's byte offset
//! becomes the dotted key whose key or value holds it; a validation error's field becomes
//! the line of its key.

use std::ops::Range;

use mptrack::control::ControllerConfig;
use mptrack::error::Error;
use toml::Spanned;
use toml::de::{DeTable, DeValue};

use crate::error::{Failure, line_u32};

/// The top-level keys of a scenario file (`mptrack_sim::scenario::SCENARIO_SECTIONS`, the
/// one list, defined with `Scenario`; a test checks that this copy equals it, so that the
/// C library need not link the simulator): a scenario file is also a controller
/// configuration, so these are accepted (and all but the controller's five sections
/// ignored); any other key is a typo and an error.
pub const SCENARIO_SECTIONS: [&str; 16] = [
    "name",
    "vehicle",
    "optimizer",
    "initial",
    "reference",
    "feedback",
    "controller",
    "baseline",
    "plant",
    "filter",
    "simulation",
    "road",
    "host",
    "actors",
    "planner",
    "faults",
];

/// Why a configuration was refused: the dotted field (`feedback.dt`, "" when the text as a
/// whole is at fault), its 1-based line in the text (0 when it is not written there) and a
/// message that starts with the field. For Rust callers of the same parser as the C API
/// (the ROS 2 node reads its `--config` file with it).
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// The offending field, dotted.
    pub field: String,
    /// Its 1-based line; 0 when unknown.
    pub line: u32,
    /// What is wrong, in words.
    pub message: String,
}

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for ConfigError {}

/// The controller's settings from TOML `bytes`, as `mptrack_controller_new` reads them
/// (unknown sections and keys refused, every setting validated), with the field and line of
/// an error.
pub fn controller_config(bytes: &[u8]) -> Result<ControllerConfig, ConfigError> {
    from_toml_bytes(bytes).map_err(|f| ConfigError {
        field: f.field.into_owned(),
        line: f.line,
        message: f.message.into_owned(),
    })
}

/// Parses and validates the controller's settings from TOML `bytes` (UTF-8).
pub(crate) fn from_toml_bytes(bytes: &[u8]) -> Result<ControllerConfig, Failure> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        Failure::settings(
            "",
            0,
            format!(
                "toml: the text is not UTF-8 (invalid byte at offset {})",
                e.valid_up_to()
            ),
        )
    })?;
    let doc = DeTable::parse(text).map_err(|e| parse_failure(text, None, &e))?;
    for (key, _) in doc.get_ref() {
        let name: &str = key.get_ref();
        if !SCENARIO_SECTIONS.contains(&name) {
            return Err(Failure::settings(
                name.to_string(),
                line_at(text, key.span().start),
                format!(
                    "{name}: unknown section (expected one of {})",
                    SCENARIO_SECTIONS.join(", ")
                ),
            ));
        }
    }
    let config: ControllerConfig =
        toml::from_str(text).map_err(|e| parse_failure(text, Some(doc.get_ref()), &e))?;
    config
        .validate()
        .map_err(|e| Failure::from(Error::Settings(e)).with_line_from(bytes))?;
    Ok(config)
}

/// The failure of a TOML parse or deserialization error: the field at its offset (with a
/// document to look in), the line and the column.
fn parse_failure(text: &str, doc: Option<&DeTable<'_>>, e: &toml::de::Error) -> Failure {
    let message = e.message().trim();
    let Some(span) = e.span() else {
        return Failure::settings("", 0, format!("toml: {message}"));
    };
    let (line, column) = line_col(text, span.start);
    let field = doc.and_then(|d| key_at(d, &span, "")).unwrap_or_default();
    let head = if field.is_empty() { "toml" } else { &field };
    let message = format!("{head}: {message} (line {line}, column {column})");
    Failure::settings(field, line_u32(line), message)
}

/// The dotted path of the innermost key (or array entry) whose key or value span holds the
/// error span `at`.
fn key_at(table: &DeTable<'_>, at: &Range<usize>, prefix: &str) -> Option<String> {
    let mut best: Option<(usize, String)> = None;
    visit(table, prefix, &mut |path, span| {
        if span.start <= at.start && at.end <= span.end.max(span.start + 1) {
            let len = span.end - span.start;
            if best.as_ref().is_none_or(|(l, _)| len <= *l) {
                best = Some((len, path.to_string()));
            }
        }
    });
    best.map(|(_, p)| p)
}

/// Calls `f(path, span)` for every key and value of `table`, depth first.
fn visit(table: &DeTable<'_>, prefix: &str, f: &mut impl FnMut(&str, Range<usize>)) {
    for (key, value) in table {
        let name: &str = key.get_ref();
        let path = if prefix.is_empty() {
            name.to_string()
        } else {
            format!("{prefix}.{name}")
        };
        f(&path, key.span());
        visit_value(value, &path, f);
    }
}

fn visit_value(value: &Spanned<DeValue<'_>>, path: &str, f: &mut impl FnMut(&str, Range<usize>)) {
    f(path, value.span());
    match value.get_ref() {
        DeValue::Table(t) => visit(t, path, f),
        DeValue::Array(a) => {
            for (i, item) in a.iter().enumerate() {
                visit_value(item, &format!("{path}[{i}]"), f);
            }
        }
        _ => {}
    }
}

/// The 1-based line of the dotted `field` (`optimizer.state_weight[2]`) in TOML `bytes`,
/// or 0 when the text does not set it (a default) or cannot be parsed.
pub(crate) fn line_of(bytes: &[u8], field: &str) -> u32 {
    let Ok(text) = std::str::from_utf8(bytes) else {
        return 0;
    };
    let Ok(doc) = DeTable::parse(text) else {
        return 0;
    };
    let mut found = None;
    visit(doc.get_ref(), "", &mut |path, span| {
        if found.is_none() && path == field {
            found = Some(span.start);
        }
    });
    // `feedback.dt` may be reported for the whole of `feedback.error_weight[0]`'s array:
    // without an exact match, the field without its index.
    if found.is_none()
        && let Some((base, _)) = field.split_once('[')
    {
        visit(doc.get_ref(), "", &mut |path, span| {
            if found.is_none() && path == base {
                found = Some(span.start);
            }
        });
    }
    found.map_or(0, |offset| line_at(text, offset))
}

/// The 1-based line and column (in characters) of byte `offset` of `text`.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

fn line_at(text: &str, offset: usize) -> u32 {
    line_u32(line_col(text, offset).0)
}
