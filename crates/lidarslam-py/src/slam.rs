//! The SLAM system, and its options as the core defines them.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use lidarslam_core::options::{from_toml_table, to_toml, to_toml_table};
use lidarslam_core::pipeline::{Slam as CoreSlam, SlamOptions};
use lidarslam_core::pose_graph::g2o;

use crate::convert::{pose_of, py_value, rows, toml_table};
use crate::errors::core_error;
use crate::interruptible;

/// The `[slam]` options from a table of overrides (nested dicts, TOML's keys; None =
/// the defaults), checked: an unknown key, a wrong type or a bad value raises
/// `InputError` naming the key path.
fn options_of(table: Option<&Bound<'_, PyDict>>) -> PyResult<SlamOptions> {
    let table = match table {
        Some(d) => toml_table(d, "slam")?,
        None => toml::Table::new(),
    };
    from_toml_table(&table, "slam").map_err(core_error)
}

/// The effective `[slam]` options (every public key, defaults filled in) as nested
/// dicts: the keys `lidarslam config` writes, so that they read back (internal
/// constants are no keys).
#[pyfunction]
#[pyo3(signature = (table=None))]
pub(crate) fn slam_options<'py>(
    py: Python<'py>,
    table: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let options = options_of(table)?;
    py_value(py, &toml::Value::Table(to_toml_table(&options)))
}

/// The effective `[slam]` options as TOML text, every key with its documentation.
#[pyfunction]
#[pyo3(signature = (table=None))]
pub(crate) fn slam_config_toml(table: Option<&Bound<'_, PyDict>>) -> PyResult<String> {
    let options = options_of(table)?;
    Ok(to_toml(
        &options,
        "slam",
        " The full SLAM pipeline (`--matcher slam`): frontend tracking, submaps, loop closure, pose graph.",
    ))
}

/// Odometry-free SLAM: frontend tracking against submaps, loop closure, pose graph.
#[pyclass(module = "lidarslam._core")]
pub(crate) struct Slam {
    inner: CoreSlam,
}

#[pymethods]
impl Slam {
    /// `options`: the `[slam]` table's overrides (nested dicts, as in the TOML file).
    #[new]
    #[pyo3(signature = (options=None))]
    fn new(options: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        Ok(Slam {
            inner: CoreSlam::new(options_of(options)?).map_err(core_error)?,
        })
    }

    /// Tracks a scan (points (N, 2) in the robot frame); returns its pose estimate.
    /// `odometry` (x, y, theta), if given, predicts the motion since the previous scan.
    #[pyo3(signature = (stamp, points, odometry=None))]
    fn add_scan(
        &mut self,
        py: Python<'_>,
        stamp: f64,
        points: PyReadonlyArray2<'_, f64>,
        odometry: Option<(f64, f64, f64)>,
    ) -> PyResult<(f64, f64, f64)> {
        let pts = rows::<2>("points", &points)?;
        let odometry = odometry.map(|o| pose_of("odometry", o)).transpose()?;
        let inner = &mut self.inner;
        // Not through `interruptible::run`: a worker thread per scan costs a sizeable
        // part of a dense log's match. The command line's signal watcher stops a long
        // scan instead (`interruptible::request_interrupt`).
        let p = py
            .detach(|| inner.add_scan_with_odometry(stamp, &pts, odometry))
            .map_err(|e| crate::interruptible::raised(py, e))?;
        Ok((p.x, p.y, p.theta))
    }

    /// Optimizes the graph now with every closure found so far; more scans may follow.
    fn optimize(&mut self, py: Python<'_>) -> PyResult<()> {
        let inner = &mut self.inner;
        interruptible::run(py, || inner.optimize())
    }

    /// The final optimization; call after the last scan.
    fn finish(&mut self, py: Python<'_>) -> PyResult<()> {
        let inner = &mut self.inner;
        interruptible::run(py, || inner.finish())
    }

