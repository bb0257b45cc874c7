//! Occupancy maps of a run (map.pgm / map.png), and handing freed memory back.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use lidarslam_core::grid::occupancy::{map_geometry, map_pixels, OccupancyGrid};
use lidarslam_core::{Error, Pose2};

use crate::convert::rows;
use crate::interruptible;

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
#[pyo3(signature = (poses, points, offsets, resolution, margin, p_hit, p_miss, p_clamp))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn occupancy_map<'py>(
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
    let (probs, geometry) = interruptible::run(py, || -> Result<_, Error> {
        let scans: Vec<&[[f64; 2]]> = ranges.iter().map(|r| &points[r.clone()]).collect();
        let geometry = map_geometry(&poses, &scans, resolution, margin)?;
        let mut grid = OccupancyGrid::new(geometry, p_hit, p_miss, p_clamp)?;
        for (pose, scan) in poses.iter().zip(&scans) {
            lidarslam_core::interrupt::check()?;
            grid.insert(pose, scan)?;
        }
        Ok((grid.probabilities(), geometry))
    })?;
    let arr = PyArray1::from_vec(py, probs).reshape([geometry.height, geometry.width])?;
    Ok((arr, (geometry.origin[0], geometry.origin[1])))
}

/// The same map as `occupancy_map`, as map_server grey values: (pixels (H, W) uint8, row
/// 0 = lowest y, 205 = unknown, the values `probabilities_to_pixels` gives for
/// `occupancy_map`'s probabilities; (origin_x, origin_y)). Built in bands of rows: memory
/// for one byte per cell, not a float grid of the whole map.
#[pyfunction]
#[pyo3(signature = (poses, points, offsets, resolution, margin, p_hit, p_miss, p_clamp))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn occupancy_pixels<'py>(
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
    let (pixels, geometry) = interruptible::run(py, || {
        let scans: Vec<&[[f64; 2]]> = ranges.iter().map(|r| &points[r.clone()]).collect();
        map_pixels(&poses, &scans, resolution, margin, p_hit, p_miss, p_clamp)
    })?;
    drop(points);
    let arr = PyArray1::from_vec(py, pixels).reshape([geometry.height, geometry.width])?;
    Ok((arr, (geometry.origin[0], geometry.origin[1])))
}

/// Hands the heap memory that is free but still held by the C allocator back to the
/// system (glibc's `malloc_trim`); returns whether any was. After a SLAM run the freed
/// submap grids, pyramids and solver workspaces lie scattered between live blocks,
/// where `free` alone does not return them (on the Freiburg hospital log 158 MiB of
/// resident memory). No-op (False) where the allocator is not glibc's.
#[pyfunction]
pub(crate) fn release_free_memory(py: Python<'_>) -> bool {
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
