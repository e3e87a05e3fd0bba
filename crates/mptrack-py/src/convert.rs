//! Conversions between Python values and the Rust types: real arrays in (lists, tuples,
//! ndarrays of any real dtype), float64 ndarrays out, configuration dicts and TOML files
//! to the settings structs, JSON values to Python objects. Every error is a `ValueError`
//! that names the argument or the TOML field, but a file that cannot be read, which is an
//! `OSError` ([`read_file`]).

use std::path::{Path, PathBuf};

use mptrack::model::{Input, NX, State};
use mptrack::reference::Reference;
use numpy::{
    PyArray1, PyArray2, PyArrayDyn, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods,
};
use numpy::{PyArrayDescrMethods, ndarray::Array2};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use serde::de::DeserializeOwned;

use crate::world::SCENARIO_SECTIONS;

/// A `ValueError` with `message`.
pub fn value_error(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}

/// The text of the file `path` that the argument `arg` names. A file that cannot be read
/// raises `OSError`, of the subclass its `errno` selects (`FileNotFoundError`,
/// `PermissionError`, `IsADirectoryError`, ...), with `filename` set; a file that is not
/// UTF-8 text is a `ValueError`.
pub fn read_file(path: &Path, arg: &str) -> PyResult<String> {
    std::fs::read_to_string(path).map_err(|e| io_error(path, arg, &e))
}

/// The Python exception of a failure `e` to read `path` (see [`read_file`]). Needs no GIL
/// (the exception is made lazily), so that it can be returned from a detached closure.
pub fn io_error(path: &Path, arg: &str, e: &std::io::Error) -> PyErr {
    let shown = path.display();
    if e.kind() == std::io::ErrorKind::InvalidData {
        return value_error(format!("{arg}: cannot read {shown}: {e}"));
    }
    match e.raw_os_error() {
        // `OSError(errno, strerror, filename)` is an instance of the errno's subclass, and
        // shows as `[Errno 2] config: cannot read (No such file or directory): 'x.toml'`.
        Some(errno) => {
            let text = e.to_string();
            let reason = text
                .rsplit_once(" (os error")
                .map_or(text.as_str(), |(r, _)| r);
            PyOSError::new_err((
                errno,
                format!("{arg}: cannot read ({reason})"),
                shown.to_string(),
            ))
        }
        None => PyOSError::new_err(format!("{arg}: cannot read {shown}: {e}")),
    }
}

/// A library error as a `ValueError` (its message names the field).
pub fn lib_error(context: &str, e: impl std::fmt::Display) -> PyErr {
    if context.is_empty() {
        value_error(e.to_string())
    } else {
        value_error(format!("{context}: {e}"))
    }
}

/// A real array read from any Python value numpy accepts (list, tuple, ndarray of a bool,
/// integer or floating dtype), as float64 values in C order and the shape.
pub fn real_array(obj: &Bound<'_, PyAny>, arg: &str) -> PyResult<(Vec<f64>, Vec<usize>)> {
    // Fast path: a float64 ndarray.
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        let r = a.readonly();
        let v = r.as_array();
        return Ok((v.iter().copied().collect(), v.shape().to_vec()));
    }
    let np = obj.py().import("numpy")?;
    let arr = np.call_method1("asarray", (obj,)).map_err(|e| {
        value_error(format!(
            "{arg}: cannot be read as an array of numbers ({e})"
        ))
    })?;
    let untyped = arr
        .cast::<PyUntypedArray>()
        .map_err(|_| value_error(format!("{arg}: cannot be read as an array of numbers")))?;
    let kind = untyped.dtype().kind();
    if !matches!(kind, b'b' | b'i' | b'u' | b'f') {
        return Err(value_error(format!(
            "{arg}: must hold real numbers, got dtype {}",
            untyped.dtype()
        )));
    }
    let f = arr.call_method1("astype", ("float64",))?;
    let a = f
        .cast::<PyArrayDyn<f64>>()
        .map_err(|_| value_error(format!("{arg}: cannot be converted to float64")))?;
    let r = a.readonly();
    let v = r.as_array();
    Ok((v.iter().copied().collect(), v.shape().to_vec()))
}

/// A vector of exactly `n` finite values.
pub fn real_vector<const N: usize>(obj: &Bound<'_, PyAny>, arg: &str) -> PyResult<[f64; N]> {
    let (v, shape) = real_array(obj, arg)?;
    if shape.len() != 1 || v.len() != N {
        return Err(value_error(format!(
            "{arg}: must have shape ({N},), got {}",
            shape_str(&shape)
        )));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(value_error(format!(
            "{arg}[{i}]: must be finite, got {}",
            v[i]
        )));
    }
    let mut out = [0.0; N];
    out.copy_from_slice(&v);
    Ok(out)
}