    /// (stamps (N,), poses (N, 3)): one optimized pose per scan added.
    fn trajectory<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>)> {
        let t = self.inner.trajectory();
        let stamps: Vec<f64> = t.iter().map(|(s, _)| *s).collect();
        let poses: Vec<f64> = t.iter().flat_map(|(_, p)| [p.x, p.y, p.theta]).collect();
        let n = stamps.len();
        Ok((
            PyArray1::from_vec(py, stamps),
            PyArray1::from_vec(py, poses).reshape([n, 3])?,
        ))
    }

    /// Counters: scans, nodes, submaps, loop searches and closures, optimizations, timings.
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner.stats();
        let d = PyDict::new(py);
        d.set_item("scans", s.scans)?;
        d.set_item("nodes", s.nodes)?;
        d.set_item("submaps", s.submaps)?;
        d.set_item("loop_searches", s.loop_searches)?;
        d.set_item("loop_searches_spared", s.loop_searches_spared)?;
        d.set_item("loop_closures", s.loop_closures)?;
        d.set_item("closures_removed", s.closures_removed)?;
        d.set_item("global_searches", s.global_searches)?;
        d.set_item("global_closures", s.global_closures)?;
        d.set_item("global_ambiguous", s.global_ambiguous)?;
        d.set_item("closures_inconsistent", s.closures_inconsistent)?;
        d.set_item("closures_retracted", s.closures_retracted)?;
        d.set_item("optimizations", s.optimizations)?;
        d.set_item("correlative_runs", s.correlative_runs)?;
        d.set_item("retries", s.retries)?;
        d.set_item("odometry_fallbacks", s.odometry_fallbacks)?;
        d.set_item("wide_searches", s.wide_searches)?;
        d.set_item("wide_matches", s.wide_matches)?;
        d.set_item("held_scans", s.held_scans)?;
        d.set_item("lost", s.lost)?;
        d.set_item("optimize_seconds", s.optimize_seconds)?;
        d.set_item("optimize_run_seconds", s.optimize_run_seconds)?;
        d.set_item("loop_seconds", s.loop_seconds)?;
        d.set_item("loop_search_seconds", s.loop_search_seconds)?;
        d.set_item("match_ms_median", s.match_ms_median)?;
        d.set_item("match_ms_p90", s.match_ms_p90)?;
        Ok(d)
    }

    /// The system as a state file's bytes (what `resume` reads), after `finish` or
    /// `optimize` (with searches running: InputError).
    fn save_state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let bytes = self.inner.save_state().map_err(core_error)?;
        Ok(PyBytes::new(py, &bytes))
    }

    /// The system saved by `save_state`, ready for more scans; a damaged, wrong or old
    /// state raises InputError.
    #[staticmethod]
    fn resume(py: Python<'_>, state: &[u8]) -> PyResult<Self> {
        let inner = py.detach(|| CoreSlam::resume(state)).map_err(core_error)?;
        Ok(Slam { inner })
    }

    /// The effective `[slam]` options it runs with (every public key), as nested dicts.
    fn options<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        py_value(py, &toml::Value::Table(to_toml_table(self.inner.options())))
    }

    /// (N, 3): each pose-graph node's pose now.
    fn node_poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let nodes = self.inner.graph().nodes();
        let flat: Vec<f64> = nodes.iter().flat_map(|p| [p.x, p.y, p.theta]).collect();
        Ok(PyArray1::from_vec(py, flat).reshape([nodes.len(), 3])?)
    }

    /// (M, 2): node `k`'s returns in the robot frame.
    fn node_points<'py>(&self, py: Python<'py>, k: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let pts = self
            .inner
            .node_points(k)
            .ok_or_else(|| pyo3::exceptions::PyIndexError::new_err(format!("no node {k}")))?;
        let flat: Vec<f64> = pts.iter().flatten().copied().collect();
        Ok(PyArray1::from_vec(py, flat).reshape([pts.len(), 2])?)
    }

    /// Submaps made so far.
    fn submap_count(&self) -> usize {
        self.inner.submap_count()
    }

    /// Submap `s`: (its anchor's pose now, its fused returns (N, 2) in the anchor's
    /// frame, finished?).
    fn submap<'py>(
        &self,
        py: Python<'py>,
        s: usize,
    ) -> PyResult<((f64, f64, f64), Bound<'py, PyArray2<f64>>, bool)> {
        let (anchor, pts, finished) = self
            .inner
            .submap(s)
            .ok_or_else(|| pyo3::exceptions::PyIndexError::new_err(format!("no submap {s}")))?;
        let flat: Vec<f64> = pts.iter().flatten().copied().collect();
        let n = pts.len();
        Ok((
            (anchor.x, anchor.y, anchor.theta),
            PyArray1::from_vec(py, flat).reshape([n, 2])?,
            finished,
        ))
    }

    /// (M, 2) int: the loop closures in the graph as (from, to) node pairs.
    fn closures<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<i64>>> {
        let c = self.inner.closures();
        let flat: Vec<i64> = c.iter().flat_map(|&(a, b)| [a as i64, b as i64]).collect();
        Ok(PyArray1::from_vec(py, flat).reshape([c.len(), 2])?)
    }

    /// The pose graph in g2o format.
    fn graph_g2o(&self) -> PyResult<String> {
        g2o::write(self.inner.graph(), None).map_err(core_error)
    }

    /// (N,): each pose-graph node's stamp, that of the scan it was made from.
    fn node_stamps<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.node_stamps())
    }
}
