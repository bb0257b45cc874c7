//! Grids over the plane: the probability grids scans are matched against
//! (`probability`, its max-pooled `pyramid`, the `cells` views the matchers read), the
//! occupancy map built from estimated poses (`occupancy`), and the cells points fall in
//! (`cell_set`).

pub mod cell_set;
pub mod cells;
pub mod occupancy;
pub mod probability;
pub mod pyramid;

use crate::error::{positive, Error, Result};

/// Where a grid lies: cell `(i, j)` covers `[ox + i/res, ox + (i+1)/res) x [oy + j/res, ...)`.
/// Row `j = 0` is the lowest `y` (the ROS map_server origin is that row's left edge).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridGeometry {
    pub origin: [f64; 2],
    pub resolution: f64,
    pub width: usize,
    pub height: usize,
}

/// Largest grid we build: 2^30 cells (4 GiB of f32 would be unreasonable).
const MAX_CELLS: u64 = 1 << 30;

/// `[min x, min y, max x, max y]` of `points`: an error if one is not finite
/// (`NonFinite`, "map points") or there are none (`EmptyScan`, "map").
pub fn bounding_box(points: impl IntoIterator<Item = [f64; 2]>) -> Result<[f64; 4]> {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for p in points {
        if !p[0].is_finite() || !p[1].is_finite() {
            return Err(Error::NonFinite { what: "map points" });
        }
        b = [
            b[0].min(p[0]),
            b[1].min(p[1]),
            b[2].max(p[0]),
            b[3].max(p[1]),
        ];
    }
    if !b[0].is_finite() {
        return Err(Error::EmptyScan { what: "map" });
    }
    Ok(b)
}

impl GridGeometry {
    pub fn new(
        origin: [f64; 2],
        resolution: f64,
        width: usize,
        height: usize,
    ) -> Result<GridGeometry> {
        positive("resolution", resolution)?;
        if !origin[0].is_finite() || !origin[1].is_finite() {
            return Err(Error::NonFinite {
                what: "grid origin",
            });
        }
        if width == 0 || height == 0 || (width as u64) * (height as u64) > MAX_CELLS {
            return Err(Error::TooLarge {
                what: format!("a {width} x {height} grid"),
            });
        }
        Ok(GridGeometry {
            origin,
            resolution,
            width,
            height,
        })
    }

    /// The smallest grid at `resolution` holding `points` with `margin` metres around them.
    pub fn covering(
        points: impl IntoIterator<Item = [f64; 2]>,
        resolution: f64,
        margin: f64,
    ) -> Result<GridGeometry> {
        positive("resolution", resolution)?;
        let b = bounding_box(points)?;
        let origin = [
            ((b[0] - margin) * resolution).floor() / resolution,
            ((b[1] - margin) * resolution).floor() / resolution,
        ];
        let w = ((b[2] + margin - origin[0]) * resolution).ceil() + 1.0;
        let h = ((b[3] + margin - origin[1]) * resolution).ceil() + 1.0;
        if w * h > MAX_CELLS as f64 {
            return Err(Error::TooLarge {
                what: format!("a {w} x {h} map at {resolution} cells/m"),
            });
        }
        GridGeometry::new(origin, resolution, w as usize, h as usize)
    }

    /// The cell holding point `p` (may be outside the grid).
    pub fn cell_of(&self, p: [f64; 2]) -> (i64, i64) {
        (
            ((p[0] - self.origin[0]) * self.resolution).floor() as i64,
            ((p[1] - self.origin[1]) * self.resolution).floor() as i64,
        )
    }

    pub fn contains(&self, c: (i64, i64)) -> bool {
        c.0 >= 0 && c.1 >= 0 && (c.0 as usize) < self.width && (c.1 as usize) < self.height
    }

    pub fn index(&self, c: (i64, i64)) -> usize {
        c.1 as usize * self.width + c.0 as usize
    }
}
