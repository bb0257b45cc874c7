//! Conversions between Python values and the core's: arrays of points, poses, and the
//! nested dicts of a configuration table.

use numpy::{PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString};

use lidarslam_core::Pose2;

use crate::errors::InputError;

/// Rows of an (N, `cols`) float64 array, copied.
pub(crate) fn rows<const C: usize>(
    name: &str,
    a: &PyReadonlyArray2<'_, f64>,
) -> PyResult<Vec<[f64; C]>> {
    let shape = a.shape();
    if shape[1] != C {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape (N, {C}), got {shape:?}"
        )));
    }
    let v = a.as_array();
    Ok(v.rows()
        .into_iter()
        .map(|r| std::array::from_fn(|i| r[i]))
        .collect())
}

pub(crate) fn pose_of(name: &str, p: (f64, f64, f64)) -> PyResult<Pose2> {
    let pose = Pose2::new(p.0, p.1, p.2);
    if pose.is_finite() {
        Ok(pose)
    } else {
        Err(PyValueError::new_err(format!(
            "{name} must be finite, got {p:?}"
        )))
    }
}

/// A configuration table (nested dicts of bool, int, float, str and lists) as TOML;
/// `path` is its key path, for the message naming a value TOML cannot hold.
pub(crate) fn toml_table(d: &Bound<'_, PyDict>, path: &str) -> PyResult<toml::Table> {
    let mut table = toml::Table::new();
    for (k, v) in d.iter() {
        let key: String = k
            .extract()
            .map_err(|_| InputError::new_err(format!("[{path}]: keys must be strings")))?;
        let value = toml_value(&v, &format!("{path}.{key}"))?;
        table.insert(key, value);
    }
    Ok(table)
}

fn toml_value(v: &Bound<'_, PyAny>, path: &str) -> PyResult<toml::Value> {
    // bool before int: Python's bool is an int.
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return v
            .extract::<i64>()
            .map(toml::Value::Integer)
            .map_err(|_| InputError::new_err(format!("{path}: integer out of range")));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        return toml_table(d, path).map(toml::Value::Table);
    }
    if let Ok(l) = v.cast::<PyList>() {
        return l
            .iter()
            .map(|x| toml_value(&x, path))
            .collect::<PyResult<Vec<_>>>()
            .map(toml::Value::Array);
    }
    Err(InputError::new_err(format!(
        "{path}: cannot use a value of type {} in a configuration",
        v.get_type().name()?
    )))
}

/// A TOML value as Python's (tables as dicts).
pub(crate) fn py_value<'py>(py: Python<'py>, v: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        toml::Value::Boolean(b) => PyBool::new(py, *b).to_owned().into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(f) => f.into_pyobject(py)?.into_any(),
        toml::Value::String(s) => s.into_pyobject(py)?.into_any(),
        toml::Value::Array(a) => {
            let items = a
                .iter()
                .map(|x| py_value(py, x))
                .collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)?.into_any()
        }
        toml::Value::Table(t) => {
            let d = PyDict::new(py);
            for (k, x) in t {
                d.set_item(k, py_value(py, x)?)?;
            }
            d.into_any()
        }
        toml::Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any(),
    })
}
