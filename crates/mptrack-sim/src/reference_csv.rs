//! Reference trajectories from CSV text (the controller crate takes no file formats).

use mptrack::Error;
use mptrack::model::State;
use mptrack::reference::Reference;

/// Parses a CSV text with a header row. Columns are found by name: `t, s, y, theta, v`
/// are required, `delta, alpha` optional (default 0); other columns are ignored.
pub fn from_csv_str(text: &str) -> Result<Reference, Error> {
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    let headers = rdr
        .headers()
        .map_err(|e| Error::Parse(format!("header row: {e}")))?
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
            return Err(Error::Parse(format!(
                "missing column `{name}` (found: {})",
                headers.iter().collect::<Vec<_>>().join(", ")
            )));
        }
    }
    let mut t = Vec::new();
    let mut x = Vec::new();
    for (r, rec) in rdr.records().enumerate() {
        let row = r + 2; // 1-based, after the header
        let rec = rec.map_err(|e| Error::Parse(format!("row {row}: {e}")))?;
        let mut vals = [0.0; 7];
        for (j, c) in cols.iter().enumerate() {
            if let Some(c) = c {
                let name = ["t", "s", "y", "theta", "delta", "v", "alpha"][j];
                let field = rec.get(*c).unwrap_or("");
                let v: f64 = field.parse().map_err(|_| {
                    Error::Parse(format!(
                        "row {row}, column `{name}`: `{field}` is not a number"
                    ))
                })?;
                if !v.is_finite() {
                    return Err(Error::Parse(format!(
                        "row {row}, column `{name}`: value `{field}` is not finite"
                    )));
                }
                vals[j] = v;
            }
        }
        t.push(vals[0]);
        x.push(State::new(
            vals[1], vals[2], vals[3], vals[4], vals[5], vals[6],
        ));
    }
    Reference::new(t, x).map_err(|e| match e {
        Error::Reference(m) => Error::Parse(m.replace("row ", "data row ")),
        e => e,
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
}
