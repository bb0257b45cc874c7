//! `lidarslam._core`: thin PyO3 glue over `lidarslam-core`.
//!
//! Private API: the `lidarslam` package wraps these with keyword arguments and
//! docs. Every array's shape is checked here and raises `ValueError`; core errors
//! become `ValueError` too. Nothing here panics on user data.

use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use lidarslam_core::frontend::{Correlative, Prediction};
use lidarslam_core::grid::occupancy::{map_geometry, map_pixels, OccupancyGrid};
use lidarslam_core::matching::pattern::{self, PatternOptions};
use lidarslam_core::matching::study_icp::{self, StudyIcpOptions};
use lidarslam_core::matching::MatchResult as CoreMatch;
use lidarslam_core::pipeline::{Slam as CoreSlam, SlamOptions};
use lidarslam_core::pose_graph::g2o;
use lidarslam_core::sim::{scan_many, World};
use lidarslam_core::{Error, Pose2};
use pyo3::types::PyDict;

fn value_error(e: Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Rows of an (N, `cols`) float64 array, copied.
fn rows<const C: usize>(name: &str, a: &PyReadonlyArray2<'_, f64>) -> PyResult<Vec<[f64; C]>> {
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

fn pose_of(name: &str, p: (f64, f64, f64)) -> PyResult<Pose2> {
    let pose = Pose2::new(p.0, p.1, p.2);
    if pose.is_finite() {
        Ok(pose)
    } else {
        Err(PyValueError::new_err(format!(
            "{name} must be finite, got {p:?}"
        )))
    }
}

/// Result of a scan match: the pose of the scan in the target frame and diagnostics.
#[pyclass(module = "lidarslam._core", frozen, get_all)]
#[derive(Clone)]
struct MatchResult {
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

/// Ranges seen from each pose: shape (K, B), `inf` for no return. `resolution` None = exact
/// geometry, else the world rasterized at that many cells per metre.
#[pyfunction]
#[pyo3(signature = (segments, circles, poses, angles, max_range, resolution=None))]
fn cast_rays<'py>(
    py: Python<'py>,
    segments: PyReadonlyArray2<'py, f64>,
    circles: PyReadonlyArray2<'py, f64>,
    poses: PyReadonlyArray2<'py, f64>,
    angles: PyReadonlyArray1<'py, f64>,
    max_range: f64,
    resolution: Option<f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let world = World::new(
        rows::<4>("segments", &segments)?,
        rows::<3>("circles", &circles)?,
    )
    .map_err(value_error)?;
    let poses: Vec<Pose2> = rows::<3>("poses", &poses)?
        .into_iter()
        .map(|p| Pose2::new(p[0], p[1], p[2]))
        .collect();
    let angles = angles.as_array().to_vec();
    let (k, b) = (poses.len(), angles.len());
    let out = py
        .detach(|| match resolution {
            None => scan_many(&world, &poses, &angles, max_range),
            Some(res) => world
                .rasterize(res)
                .and_then(|g| scan_many(&g, &poses, &angles, max_range)),
        })
        .map_err(value_error)?;
    PyArray1::from_vec(py, out).reshape([k, b])
}

/// The study's pattern match (fast, exact). `initial` centres the window.
#[pyfunction]
#[pyo3(signature = (previous, current, resolution, search_distance, initial=(0.0, 0.0, 0.0), naive=false))]
fn pattern_match<'py>(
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
        .map_err(value_error)
}

/// The study's ICP: nearest-neighbour vectors, histogram, mean of the top bins.
#[pyfunction]
#[pyo3(name = "study_icp", signature = (previous, current, bin_size, top_bins=5, initial=(0.0, 0.0, 0.0)))]
fn study_icp_match<'py>(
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
        .map_err(value_error)
}

/// Poses, points, and each scan's range of points.
type MapScans = (Vec<Pose2>, Vec<[f64; 2]>, Vec<std::ops::Range<usize>>);

/// A map function's result: the (H, W) grid and the world position of its cell (0, 0).
type MapArray<'py, T> = (Bound<'py, PyArray2<T>>, (f64, f64));

