//! Reference trajectories from CSV text (the controller crate takes no file formats).

use crate::error::{Error, ParseError};
use mptrack::model::State;
use mptrack::reference::Reference;

/// Parses a CSV text with a header row. Columns are found by name: `t, s, y, theta, v`
/// are required, `delta, alpha` optional (default 0); other columns are ignored; lines
/// starting with `#` are comments. Errors name the line of the file (1-based, counting the
/// header and the comments), as an editor shows it.
pub fn from_csv_str(text: &str) -> Result<Reference, Error> {
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    let headers = rdr
        .headers()
        .map_err(|e| ParseError::new("csv", format!("header row: {e}")).at_line(1))?
        .clone();
    let col = |name: &str| headers.iter().position(|h| h == name);
    let required = ["t", "s", "y", "theta", "v"];
    let mut cols = [None; 7];
    for (j, name) in ["t", "s", "y", "theta", "delta", "v", "alpha"]
        .iter()
        .enumerate()
    {
        cols[j] = col(name);
        if cols[j].is_none() && required.contains(name) {
            return Err(ParseError::new(
                "csv",
                format!(
                    "missing column `{name}` (found: {})",
                    headers.iter().collect::<Vec<_>>().join(", ")
                ),
            )
            .in_field(*name, None)
            .into());
        }
    }
    // The file line of each record: the lines that are neither comments nor blank, after
    // the header (numeric references have no quoted line breaks).
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| {
            let l = l.trim();
            !l.is_empty() && !l.starts_with('#')
        })
        .map(|(i, _)| i + 1)
        .skip(1);
    let mut t = Vec::new();
    let mut x = Vec::new();
    for rec in rdr.records() {
        let row = lines.next().unwrap_or(0);
        let rec =
            rec.map_err(|e| ParseError::new("csv", format!("line {row}: {e}")).at_line(row))?;
        let mut vals = [0.0; 7];
        for (j, c) in cols.iter().enumerate() {
            if let Some(c) = c {
                let name = ["t", "s", "y", "theta", "delta", "v", "alpha"][j];
                let field = rec.get(*c).unwrap_or("");
                let at = |what: String| {
                    ParseError::new("csv", format!("line {row}, column `{name}`: {what}"))
                        .at_line(row)
                        .in_field(name, Some(field.to_string()))
                };
                let v: f64 = field
                    .parse()
                    .map_err(|_| at(format!("`{field}` is not a number")))?;
                if !v.is_finite() {
                    return Err(at(format!("value `{field}` is not finite")).into());
                }
                vals[j] = v;
            }
        }
        if let Some(&prev) = t.last()
            && vals[0] <= prev
        {
            return Err(ParseError::new(
                "csv",
                format!(
                    "line {row}: t = {} does not increase (previous t = {prev})",
                    vals[0]
                ),
            )
            .at_line(row)
            .in_field(
                "t",
                Some(rec.get(cols[0].unwrap_or(0)).unwrap_or("").to_string()),
            )
            .into());
        }
        t.push(vals[0]);
        x.push(State::new(
            vals[1], vals[2], vals[3], vals[4], vals[5], vals[6],
        ));
    }
    // Rows are finite and increasing by now: what is left is the row count.
    Reference::new(t, x).map_err(|e| match e {
        mptrack::Error::Reference(r) => ParseError::new("csv", r.to_string()).into(),
        e => e.into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_non_increasing_time_and_nan() {
        let e = from_csv_str("t,s,y,theta,v\n0,0,0,0,1\n0,1,0,0,1\n").unwrap_err();
        assert!(e.to_string().contains("does not increase"), "{e}");
        let e = from_csv_str("t,s,y,theta,v\n0,0,0,0,1\n0.1,NaN,0,0,1\n").unwrap_err();
        assert!(e.to_string().contains("column `s`"), "{e}");
        let e = from_csv_str("t,s,y,v\n0,0,0,1\n").unwrap_err();
        assert!(e.to_string().contains("missing column `theta`"), "{e}");
    }

    #[test]
    fn errors_name_the_file_line_counting_comments() {
        // Line 1 a comment, line 2 the header, lines 3-4 data, line 5 a comment, line 6 bad.
        let text = "# made by hand\nt,s,y,theta,v\n0,0,0,0,1\n0.1,1,0,0,1\n# gap\n0.2,x,0,0,1\n";
        let e = from_csv_str(text).unwrap_err().to_string();
        assert!(e.contains("line 6, column `s`"), "{e}");
        let text = "t,s,y,theta,v\n0,0,0,0,1\n# note\n0,1,0,0,1\n";
        let e = from_csv_str(text).unwrap_err().to_string();
        assert!(e.contains("line 4: t = 0 does not increase"), "{e}");
    }

    #[test]
    fn errors_carry_the_line_the_column_and_the_value() {
        let text = "# made by hand\nt,s,y,theta,v\n0,0,0,0,1\n0.1,1,0,0,1\n# gap\n0.2,x,0,0,1\n";
        let Err(Error::Parse(p)) = from_csv_str(text) else {
            panic!("expected a parse error");
        };
        assert_eq!(
            (p.format, p.line, p.field.as_deref(), p.value.as_deref()),
            ("csv", Some(6), Some("s"), Some("x"))
        );
        let Err(Error::Parse(p)) = from_csv_str("t,s,y,v\n0,0,0,1\n") else {
            panic!("expected a parse error");
        };
        assert_eq!(p.field.as_deref(), Some("theta"));
    }
}
