//! 2D pose graphs in g2o format: `lidarslam optimize`.

use pyo3::prelude::*;
use pyo3::types::PyDict;

use lidarslam_core::pose_graph::g2o;
use lidarslam_core::Error;

use crate::interruptible;

/// Optimizes a g2o 2D pose graph (text); the first vertex (or the file's FIX) is held fixed.
/// `method` is "dogleg" (the default) or "levenberg-marquardt".
/// Returns (optimized g2o text, report dict). A parse error names the line. Lines of
/// unknown types are skipped and reported (`skipped_lines`, `first_skipped` as
/// "line N: TAG" or None), or with `strict` are a parse error.
#[pyfunction]
#[pyo3(signature = (text, max_iterations=100, strict=false, method="dogleg"))]
pub(crate) fn optimize_g2o<'py>(
    py: Python<'py>,
    text: &str,
    max_iterations: usize,
    strict: bool,
    method: &str,
) -> PyResult<(String, Bound<'py, PyDict>)> {
    use lidarslam_core::pose_graph::optimizer::{Method, Optimizer, OptimizerOptions};
    let method = match method {
        "dogleg" => Method::Dogleg,
        "levenberg-marquardt" => Method::LevenbergMarquardt,
        other => {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "unknown method {other:?}: expected \"dogleg\" or \"levenberg-marquardt\""
            )))
        }
    };
    let (out, report, vertices, edges, skipped) =
        interruptible::run(py, || -> Result<_, Error> {
            let mut g = if strict {
                g2o::parse_strict(text)?
            } else {
                g2o::parse(text)?
            };
            let options = OptimizerOptions {
                method,
                ..OptimizerOptions::with_iterations(max_iterations)
            };
            let report = Optimizer::new(options)?.optimize(&mut g.graph)?;
            let (v, e) = (g.graph.nodes().len(), g.graph.edges().len());
            let skipped = (g.skipped_lines, g.first_skipped.take());
            Ok((g2o::write(&g.graph, Some(&g.ids))?, report, v, e, skipped))
        })?;
    let d = PyDict::new(py);
    d.set_item("vertices", vertices)?;
    d.set_item("edges", edges)?;
    d.set_item("initial_chi2", report.initial_chi2)?;
    d.set_item("final_chi2", report.final_chi2)?;
    d.set_item("iterations", report.iterations)?;
    d.set_item("converged", report.converged)?;
    d.set_item("seconds", report.seconds)?;
    d.set_item("skipped_lines", skipped.0)?;
    d.set_item(
        "first_skipped",
        skipped.1.map(|(line, tag)| format!("line {line}: {tag}")),
    )?;
    Ok((out, d))
}