/// The arguments of the map functions, checked.
fn map_scans(
    poses: &PyReadonlyArray2<'_, f64>,
    points: &PyReadonlyArray2<'_, f64>,
    offsets: &PyReadonlyArray1<'_, i64>,
) -> PyResult<MapScans> {
    let poses: Vec<Pose2> = rows::<3>("poses", poses)?
        .into_iter()
        .map(|p| Pose2::new(p[0], p[1], p[2]))
        .collect();
    let points = rows::<2>("points", points)?;
    let offsets = offsets.as_array().to_vec();
    if offsets.len() != poses.len() + 1
        || offsets.first() != Some(&0)
        || offsets.last() != Some(&(points.len() as i64))
        || offsets.windows(2).any(|w| w[1] < w[0])
    {
        return Err(PyValueError::new_err(format!(
            "offsets must be non-decreasing, of length len(poses) + 1 = {}, from 0 to len(points) = {}",
            poses.len() + 1,
            points.len()
        )));
    }
    let ranges = offsets
        .windows(2)
        .map(|w| w[0] as usize..w[1] as usize)
        .collect();
    Ok((poses, points, ranges))
}

/// Log-odds occupancy grid from scans at poses. `points` holds every scan's returns in its
/// sensor frame, scan `k` being rows `offsets[k]..offsets[k+1]`. Returns (probabilities
/// (H, W) float32 with NaN = unknown, row 0 = lowest y; (origin_x, origin_y)).
#[pyfunction]
#[pyo3(signature = (poses, points, offsets, resolution, margin=1.0, p_hit=0.7, p_miss=0.4, p_clamp=0.98))]
#[allow(clippy::too_many_arguments)]
fn occupancy_map<'py>(
    py: Python<'py>,
    poses: PyReadonlyArray2<'py, f64>,
    points: PyReadonlyArray2<'py, f64>,
    offsets: PyReadonlyArray1<'py, i64>,
    resolution: f64,
    margin: f64,
    p_hit: f64,
    p_miss: f64,
    p_clamp: f64,
) -> PyResult<MapArray<'py, f32>> {
    let (poses, points, ranges) = map_scans(&poses, &points, &offsets)?;
    let (probs, geometry) = py
        .detach(|| -> Result<_, Error> {
            let scans: Vec<&[[f64; 2]]> = ranges.iter().map(|r| &points[r.clone()]).collect();
            let geometry = map_geometry(&poses, &scans, resolution, margin)?;
            let mut grid = OccupancyGrid::new(geometry, p_hit, p_miss, p_clamp)?;
            for (pose, scan) in poses.iter().zip(&scans) {
                grid.insert(pose, scan)?;
            }
            Ok((grid.probabilities(), geometry))
        })
        .map_err(value_error)?;
    let arr = PyArray1::from_vec(py, probs).reshape([geometry.height, geometry.width])?;
    Ok((arr, (geometry.origin[0], geometry.origin[1])))
}

/// The same map as `occupancy_map`, as map_server grey values: (pixels (H, W) uint8, row
/// 0 = lowest y, 205 = unknown, the values `probabilities_to_pixels` gives for
/// `occupancy_map`'s probabilities; (origin_x, origin_y)). Built in bands of rows: memory
/// for one byte per cell, not a float grid of the whole map.
#[pyfunction]
#[pyo3(signature = (poses, points, offsets, resolution, margin=1.0, p_hit=0.7, p_miss=0.4, p_clamp=0.98))]
#[allow(clippy::too_many_arguments)]
fn occupancy_pixels<'py>(
    py: Python<'py>,
    poses: PyReadonlyArray2<'py, f64>,
    points: PyReadonlyArray2<'py, f64>,
    offsets: PyReadonlyArray1<'py, i64>,
    resolution: f64,
    margin: f64,
    p_hit: f64,
    p_miss: f64,
    p_clamp: f64,
) -> PyResult<MapArray<'py, u8>> {
    let (poses, points, ranges) = map_scans(&poses, &points, &offsets)?;
    let (pixels, geometry) = py
        .detach(|| {
            let scans: Vec<&[[f64; 2]]> = ranges.iter().map(|r| &points[r.clone()]).collect();
            map_pixels(&poses, &scans, resolution, margin, p_hit, p_miss, p_clamp)
        })
        .map_err(value_error)?;
    drop(points);
    let arr = PyArray1::from_vec(py, pixels).reshape([geometry.height, geometry.width])?;
    Ok((arr, (geometry.origin[0], geometry.origin[1])))
}

