//! Localization on a fixed map: the core's `Localizer`.

use numpy::PyReadonlyArray2;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use lidarslam_core::localization::{LocalizationOptions, Localizer as CoreLocalizer};
use lidarslam_core::options::from_toml_table;
use lidarslam_core::pipeline::SlamOptions;
use lidarslam_core::Pose2;

use crate::convert::{pose_of, rows, toml_table};
use crate::errors::core_error;

/// Tracks scans on a fixed map whose occupied places are `map_points` (N, 2), with the
/// `[slam]` overrides `options` (their frontend's tracking); finds the robot on the
/// map by a global search when its pose is not known.
#[pyclass(module = "lidarslam._core")]
pub(crate) struct Localizer {
    inner: CoreLocalizer,
}

#[pymethods]
impl Localizer {
    #[new]
    #[pyo3(signature = (map_points, options=None))]
    fn new(
        py: Python<'_>,
        map_points: PyReadonlyArray2<'_, f64>,
        options: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let points = rows::<2>("map_points", &map_points)?;
        let table = match options {
            Some(d) => toml_table(d, "slam")?,
            None => toml::Table::new(),
        };
        let slam: SlamOptions = from_toml_table(&table, "slam").map_err(core_error)?;
        let inner = py
            .detach(|| CoreLocalizer::new(points, slam.frontend, LocalizationOptions::default()))
            .map_err(core_error)?;
        Ok(Localizer { inner })
    }

    /// The robot is at `pose` (x, y, theta) at `stamp`.
    fn set_pose(&mut self, stamp: f64, pose: (f64, f64, f64)) -> PyResult<()> {
        let pose: Pose2 = pose_of("initial pose", pose)?;
        self.inner.set_pose(stamp, pose).map_err(core_error)
    }

    /// Localizes a scan (points (N, 2) in the robot frame): (x, y, theta, score,
    /// localized, found).
    fn add_scan(
        &mut self,
        py: Python<'_>,
        stamp: f64,
        points: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<(f64, f64, f64, f64, bool, bool)> {
        let pts = rows::<2>("points", &points)?;
        let inner = &mut self.inner;
        let r = py
            .detach(|| inner.add_scan(stamp, &pts))
            .map_err(|e| crate::interruptible::raised(py, e))?;
        Ok((
            r.pose.x,
            r.pose.y,
            r.pose.theta,
            r.score,
            r.localized,
            r.found,
        ))
    }

    /// Counters: scans, global_searches, found, lost, unlocalized.
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner.stats();
        let d = PyDict::new(py);
        d.set_item("scans", s.scans)?;
        d.set_item("global_searches", s.global_searches)?;
        d.set_item("found", s.found)?;
        d.set_item("lost", s.lost)?;
        d.set_item("unlocalized", s.unlocalized)?;
        Ok(d)
    }
}
