//! Positions in a scenario's TOML text: which dotted key a line sets, and on which line a
//! key is set. They turn a parser's byte offset into `section.field`, and a validation
//! error's `section.field` into a line, so that every error of a scenario file names both.
//!
//! The text is read line by line, as TOML is written by hand: `[table]` and `[[array]]`
//! headers (the `i`-th `[[actors]]` is the table `actors[i]`), `key = value` lines (bare,
//! quoted or dotted keys), and values that continue over several lines inside brackets
//! or braces (those lines belong to the key that opened them). It is a locator, not a
//! parser: the `toml` crate has already accepted or rejected the text.

/// The 1-based line and column (in characters) of byte `offset` of `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// One line's role: the dotted key it sets (or whose value it continues), if any.
fn keys_by_line(text: &str) -> Vec<Option<String>> {
    let mut out = Vec::new();
    let mut table = String::new();
    let mut arrays: Vec<(String, usize)> = Vec::new();
    let mut open: Option<String> = None;
    let mut depth: i64 = 0;
    for raw in text.lines() {
        let line = strip_comment(raw).trim();
        if depth > 0 {
            out.push(open.clone());
            depth += bracket_balance(line);
            if depth <= 0 {
                depth = 0;
                open = None;
            }
            continue;
        }
        if line.is_empty() {
            out.push(None);
            continue;
        }
        if let Some(name) = line.strip_prefix("[[").and_then(|l| l.split("]]").next()) {
            let name = dotted(name);
            let count = match arrays.iter_mut().find(|(n, _)| *n == name) {
                Some((_, c)) => {
                    *c += 1;
                    *c - 1
                }
                None => {
                    arrays.push((name.clone(), 1));
                    0
                }
            };
            table = format!("{name}[{count}]");
            out.push(Some(table.clone()));
            continue;
        }
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.split(']').next()) {
            table = dotted(name);
            out.push(Some(table.clone()));
            continue;
        }
        match split_key(line) {
            Some((key, value)) => {
                let path = if table.is_empty() {
                    dotted(key)
                } else {
                    format!("{table}.{}", dotted(key))
                };
                depth = bracket_balance(value).max(0);
                if depth > 0 {
                    open = Some(path.clone());
                }
                out.push(Some(path));
            }
            None => out.push(None),
        }
    }
    out
}

/// The dotted key that line `line` (1-based) sets or continues, or the table it heads.
pub fn key_at_line(text: &str, line: usize) -> Option<String> {
    keys_by_line(text)
        .get(line.checked_sub(1)?)
        .cloned()
        .flatten()
}

/// The 1-based line that sets `field` (a dotted path such as `optimizer.beta`,
/// `actors[2].speed` or `optimizer.state_weight[3]`): the line of the longest prefix of the
/// path that the text sets as a key (an array element is set by its array's key line).
/// `None` when the text does not write it (a default value).
pub fn line_of_field(text: &str, field: &str) -> Option<usize> {
    let keys = keys_by_line(text);
    let mut path = field.to_string();
    loop {
        // The first line of a key (continuation lines repeat it).
        if let Some(i) = keys
            .iter()
            .position(|k| k.as_deref() == Some(path.as_str()))
        {
            return Some(i + 1);
        }
        let cut = path.rfind(['.', '['])?;
        path.truncate(cut);
        if path.is_empty() {
            return None;
        }
    }
}

/// The line without a `#` comment (a `#` inside a quoted string is kept).
fn strip_comment(line: &str) -> &str {
    let mut quote: Option<char> = None;
    for (i, c) in line.char_indices() {
        match (quote, c) {
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), _) if c == q => quote = None,
            (None, '#') => return &line[..i],
            _ => {}
        }
    }
    line
}

/// `key = value` split at the first `=` outside quotes.
fn split_key(line: &str) -> Option<(&str, &str)> {
    let mut quote: Option<char> = None;
    for (i, c) in line.char_indices() {
        match (quote, c) {
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), _) if c == q => quote = None,
            (None, '=') => return Some((line[..i].trim(), &line[i + 1..])),
            _ => {}
        }
    }
    None
}

/// A key as a dotted path: the parts trimmed and unquoted.
fn dotted(key: &str) -> String {
    key.split('.')
        .map(|p| p.trim().trim_matches('"').trim_matches('\''))
        .collect::<Vec<_>>()
        .join(".")
}

/// Opening minus closing brackets and braces outside quotes.
fn bracket_balance(s: &str) -> i64 {
    let mut quote: Option<char> = None;
    let mut n = 0;
    for c in s.chars() {
        match (quote, c) {
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), _) if c == q => quote = None,
            (None, '[' | '{') => n += 1,
            (None, ']' | '}') => n -= 1,
            _ => {}
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "name = \"x # not a comment\"\n\
                        [optimizer]\n\
                        beta = 0.5 # blend\n\
                        state_weight = [\n  1, 2,\n  3, 4, 5, 6,\n]\n\
                        [plant.noise]\n\
                        delta_std = 0.01\n\
                        [[actors]]\n\
                        name = \"a\"\n\
                        [[actors]]\n\
                        name = \"b\"\n\
                        speed = 3\n\
                        [road]\n\
                        segments = [{ line = 10.0 }, { arc = 5.0, curvature = 0.1 }]\n";

    #[test]
    fn lines_of_fields_as_validation_errors_name_them() {
        let cases = [
            ("name", Some(1)),
            ("optimizer.beta", Some(3)),
            ("optimizer.state_weight[4]", Some(4)),
            ("plant.noise.delta_std", Some(9)),
            ("actors[1].speed", Some(14)),
            ("actors[0].name", Some(11)),
            ("road.segments[1].curvature", Some(16)),
            ("optimizer.horizon", Some(2)),
            ("feedback.dt", None),
        ];
        for (field, line) in cases {
            assert_eq!(line_of_field(TEXT, field), line, "{field}");
        }
    }

    #[test]
    fn keys_of_lines_as_parse_errors_point_at_them() {
        assert_eq!(key_at_line(TEXT, 3).as_deref(), Some("optimizer.beta"));
        // A continuation line of a multi-line array belongs to its key.
        assert_eq!(
            key_at_line(TEXT, 5).as_deref(),
            Some("optimizer.state_weight")
        );
        assert_eq!(key_at_line(TEXT, 13).as_deref(), Some("actors[1].name"));
        assert_eq!(key_at_line(TEXT, 99), None);
    }

    #[test]
    fn line_and_column_of_a_byte_offset() {
        assert_eq!(line_col("ab\ncd", 0), (1, 1));
        assert_eq!(line_col("ab\ncd", 4), (2, 2));
        assert_eq!(line_col("ab\ncd", 99), (2, 3));
    }
}
