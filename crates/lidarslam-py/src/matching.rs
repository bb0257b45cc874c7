//! Scan matchers: the study's pattern match and ICP, and point-to-line ICP.

use numpy::PyReadonlyArray2;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use lidarslam_core::matching::icp::{Icp, IcpOptions, IcpTarget};
use lidarslam_core::matching::pattern::{self, PatternOptions};
use lidarslam_core::matching::study_icp::{self, StudyIcpOptions};
use lidarslam_core::matching::{MatchResult as CoreMatch, ScanMatcher};
use lidarslam_core::options::from_toml_table;

use crate::convert::{pose_of, rows, toml_table};
use crate::errors::core_error;

/// Result of a scan match: the pose of the scan in the target frame and diagnostics.
#[pyclass(module = "lidarslam._core", frozen, get_all)]
#[derive(Clone)]
pub(crate) struct MatchResult {
    /// (x, y, theta) of the scan in the target frame.
    pose: (f64, f64, f64),
    /// Match quality in [0, 1], higher is better (definition per matcher).
    score: f64,
    /// ICP iterations, or candidate poses evaluated by a search.
    iterations: usize,
    converged: bool,
    /// 3x3 covariance of (x, y, theta) as nested lists, or None.
    covariance: Option<[[f64; 3]; 3]>,
}

#[pymethods]
impl MatchResult {
    fn __repr__(&self) -> String {
        format!(
            "MatchResult(pose=({:.6}, {:.6}, {:.6}), score={:.4}, iterations={}, converged={})",
            self.pose.0,
            self.pose.1,
            self.pose.2,
            self.score,
            self.iterations,
            if self.converged { "True" } else { "False" }
        )
    }
}

impl From<CoreMatch> for MatchResult {
    fn from(m: CoreMatch) -> Self {
        MatchResult {
            pose: (m.pose.x, m.pose.y, m.pose.theta),
            score: m.score,
            iterations: m.iterations,
            converged: m.converged,
            covariance: m.covariance,
        }
    }
}

/// The study's pattern match (fast, exact). `initial` centres the window.
#[pyfunction]
#[pyo3(signature = (previous, current, resolution, search_distance, initial=(0.0, 0.0, 0.0), naive=false))]
pub(crate) fn pattern_match<'py>(
    py: Python<'py>,
    previous: PyReadonlyArray2<'py, f64>,
    current: PyReadonlyArray2<'py, f64>,
    resolution: f64,
    search_distance: f64,
    initial: (f64, f64, f64),
    naive: bool,
) -> PyResult<MatchResult> {
    let (prev, cur) = (
        rows::<2>("previous", &previous)?,
        rows::<2>("current", &current)?,
    );
    let init = pose_of("initial", initial)?;
    let opts = PatternOptions {
        resolution,
        search_distance,
    };
    let f = if naive {
        pattern::naive_match
    } else {
        pattern::pattern_match
    };
    py.detach(|| f(&opts, &prev, &cur, &init))
        .map(Into::into)
        .map_err(core_error)
}

/// The study's ICP: nearest-neighbour vectors, histogram, mean of the top bins.
#[pyfunction]
#[pyo3(name = "study_icp", signature = (previous, current, bin_size, top_bins, initial=(0.0, 0.0, 0.0)))]
pub(crate) fn study_icp_match<'py>(
    py: Python<'py>,
    previous: PyReadonlyArray2<'py, f64>,
    current: PyReadonlyArray2<'py, f64>,
    bin_size: f64,
    top_bins: usize,
    initial: (f64, f64, f64),
) -> PyResult<MatchResult> {
    let (prev, cur) = (
        rows::<2>("previous", &previous)?,
        rows::<2>("current", &current)?,
    );
    let init = pose_of("initial", initial)?;
    let opts = StudyIcpOptions { bin_size, top_bins };
    py.detach(|| study_icp::study_icp(&opts, &prev, &cur, &init))
        .map(Into::into)
        .map_err(core_error)
}

/// A point-to-line ICP target: the k-d tree over the target points and one line normal per
/// point (`neighbours` nearest, PCA). Build it once to match several scans against it.
#[pyclass(name = "IcpTarget", module = "lidarslam._core", frozen)]
pub(crate) struct PyIcpTarget {
    inner: lidarslam_core::matching::icp::IcpTarget,
}

#[pymethods]
impl PyIcpTarget {
    #[new]
    #[pyo3(signature = (points, neighbours=lidarslam_core::matching::icp::DEFAULT_NEIGHBOURS))]
    fn new(py: Python<'_>, points: PyReadonlyArray2<'_, f64>, neighbours: usize) -> PyResult<Self> {
        let pts = rows::<2>("target_points", &points)?;
        let inner = py
            .detach(|| lidarslam_core::matching::icp::IcpTarget::new(&pts, neighbours))
            .map_err(core_error)?;
        Ok(PyIcpTarget { inner })
    }

    fn __len__(&self) -> usize {
        self.inner.points().len()
    }

    /// Are the points in angular order about the origin (a scan in its sensor frame)?
    /// Then nearest points are searched along the scan instead of in a k-d tree: faster,
    /// same lines and same matches.
    #[getter]
    fn scan_ordered(&self) -> bool {
        self.inner.scan_ordered()
    }
}

/// The ICP target argument: points (built on the call) or an `IcpTarget` built before.
#[derive(FromPyObject)]
pub(crate) enum IcpTargetArg<'py> {
    Built(PyRef<'py, PyIcpTarget>),
    Points(PyReadonlyArray2<'py, f64>),
}

/// ICP (point-to-line by default, Censi 2008) of `scan_points` (M, 2) against
/// `target` ((N, 2) points, or an `IcpTarget`), from `initial`. `options`: the core's
/// `IcpOptions` by their TOML keys (`metric`, `kernel`, `kernel_scale_m`,
/// `max_correspondence_m`, ...; see `matching/icp/options.rs`: all settable here, though
/// the SLAM's own ICP tables are internal), the others at their defaults; `neighbours`
/// fits the target's lines when `target` is points.
#[pyfunction]
#[pyo3(signature = (target, scan_points, initial=(0.0, 0.0, 0.0), *, neighbours=lidarslam_core::matching::icp::DEFAULT_NEIGHBOURS, **options))]
pub(crate) fn icp_match<'py>(
    py: Python<'py>,
    target: IcpTargetArg<'py>,
    scan_points: PyReadonlyArray2<'py, f64>,
    initial: (f64, f64, f64),
    neighbours: usize,
    options: Option<&Bound<'py, PyDict>>,
) -> PyResult<MatchResult> {
    let table = match options {
        Some(d) => toml_table(d, "icp")?,
        None => toml::Table::new(),
    };
    let options: IcpOptions = from_toml_table(&table, "icp").map_err(core_error)?;
    let icp = Icp { options };
    let scan = rows::<2>("scan_points", &scan_points)?;
    let init = pose_of("initial", initial)?;
    match target {
        IcpTargetArg::Built(t) => {
            let t = &t.inner;
            py.detach(|| icp.match_scan(t, &scan, &init))
        }
        IcpTargetArg::Points(points) => {
            let pts = rows::<2>("target_points", &points)?;
            py.detach(|| {
                IcpTarget::new(&pts, neighbours).and_then(|t| icp.match_scan(&t, &scan, &init))
            })
        }
    }
    .map(Into::into)
    .map_err(core_error)
}