/// Applies `name = value` to the options; an unknown name is a ValueError.
fn set_option(o: &mut SlamOptions, name: &str, v: &Bound<'_, PyAny>) -> PyResult<()> {
    let f = || v.extract::<f64>();
    let deg = || v.extract::<f64>().map(f64::to_radians);
    let n = || v.extract::<usize>();
    let fe = &mut o.frontend;
    let lc = &mut o.loop_closure;
    match name {
        "submap_resolution" => fe.submap.resolution = f()?,
        "submap_sigma" => fe.submap.grid.sigma = f()?,
        "voxel" => fe.submap.voxel = f()?,
        "scans_per_submap" => fe.scans_per_submap = n()?,
        "correlative" => {
            fe.correlative = match v.extract::<String>()?.as_str() {
                "always" => Correlative::Always,
                "fallback" => Correlative::Fallback,
                other => {
                    return Err(PyValueError::new_err(format!(
                        "correlative must be 'always' or 'fallback', got {other:?}"
                    )))
                }
            }
        }
        "prediction" => {
            fe.prediction = match v.extract::<String>()?.as_str() {
                "per_scan" => Prediction::PerScan,
                "per_second" => Prediction::PerSecond,
                other => {
                    return Err(PyValueError::new_err(format!(
                        "prediction must be 'per_scan' or 'per_second', got {other:?}"
                    )))
                }
            }
        }
        "window_linear" => fe.window.linear = f()?,
        "search_range" => fe.search_range = f()?,
        "grid_range" => fe.submap.grid_range = f()?,
        "window_angular_deg" => fe.window.angular = deg()?,
        "icp_max_distance" => fe.icp.max_correspondence_distance = f()?,
        "icp_kernel_scale" => fe.icp.kernel_scale = f()?,
        "icp_min_score" => fe.icp_min_score = f()?,
        "retry_below_score" => fe.retry_below_score = f()?,
        "retry_window_linear" => fe.retry_window.linear = f()?,
        "retry_window_angular_deg" => fe.retry_window.angular = deg()?,
        "icp_iterations" => fe.icp.max_iterations = n()?,
        "icp_prior_translation" => fe.icp.prior_weight[0] = f()?,
        "icp_prior_rotation" => fe.icp.prior_weight[1] = f()?,
        "icp_prior_fade" => fe.icp.prior_fade = f()?,
        "min_translation" => fe.min_translation = f()?,
        "min_rotation_deg" => fe.min_rotation = deg()?,
        "max_interval" => fe.max_interval = f()?,
        "loop_closure" => o.loop_closure_enabled = v.extract::<bool>()?,
        "loop_max_distance" => lc.max_distance = f()?,
        "loop_window_linear" => lc.window.linear = f()?,
        "loop_window_angular_deg" => lc.window.angular = deg()?,
        "loop_wide_linear" => lc.wide_window.linear = f()?,
        "loop_wide_angular_deg" => lc.wide_window.angular = deg()?,
        "weak_tracking_score" => lc.weak_tracking_score = f()?,
        "loop_window_growth" => lc.window_growth = f()?,
        "loop_wide_min_score" => lc.wide_min_score = f()?,
        "loop_confirm_within" => lc.confirm_within = n()?,
        "loop_confirm_all" => lc.confirm_all = v.extract::<bool>()?,
        "loop_max_drift_rate" => lc.max_drift_rate = f()?,
        "loop_confirm_linear" => lc.confirm_tolerance[0] = f()?,
        "loop_confirm_angular_deg" => lc.confirm_tolerance[1] = deg()?,
        "loop_candidate_spacing" => lc.candidate_spacing = n()?,
        "closure_outlier" => o.closure_outlier = f()?,
        "loop_min_score" => lc.min_score = f()?,
        "loop_min_icp_score" => lc.min_icp_score = f()?,
        "loop_every" => lc.every = n()?,
        "loop_min_node_gap" => lc.min_node_gap = n()?,
        "loop_max_candidates" => lc.max_candidates = n()?,
        "loop_max_std" => lc.max_std = f()?,
        "loop_max_anisotropy" => lc.max_anisotropy = f()?,
        "loop_min_seen" => lc.min_seen = f()?,
        "global_every" => lc.global.every = n()?,
        "global_after" => lc.global.after = n()?,
        "global_resolution" => lc.global.resolution = f()?,
        "global_angular_deg" => lc.global.angular = deg()?,
        "global_min_score" => lc.global.min_score = f()?,
        "global_drift_rate" => lc.global.drift_rate = f()?,
        "global_spacing" => lc.global.spacing = f()?,
        "global_max_candidates" => lc.global.max_candidates = n()?,
        "global_query_nodes" => lc.global.query_nodes = n()?,
        "global_path_margin" => lc.global.path_margin = f()?,
        "global_verify_min_score" => lc.global.verify_min_score = f()?,
        "global_verify_min_icp_score" => lc.global.verify_min_icp_score = f()?,
        "odometry_sigma_xy" => o.odometry_sigma[0] = f()?,
        "odometry_sigma_theta_deg" => o.odometry_sigma[1] = deg()?,
        "closure_sigma_xy" => o.closure_sigma[0] = f()?,
        "closure_sigma_theta_deg" => o.closure_sigma[1] = deg()?,
        "closure_kernel" => o.closure_kernel = f()?,
        "optimize_every" => o.optimize_every = n()?,
        "iterations" => o.iterations = n()?,
        "final_iterations" => o.final_iterations = n()?,
        other => {
            return Err(PyValueError::new_err(format!(
                "unknown SLAM option {other:?}"
            )))
        }
    }
    Ok(())
}

