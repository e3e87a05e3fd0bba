//! Text of the report: HTML escaping and number formats.

/// HTML-escapes text for element content and attribute values.
pub(super) fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// `v` with `decimals` decimals, trailing zeros (and a trailing point) dropped, no `-0`.
pub(super) fn fmt_fixed(v: f64, decimals: usize) -> String {
    let mut s = format!("{v:.decimals$}");
    if s.contains('.') {
        let t = s.trim_end_matches('0').trim_end_matches('.').len();
        s.truncate(t);
    }
    if s == "-0" { "0".to_owned() } else { s }
}

/// A parameter value for prose: up to 4 decimals, trailing zeros dropped.
pub(super) fn fmt_plain(v: f64) -> String {
    fmt_fixed(v, 4)
}

/// A metric value: four significant digits (`0.01230`, `12.35`, `1234`), scientific
/// notation below 1e-3 and from 1e6 on; integers as integers.
pub(super) fn fmt_sig(x: f64) -> String {
    if !x.is_finite() {
        return "n/a".to_owned();
    }
    if x == 0.0 {
        return "0".to_owned();
    }
    let a = x.abs();
    if !(1e-3..1e6).contains(&a) {
        return format!("{x:.3e}");
    }
    let mag = a.log10().floor() as i32;
    let decimals = (3 - mag).clamp(0, 6) as usize;
    format!("{x:.decimals$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn report_number_formats() {
        assert_eq!(fmt_sig(0.0123), "0.01230");
        assert_eq!(fmt_sig(1234.4), "1234");
        assert_eq!(fmt_sig(-2.5), "-2.500");
        assert_eq!(fmt_sig(0.0), "0");
        assert_eq!(fmt_sig(1.5e-5), "1.500e-5");
        assert_eq!(fmt_sig(f64::NAN), "n/a");
        assert_eq!(fmt_fixed(-0.001, 2), "0");
        assert_eq!(fmt_fixed(3.50, 2), "3.5");
        assert_eq!(fmt_fixed(120.0, 1), "120");
        assert_eq!(esc("a<b & \"c\"'"), "a&lt;b &amp; &quot;c&quot;&#39;");
    }
}