/// A state `[s, y, theta, delta, v, alpha]`, finite or not (the controller rejects a
/// non-finite measurement itself, with a status).
pub fn state_any(obj: &Bound<'_, PyAny>, arg: &str) -> PyResult<State> {
    // Fast path for the control step: a float64 vector of 6.
    if let Ok(a) = obj.cast::<PyArray1<f64>>() {
        let r = a.readonly();
        let v = r.as_array();
        if v.len() == NX {
            return Ok(State::from_iterator(v.iter().copied()));
        }
    }
    // ... and a list or tuple of 6 numbers (anything else goes through numpy, which names
    // what is wrong).
    if (obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>())
        && let Ok(v) = obj.extract::<[f64; NX]>()
    {
        return Ok(State::from(v));
    }
    let (v, shape) = real_array(obj, arg)?;
    if shape.len() != 1 || v.len() != NX {
        return Err(value_error(format!(
            "{arg}: must have shape ({NX},) ([s, y, theta, delta, v, alpha]), got {}",
            shape_str(&shape)
        )));
    }
    Ok(State::from_iterator(v))
}

/// A finite state.
pub fn state(obj: &Bound<'_, PyAny>, arg: &str) -> PyResult<State> {
    Ok(State::from(real_vector::<NX>(obj, arg)?))
}

/// A finite input `[delta_in, alpha_in]`.
pub fn input(obj: &Bound<'_, PyAny>, arg: &str) -> PyResult<Input> {
    Ok(Input::from(real_vector::<2>(obj, arg)?))
}

/// Rows of finite inputs, `(M, 2)` (an empty sequence is allowed).
pub fn inputs(obj: &Bound<'_, PyAny>, arg: &str) -> PyResult<Vec<Input>> {
    let (v, shape) = real_array(obj, arg)?;
    if v.is_empty() {
        return Ok(Vec::new());
    }
    if shape.len() != 2 || shape[1] != 2 {
        return Err(value_error(format!(
            "{arg}: must have shape (M, 2) (rows u(t-1), u(t-2), ... of [delta_in, alpha_in]), got {}",
            shape_str(&shape)
        )));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(value_error(format!(
            "{arg}[{}][{}]: must be finite",
            i / 2,
            i % 2
        )));
    }
    Ok(v.chunks(2).map(|c| Input::new(c[0], c[1])).collect())
}

/// A reference from a `(K, 5)` array `t, s, y, theta, v` or a `(K, 7)` array
/// `t, s, y, theta, delta, v, alpha` (time, then the state in its order).
pub fn reference(obj: &Bound<'_, PyAny>, arg: &str) -> PyResult<Reference> {
    let (v, shape) = real_array(obj, arg)?;
    if shape.len() != 2 || !(shape[1] == 5 || shape[1] == 7) {
        return Err(value_error(format!(
            "{arg}: must have shape (K, 5) (columns t, s, y, theta, v) or (K, 7) (columns t, s, y, \
             theta, delta, v, alpha), got {}",
            shape_str(&shape)
        )));
    }
    let w = shape[1];
    let mut t = Vec::with_capacity(shape[0]);
    let mut x = Vec::with_capacity(shape[0]);
    for row in v.chunks(w) {
        t.push(row[0]);
        x.push(if w == 5 {
            State::new(row[1], row[2], row[3], 0.0, row[4], 0.0)
        } else {
            State::new(row[1], row[2], row[3], row[4], row[5], row[6])
        });
    }
    Reference::new(t, x).map_err(|e| lib_error(arg, e))
}

fn shape_str(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        s => format!(
            "({})",
            s.iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// A float64 vector.
pub fn vector<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

/// A float64 `(rows, width)` matrix from rows of `width` values.
pub fn matrix<'py, const W: usize>(
    py: Python<'py>,
    rows: impl ExactSizeIterator<Item = [f64; W]>,
) -> Bound<'py, PyArray2<f64>> {
    let n = rows.len();
    let flat: Vec<f64> = rows.flatten().collect();
    PyArray2::from_owned_array(
        py,
        Array2::from_shape_vec((n, W), flat).expect("rows of W values"),
    )
}

/// The rows of states as `[f64; 6]`.
pub fn state_rows(xs: &[State]) -> impl ExactSizeIterator<Item = [f64; NX]> + '_ {
    xs.iter().map(|x| {
        let mut r = [0.0; NX];
        r.copy_from_slice(x.as_slice());
        r
    })
}

/// Where a configuration comes from: a Python `config=` argument.
pub enum ConfigSource {
    /// `None`: the defaults.
    Defaults,
    /// A dict of TOML sections, or the parsed file.
    Table(toml::Table, String),
}

