//! From a laser's ranges to points, and simple point filters.

use crate::error::{positive, Result};

/// Beam layout of a planar laser: beam `i` points along `angle_min + i * angle_increment`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeamLayout {
    pub angle_min: f64,
    pub angle_increment: f64,
    /// Readings below this are no return.
    pub range_min: f64,
    /// Readings at or beyond this are no return (Intel stores 81.83 m with range_max 80).
    pub range_max: f64,
}

impl BeamLayout {
    /// Is `r` a usable return under this layout?
    pub fn is_return(&self, r: f64) -> bool {
        r.is_finite() && r > 0.0 && r >= self.range_min && r < self.range_max
    }
}

/// Valid returns as points in the laser frame (metres), in beam order.
pub fn ranges_to_points(ranges: &[f64], layout: &BeamLayout) -> Vec<[f64; 2]> {
    ranges
        .iter()
        .enumerate()
        .filter(|(_, r)| layout.is_return(**r))
        .map(|(i, r)| {
            let (s, c) = (layout.angle_min + i as f64 * layout.angle_increment).sin_cos();
            [r * c, r * s]
        })
        .collect()
}

/// Keeps the first point of every `voxel`-sized square cell (in input order), so the
/// result is deterministic and keeps the scan's order.
pub fn voxel_downsample(points: &[[f64; 2]], voxel: f64) -> Result<Vec<[f64; 2]>> {
    let voxel = positive("voxel", voxel)?;
    let mut seen = std::collections::HashSet::with_capacity(points.len());
    Ok(points
        .iter()
        .filter(|p| seen.insert(((p[0] / voxel).floor() as i64, (p[1] / voxel).floor() as i64)))
        .copied()
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn no_return_readings_are_dropped() {
        let layout = BeamLayout {
            angle_min: -FRAC_PI_2,
            angle_increment: FRAC_PI_2,
            range_min: 0.1,
            range_max: 80.0,
        };
        let pts = ranges_to_points(&[1.0, 81.83, f64::NAN, 0.05, 2.0], &layout);
        // beams 0 (-90 deg) survives; 1 is max-range; 2 NaN; 3 too short; 4 at +270 deg = -90 deg
        assert_eq!(pts.len(), 2);
        assert!((pts[0][0]).abs() < 1e-12 && (pts[0][1] + 1.0).abs() < 1e-12);
        assert!((pts[1][0]).abs() < 1e-12 && (pts[1][1] + 2.0).abs() < 1e-12);
        assert!(!layout.is_return(80.0));
    }

    #[test]
    fn voxel_keeps_first_point_per_cell() {
        let pts = [[0.01, 0.01], [0.02, 0.03], [0.11, 0.0], [-0.01, 0.0]];
        let out = voxel_downsample(&pts, 0.1).unwrap();
        assert_eq!(out, vec![[0.01, 0.01], [0.11, 0.0], [-0.01, 0.0]]);
        assert!(voxel_downsample(&pts, 0.0).is_err());
    }
}