/// Odometry-free SLAM: frontend tracking against submaps, loop closure, pose graph.
#[pyclass(module = "lidarslam._core")]
struct Slam {
    inner: CoreSlam,
}

#[pymethods]
impl Slam {
    #[new]
    #[pyo3(signature = (**options))]
    fn new(options: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let mut o = SlamOptions::default();
        if let Some(d) = options {
            for (k, v) in d.iter() {
                let name: String = k.extract()?;
                set_option(&mut o, &name, &v)
                    .map_err(|e| PyValueError::new_err(format!("SLAM option {name}: {e}")))?;
            }
        }
        Ok(Slam {
            inner: CoreSlam::new(o).map_err(value_error)?,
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
        let p = py
            .detach(|| inner.add_scan_with_odometry(stamp, &pts, odometry))
            .map_err(value_error)?;
        Ok((p.x, p.y, p.theta))
    }

    /// The final optimization; call after the last scan.
    fn finish(&mut self, py: Python<'_>) -> PyResult<()> {
        let inner = &mut self.inner;
        py.detach(|| inner.finish()).map_err(value_error)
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
        d.set_item("loop_closures", s.loop_closures)?;
        d.set_item("closures_removed", s.closures_removed)?;
        d.set_item("closures_beyond_drift", s.closures_beyond_drift)?;
        d.set_item("global_searches", s.global_searches)?;
        d.set_item("global_closures", s.global_closures)?;
        d.set_item("global_ambiguous", s.global_ambiguous)?;
        d.set_item("optimizations", s.optimizations)?;
        d.set_item("correlative_runs", s.correlative_runs)?;
        d.set_item("retries", s.retries)?;
        d.set_item("odometry_fallbacks", s.odometry_fallbacks)?;
        d.set_item("optimize_seconds", s.optimize_seconds)?;
        d.set_item("optimize_run_seconds", s.optimize_run_seconds)?;
        d.set_item("loop_seconds", s.loop_seconds)?;
        d.set_item("loop_search_seconds", s.loop_search_seconds)?;
        d.set_item("match_ms_median", s.match_ms_median)?;
        d.set_item("match_ms_p90", s.match_ms_p90)?;
        Ok(d)
    }

    /// The pose graph in g2o format.
    fn graph_g2o(&self) -> PyResult<String> {
        g2o::write(self.inner.graph(), None).map_err(value_error)
    }
}

/// Hands the heap memory that is free but still held by the C allocator back to the
/// system (glibc's `malloc_trim`); returns whether any was. After a SLAM run the freed
/// submap grids, pyramids and solver workspaces lie scattered between live blocks,
/// where `free` alone does not return them (on the Freiburg hospital log 158 MiB of
/// resident memory). No-op (False) where the allocator is not glibc's.
#[pyfunction]
fn release_free_memory(py: Python<'_>) -> bool {
    py.detach(trim_heap)
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn trim_heap() -> bool {
    extern "C" {
        fn malloc_trim(pad: usize) -> std::os::raw::c_int;
    }
    // SAFETY: malloc_trim takes no pointers and is thread-safe (it locks every arena).
    unsafe { malloc_trim(0) != 0 }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn trim_heap() -> bool {
    false
}

/// Optimizes a g2o 2D pose graph (text); the first vertex (or the file's FIX) is held fixed.
/// Returns (optimized g2o text, report dict). A parse error names the line.
#[pyfunction]
#[pyo3(signature = (text, max_iterations=100))]
fn optimize_g2o<'py>(
    py: Python<'py>,
    text: &str,
    max_iterations: usize,
) -> PyResult<(String, Bound<'py, PyDict>)> {
    use lidarslam_core::pose_graph::levenberg_marquardt::{LevenbergMarquardt, LmOptions};
    let (out, report, vertices, edges) = py
        .detach(|| -> Result<_, Error> {
            let mut g = g2o::parse(text)?;
            let mut lm = LevenbergMarquardt::new(LmOptions {
                max_iterations,
                ..LmOptions::default()
            })?;
            let report = lm.optimize(&mut g.graph)?;
            let (v, e) = (g.graph.nodes().len(), g.graph.edges().len());
            Ok((g2o::write(&g.graph, Some(&g.ids))?, report, v, e))
        })
        .map_err(value_error)?;
    let d = PyDict::new(py);
    d.set_item("vertices", vertices)?;
    d.set_item("edges", edges)?;
    d.set_item("initial_chi2", report.initial_chi2)?;
    d.set_item("final_chi2", report.final_chi2)?;
    d.set_item("iterations", report.iterations)?;
    d.set_item("converged", report.converged)?;
    d.set_item("seconds", report.seconds)?;
    Ok((out, d))
}

/// A point-to-line ICP target: the k-d tree over the target points and one line normal per
/// point (`neighbours` nearest, PCA). Build it once to match several scans against it.
#[pyclass(name = "IcpTarget", module = "lidarslam._core", frozen)]
struct PyIcpTarget {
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
            .map_err(value_error)?;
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
enum IcpTargetArg<'py> {
    Built(PyRef<'py, PyIcpTarget>),
    Points(PyReadonlyArray2<'py, f64>),
}

/// ICP (point-to-line by default, Censi 2008) of `scan_points` (M, 2) against
/// `target` ((N, 2) points, or an `IcpTarget`), from `initial`. Options as the core's
/// `IcpOptions`; `neighbours` fits the target's lines when `target` is points.
#[pyfunction]
#[pyo3(signature = (
    target, scan_points, initial=(0.0, 0.0, 0.0), *, metric="point_to_line", kernel="cauchy",
    kernel_scale=0.05, max_correspondence_distance=0.5, max_iterations=50,
    translation_tolerance=1e-5, rotation_tolerance=1e-5, prior_weight=(0.0, 0.0), prior_fade=0.0,
    neighbours=lidarslam_core::matching::icp::DEFAULT_NEIGHBOURS,
))]
#[allow(clippy::too_many_arguments)]
fn icp_match<'py>(
    py: Python<'py>,
    target: IcpTargetArg<'py>,
    scan_points: PyReadonlyArray2<'py, f64>,
    initial: (f64, f64, f64),
    metric: &str,
    kernel: &str,
    kernel_scale: f64,
    max_correspondence_distance: f64,
    max_iterations: usize,
    translation_tolerance: f64,
    rotation_tolerance: f64,
    prior_weight: (f64, f64),
    prior_fade: f64,
    neighbours: usize,
) -> PyResult<MatchResult> {
    use lidarslam_core::matching::icp::{Icp, IcpMetric, IcpOptions, IcpTarget, RobustKernel};
    use lidarslam_core::matching::ScanMatcher;
    let metric = match metric {
        "point_to_line" => IcpMetric::PointToLine,
        "point_to_point" => IcpMetric::PointToPoint,
        other => {
            return Err(PyValueError::new_err(format!(
                "metric must be 'point_to_line' or 'point_to_point', got {other:?}"
            )))
        }
    };
    let kernel = match kernel {
        "cauchy" => RobustKernel::Cauchy,
        "huber" => RobustKernel::Huber,
        "none" => RobustKernel::None,
        other => {
            return Err(PyValueError::new_err(format!(
                "kernel must be 'cauchy', 'huber' or 'none', got {other:?}"
            )))
        }
    };
    let icp = Icp {
        options: IcpOptions {
            metric,
            kernel,
            kernel_scale,
            max_correspondence_distance,
            max_iterations,
            translation_tolerance,
            rotation_tolerance,
            prior_weight: [prior_weight.0, prior_weight.1],
            prior_fade,
        },
    };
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
    .map_err(value_error)
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<MatchResult>()?;
    m.add_class::<Slam>()?;
    m.add_function(wrap_pyfunction!(cast_rays, m)?)?;
    m.add_function(wrap_pyfunction!(pattern_match, m)?)?;
    m.add_function(wrap_pyfunction!(study_icp_match, m)?)?;
    m.add_function(wrap_pyfunction!(occupancy_map, m)?)?;
    m.add_function(wrap_pyfunction!(occupancy_pixels, m)?)?;
    m.add_function(wrap_pyfunction!(optimize_g2o, m)?)?;
    m.add_function(wrap_pyfunction!(release_free_memory, m)?)?;
    m.add_class::<PyIcpTarget>()?;
    m.add_function(wrap_pyfunction!(icp_match, m)?)?;
    Ok(())
}