/// Reads `config=`: `None`, a dict of TOML sections (`{"optimizer": {"horizon": 30}}`), or
/// the path of a TOML file (a scenario file works: sections the caller does not use are
/// ignored). Sections that no scenario file has are rejected by name.
pub fn config_source(obj: Option<&Bound<'_, PyAny>>, arg: &str) -> PyResult<ConfigSource> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(ConfigSource::Defaults);
    };
    let (table, origin) =
        if let Ok(d) = obj.cast::<PyDict>() {
            let mut table = toml::Table::new();
            for (k, v) in d.iter() {
                let key: String = k.extract().map_err(|_| {
                    value_error(format!("{arg}: section names must be strings, got {k}"))
                })?;
                if let Some(value) = to_toml(&v, &key)? {
                    table.insert(key, value);
                }
            }
            (table, arg.to_string())
        } else {
            let path: PathBuf = obj.extract().map_err(|_| {
            value_error(format!(
                "{arg}: must be None, a dict of TOML sections or the path of a TOML file, got {}",
                obj.get_type().name().map(|n| n.to_string()).unwrap_or_default()
            ))
        })?;
            let text = read_file(&path, arg)?;
            let table: toml::Table = toml::from_str(&text)
                .map_err(|e| value_error(format!("{arg}: {}: {e}", path.display())))?;
            (table, path.display().to_string())
        };
    for key in table.keys() {
        if !SCENARIO_SECTIONS.contains(&key.as_str()) {
            return Err(value_error(format!(
                "{origin}: unknown section `{key}` (expected one of {})",
                SCENARIO_SECTIONS.join(", ")
            )));
        }
    }
    Ok(ConfigSource::Table(table, origin))
}

/// Deserializes `T` (whose fields are TOML sections) from the sections of `source` that
/// `T` has; the error names the section and serde's field. `sections` are `T`'s sections.
pub fn settings<T: DeserializeOwned + Default>(
    source: &ConfigSource,
    sections: &[&str],
) -> PyResult<T> {
    let ConfigSource::Table(table, origin) = source else {
        return Ok(T::default());
    };
    // Each section alone first, so that an error names its section.
    for name in sections {
        if let Some(v) = table.get(*name) {
            let mut one = toml::Table::new();
            one.insert(name.to_string(), v.clone());
            toml::Value::Table(one).try_into::<T>().map_err(|e| {
                value_error(format!("{origin}: {}", section_message(name, e.message())))
            })?;
        }
    }
    let mut used = toml::Table::new();
    for name in sections {
        if let Some(v) = table.get(*name) {
            used.insert(name.to_string(), v.clone());
        }
    }
    toml::Value::Table(used)
        .try_into::<T>()
        .map_err(|e| value_error(format!("{origin}: {}", e.message().trim())))
}

/// serde's message for section `name`, with the field spelled `section.field` when serde
/// names an unknown one.
fn section_message(name: &str, message: &str) -> String {
    let m = message.trim();
    if let Some(rest) = m.strip_prefix("unknown field `")
        && let Some((field, tail)) = rest.split_once('`')
    {
        return format!("{name}.{field}: unknown field{tail}");
    }
    format!("[{name}]: {m}")
}

/// A Python value as a TOML value; `None` leaves the key out (TOML has no null).
fn to_toml(v: &Bound<'_, PyAny>, field: &str) -> PyResult<Option<toml::Value>> {
    if v.is_none() {
        return Ok(None);
    }
    if v.is_instance_of::<PyBool>() {
        return Ok(Some(toml::Value::Boolean(v.extract()?)));
    }
    if v.is_instance_of::<PyInt>() {
        let i: i64 = v
            .extract()
            .map_err(|_| value_error(format!("{field}: integer out of range: {v}")))?;
        return Ok(Some(toml::Value::Integer(i)));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(Some(toml::Value::Float(v.extract()?)));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(Some(toml::Value::String(v.extract()?)));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, x) in d.iter() {
            let key: String = k
                .extract()
                .map_err(|_| value_error(format!("{field}: keys must be strings, got {k}")))?;
            if let Some(value) = to_toml(&x, &format!("{field}.{key}"))? {
                t.insert(key, value);
            }
        }
        return Ok(Some(toml::Value::Table(t)));
    }
    // numpy arrays and scalars: through their Python values.
    if v.hasattr("tolist")? && !v.is_instance_of::<PyList>() {
        let l = v.call_method0("tolist")?;
        return to_toml(&l, field);
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let mut a = Vec::new();
        for (i, x) in v.try_iter()?.enumerate() {
            if let Some(value) = to_toml(&x?, &format!("{field}[{i}]"))? {
                a.push(value);
            }
        }
        return Ok(Some(toml::Value::Array(a)));
    }
    Err(value_error(format!(
        "{field}: cannot be written in TOML (got {})",
        v.get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_default()
    )))
}

/// A JSON value as a Python object (`null` -> `None`, integers -> `int`).
pub fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use pyo3::IntoPyObjectExt;
    Ok(match v {
        serde_json::Value::Null => py.None().into_bound(py),
        serde_json::Value::Bool(b) => b.into_bound_py_any(py)?,
        serde_json::Value::Number(n) => {
            if let Some(u) = n.as_u64() {
                u.into_bound_py_any(py)?
            } else if let Some(i) = n.as_i64() {
                i.into_bound_py_any(py)?
            } else {
                n.as_f64().unwrap_or(f64::NAN).into_bound_py_any(py)?
            }
        }
        serde_json::Value::String(s) => s.into_bound_py_any(py)?,
        serde_json::Value::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(json_to_py(py, x)?)?;
            }
            l.into_any()
        }
        serde_json::Value::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, json_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}
