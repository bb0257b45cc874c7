//! The simulated world's lidar.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use lidarslam_core::sim::{scan_many, World};
use lidarslam_core::Pose2;

use crate::convert::rows;
use crate::errors::core_error;
use crate::interruptible;

/// Ranges seen from each pose: shape (K, B), `inf` for no return. `resolution` None = exact
/// geometry, else the world rasterized at that many cells per metre.
#[pyfunction]
#[pyo3(signature = (segments, circles, poses, angles, max_range, resolution=None))]
pub(crate) fn cast_rays<'py>(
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
    .map_err(core_error)?;
    let poses: Vec<Pose2> = rows::<3>("poses", &poses)?
        .into_iter()
        .map(|p| Pose2::new(p[0], p[1], p[2]))
        .collect();
    let angles = angles.as_array().to_vec();
    let (k, b) = (poses.len(), angles.len());
    let out = interruptible::run(py, || match resolution {
        None => scan_many(&world, &poses, &angles, max_range),
        Some(res) => world
            .rasterize(res)
            .and_then(|g| scan_many(&g, &poses, &angles, max_range)),
    })?;
    PyArray1::from_vec(py, out).reshape([k, b])
}
