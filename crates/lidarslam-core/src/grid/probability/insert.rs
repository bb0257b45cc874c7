//! Inserting into the probability grid: the kernel (K) of the module documentation
//! (its stencil and its splatting) and growth (`grid/probability.rs`, "Growth").

use super::{quantize, ProbabilityGrid, MAX_CELLS, MAX_CELL_COORD, MAX_KERNEL_RADIUS};
use crate::error::{finite_points, Error, Result};
use crate::geometry::Pose2;

/// Kernel cells: offsets `(dx, dy)` and weights.
pub(super) type Stencil = Vec<(i64, i64, f64)>;

/// Offsets and weights of the truncated Gaussian at `3 sigma` (kernel (K)), and its radius.
pub(super) fn stencil(sigma: f64, resolution: f64) -> Result<(Stencil, i64)> {
    if sigma == 0.0 {
        return Ok((vec![(0, 0, 1.0)], 0));
    }
    let r = (3.0 * sigma * resolution).floor();
    if r > MAX_KERNEL_RADIUS as f64 {
        return Err(Error::TooLarge {
            what: format!("a kernel of {r} cells radius (sigma * resolution too large)"),
        });
    }
    let r = r as i64;
    let cell = 1.0 / resolution;
    let mut out = Vec::new();
    for dy in -r..=r {
        for dx in -r..=r {
            if dx * dx + dy * dy <= r * r {
                let d2 = ((dx * dx + dy * dy) as f64) * cell * cell;
                out.push((dx, dy, (-d2 / (2.0 * sigma * sigma)).exp()));
            }
        }
    }
    Ok((out, r))
}

impl ProbabilityGrid {
    /// Inserts hits: `points` in the sensor frame, `pose` the sensor's pose in the
    /// grid's frame. Grows the grid as needed (module docs). On error nothing changes.
    pub fn insert_points(&mut self, pose: &Pose2, points: &[[f64; 2]]) -> Result<()> {
        if !pose.is_finite() {
            return Err(Error::NonFinite { what: "scan pose" });
        }
        finite_points("scan points", points)?;
        let world = pose.transform_points(points);
        let cells = world
            .iter()
            .map(|&p| self.lattice_cell(p))
            .collect::<Result<Vec<_>>>()?;
        if cells.is_empty() {
            return Ok(());
        }
        let mut b = [i64::MAX, i64::MAX, i64::MIN, i64::MIN];
        for &(x, y) in &cells {
            b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
        }
        let r = self.radius;
        self.grow_to([b[0] - r, b[1] - r, b[2] + r, b[3] + r])?;
        let hit = self.options.hit;
        for &(lx, ly) in &cells {
            let (x, y) = (lx - self.offset[0], ly - self.offset[1]);
            self.splat_kernel(x, y, hit);
        }
        Ok(())
    }

    /// Makes sure the lattice box `[x0, y0, x1, y1]` (inclusive) lies inside the grid.
    fn grow_to(&mut self, need: [i64; 4]) -> Result<()> {
        let cur = [
            self.offset[0],
            self.offset[1],
            self.offset[0] + self.width as i64 - 1,
            self.offset[1] + self.height as i64 - 1,
        ];
        if need[0] >= cur[0] && need[1] >= cur[1] && need[2] <= cur[2] && need[3] <= cur[3] {
            return Ok(());
        }
        let m = (self.options.margin * self.resolution)
            .ceil()
            .min(MAX_CELL_COORD) as i64;
        let (hw, hh) = ((self.width / 2) as i64, (self.height / 2) as i64);
        let lo = |need: i64, cur: i64, half: i64| {
            if need < cur {
                cur - (cur - need + m).max(half)
            } else {
                cur
            }
        };
        let hi = |need: i64, cur: i64, half: i64| {
            if need > cur {
                cur + (need - cur + m).max(half)
            } else {
                cur
            }
        };
        let new = [
            lo(need[0], cur[0], hw),
            lo(need[1], cur[1], hh),
            hi(need[2], cur[2], hw),
            hi(need[3], cur[3], hh),
        ];
        let (nw, nh) = ((new[2] - new[0] + 1) as u64, (new[3] - new[1] + 1) as u64);
        if nw.saturating_mul(nh) > MAX_CELLS {
            return Err(Error::TooLarge {
                what: format!("growing the probability grid to {nw} x {nh} cells"),
            });
        }
        let (nw, nh) = (nw as usize, nh as usize);
        let mut cells = vec![self.options.unknown; nw * nh];
        let (sx, sy) = ((cur[0] - new[0]) as usize, (cur[1] - new[1]) as usize);
        for j in 0..self.height {
            let src = &self.cells[j * self.width..(j + 1) * self.width];
            let start = (j + sy) * nw + sx;
            cells[start..start + self.width].copy_from_slice(src);
        }
        self.cells = cells;
        self.offset = [new[0], new[1]];
        self.width = nw;
        self.height = nh;
        Ok(())
    }

    /// Kernel (K) around grid cell `(x, y)` for a source of value `p`: every stencil cell
    /// inside the grid is raised to at least [`splat`]`(unknown, p, k)`.
    #[inline]
    pub(super) fn splat_kernel(&mut self, x: i64, y: i64, p: f32) {
        let (w, h) = (self.width as i64, self.height as i64);
        let unknown = self.options.unknown;
        for &(dx, dy, k) in &self.stencil {
            let (cx, cy) = (x + dx, y + dy);
            if cx >= 0 && cy >= 0 && cx < w && cy < h {
                let v = splat(unknown, p, k);
                let c = &mut self.cells[(cy * w + cx) as usize];
                if v > *c {
                    *c = v;
                }
            }
        }
    }
}

/// Kernel (K): the value a source of value `p` gives a cell at kernel weight `k`, quantized.
#[inline]
fn splat(unknown: f32, p: f32, k: f64) -> f32 {
    quantize((unknown as f64 + (p as f64 - unknown as f64) * k) as f32)
}
