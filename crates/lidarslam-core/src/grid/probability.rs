//! Probability grid for scan matching: the lookup table that correlative and
//! branch-and-bound matchers score scans against.
//!
//! After Olson, "Real-time correlative scan matching", ICRA 2009, Sec. III: the
//! map is rasterized once into a table whose value falls off with the distance to
//! the nearest surface, so the score of a candidate pose is a sum of lookups and
//! the score surface is smooth; and after Cartographer's `ProbabilityGrid` (Hess
//! et al. 2016): one value per cell in `[0, 1]`, unknown cells hold a low value.
//!
//! Steps:
//! 1. Every cell starts at `unknown` (also the value of everything outside the grid).
//! 2. A hit (a scan return in the world frame) in cell `c` raises every cell `c'`
//!    within `3 sigma` of `c` (distance between cell centres) to at least
//!    `unknown + (hit - unknown) * exp(-|c - c'|^2 / (2 sigma^2))`   (kernel (K))
//!    Cells keep the maximum over all hits, so inserting is order independent.
//!    `sigma = 0` marks only the hit cells.
//! 3. From an occupancy grid, a cell observed with probability `p` splats `p` the
//!    same way ((K) with `p` for `hit`); unobserved cells are `unknown`, and
//!    an observed cell keeps its own `p` if no splat is higher (free cells may fall
//!    below `unknown`).
//!
//! Exact sums: every stored value is a multiple of `2^-27` ([`quantize`]; f32 values
//! of at least 1/16 already are, smaller ones move by less than 4e-9). A sum of up to
//! `2^26` such values in `f64` is then exact, so a scan's score does not depend on the
//! order its points are added in, and equal scores are true ties. The matchers rely on it.
//!
//! Growth (for submaps built scan by scan): [`ProbabilityGrid::insert_points`] grows
//! the grid when a hit's kernel would fall outside it. Growing reallocates with the
//! old cells copied to their same world positions; each side that has to grow
//! grows by at least half the grid's current size on that axis, so a submap that
//! keeps growing costs amortized O(1) per new cell. Cell indices are kept exact
//! across growth: the grid remembers the origin it was created with (`anchor`) and
//! the integer offset of its cell `(0, 0)` from it, and a world point `p` lies in
//! the cell `floor((p - anchor) * resolution) - offset`. Indices returned by
//! [`ProbabilityGrid::cell_of`] before a growth are therefore shifted by the growth
//! (see [`ProbabilityGrid::geometry`]).

use crate::error::{finite_points, non_negative, Error, Result};
use crate::geometry::Pose2;
use crate::grid::occupancy::OccupancyGrid;
use crate::grid::GridGeometry;

/// Largest grid we allocate (the same bound as [`GridGeometry`]).
const MAX_CELLS: u64 = 1 << 30;
/// Cell coordinates beyond this (in cells from the anchor) are refused.
const MAX_CELL_COORD: f64 = (1u64 << 40) as f64;
/// Largest kernel radius in cells.
const MAX_KERNEL_RADIUS: i64 = 256;

/// Values are stored on this lattice (see the module documentation).
pub const VALUE_QUANTUM: f64 = 1.0 / (1u64 << 27) as f64;

/// Rounds `v` to the nearest multiple of [`VALUE_QUANTUM`] (the identity for f32 values >= 1/16).
#[inline]
pub fn quantize(v: f32) -> f32 {
    ((v as f64 / VALUE_QUANTUM).round() * VALUE_QUANTUM) as f32
}

/// `v.floor()` for a cell index, inline (baseline x86-64 has no rounding instruction, so
/// `f64::floor` is a libm call, which showed in profiles of the searches' scan rotation).
/// Equal to `v.floor()` for every `v` except that `-0.0` gives `+0.0`: the same `i64` and
/// the same comparisons. NaN and infinities pass through; `|v| >= 2^52` is integral already.
#[inline(always)]
fn floor_index(v: f64) -> f64 {
    const INTEGRAL: f64 = (1u64 << 52) as f64;
    if v.abs() < INTEGRAL {
        let t = v as i64 as f64; // toward zero, exact for |v| < 2^52
        if t > v {
            t - 1.0
        } else {
            t
        }
    } else {
        v
    }
}

/// The error of [`ProbabilityGrid::lattice_cell`] (kept out of the hot path).
#[cold]
#[inline(never)]
fn far_point_error(p: [f64; 2], x: f64, y: f64) -> Error {
    if x.is_nan() || y.is_nan() {
        Error::NonFinite { what: "point" }
    } else {
        Error::TooLarge {
            what: format!("a point {p:?} far outside any sensible map"),
        }
    }
}

/// Options of a probability grid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProbabilityOptions {
    /// Standard deviation of the Gaussian kernel around each hit, metres (0 = hit cells only).
    pub sigma: f64,
    /// Value of cells never touched, and of everything outside the grid; in `[0, 1]`.
    pub unknown: f32,
    /// Value of a hit cell (the kernel's peak); in `[unknown, 1]`.
    pub hit: f32,
    /// Metres of unknown cells kept around the points when the grid is allocated or grows.
    pub margin: f64,
}

impl Default for ProbabilityOptions {
    fn default() -> Self {
        ProbabilityOptions {
            sigma: 0.05,
            unknown: 0.1,
            hit: 1.0,
            margin: 1.0,
        }
    }
}

impl ProbabilityOptions {
    fn validate(&self) -> Result<()> {
        non_negative("sigma", self.sigma)?;
        non_negative("margin", self.margin)?;
        let unit = |name, v: f32| {
            if v.is_finite() && (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(Error::InvalidParameter {
                    name,
                    reason: format!("must be in [0, 1], got {v}"),
                })
            }
        };
        unit("unknown", self.unknown)?;
        unit("hit", self.hit)?;
        if self.hit < self.unknown {
            return Err(Error::InvalidParameter {
                name: "hit",
                reason: format!("must be >= unknown ({}), got {}", self.unknown, self.hit),
            });
        }
        Ok(())
    }
}

/// A read-only window onto a raster of cell values: cell `(x, y)` is
/// `data[(y - y0) * width + (x - x0)]`; every other cell has the value `outside`.
/// The values are f32 grid values, or (`T = u8`) codes of them (see [`CodedView`]).
#[derive(Clone, Copy, Debug)]
pub struct CellView<'a, T = f32> {
    pub data: &'a [T],
    pub x0: i64,
    pub y0: i64,
    pub width: usize,
    pub height: usize,
    pub outside: T,
}

impl<'a, T: Copy> CellView<'a, T> {
    /// The value of cell `(x, y)`.
    #[inline]
    pub fn get(&self, x: i64, y: i64) -> T {
        let (i, j) = (x - self.x0, y - self.y0);
        if i >= 0 && j >= 0 && (i as u64) < self.width as u64 && (j as u64) < self.height as u64 {
            self.data[j as usize * self.width + i as usize]
        } else {
            self.outside
        }
    }

    /// Row `y` (cells `x0 .. x0 + width`), or `None` if it lies outside.
    #[inline]
    pub fn row(&self, y: i64) -> Option<&'a [T]> {
        let j = y - self.y0;
        if j >= 0 && (j as u64) < self.height as u64 {
            let start = j as usize * self.width;
            Some(&self.data[start..start + self.width])
        } else {
            None
        }
    }
}

/// Cell values by coordinate: what scan scores are summed from.
pub trait Cells {
    /// The value of cell `(x, y)`.
    fn value(&self, x: i64, y: i64) -> f32;
}

impl Cells for CellView<'_> {
    #[inline]
    fn value(&self, x: i64, y: i64) -> f32 {
        self.get(x, y)
    }
}

/// A raster of byte codes of values: cell `(x, y)` has the value `palette[codes.get(x, y)]`.
/// Exactly the values of the raster it encodes, so scores summed from it are identical.
#[derive(Clone, Copy, Debug)]
pub struct CodedView<'a> {
    pub codes: CellView<'a, u8>,
    pub palette: &'a [f32; 256],
}

impl Cells for CodedView<'_> {
    #[inline]
    fn value(&self, x: i64, y: i64) -> f32 {
        self.palette[self.codes.get(x, y) as usize]
    }
}

/// A probability grid (see the module documentation).
#[derive(Clone, Debug)]
pub struct ProbabilityGrid {
    options: ProbabilityOptions,
    resolution: f64,
    anchor: [f64; 2],
    /// Lattice cell (relative to `anchor`) of grid cell `(0, 0)`.
    offset: [i64; 2],
    width: usize,
    height: usize,
    cells: Vec<f32>,
    /// Kernel: cell offsets and their weights `exp(-d^2 / (2 sigma^2))` in `(0, 1]`.
    stencil: Stencil,
    radius: i64,
}

/// Kernel cells: offsets `(dx, dy)` and weights.
type Stencil = Vec<(i64, i64, f64)>;

/// Offsets and weights of the truncated Gaussian at `3 sigma` (kernel (K)), and its radius.
fn stencil(sigma: f64, resolution: f64) -> Result<(Stencil, i64)> {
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
    /// An all-unknown grid over `geometry` (it grows if later points need it).
    /// `options.unknown` and `options.hit` are kept [`quantize`]d.
    pub fn new(geometry: GridGeometry, options: ProbabilityOptions) -> Result<ProbabilityGrid> {
        options.validate()?;
        let options = ProbabilityOptions {
            unknown: quantize(options.unknown),
            hit: quantize(options.hit),
            ..options
        };
        let g = GridGeometry::new(
            geometry.origin,
            geometry.resolution,
            geometry.width,
            geometry.height,
        )?;
        let (stencil, radius) = stencil(options.sigma, g.resolution)?;
        Ok(ProbabilityGrid {
            options,
            resolution: g.resolution,
            anchor: g.origin,
            offset: [0, 0],
            width: g.width,
            height: g.height,
            cells: vec![options.unknown; g.width * g.height],
            stencil,
            radius,
        })
    }

    /// A grid at `resolution` (cells per metre) holding the hits `points` (world frame).
    pub fn from_points(
        points: &[[f64; 2]],
        resolution: f64,
        options: ProbabilityOptions,
    ) -> Result<ProbabilityGrid> {
        options.validate()?;
        finite_points("map points", points)?;
        let pad = options.margin + 3.0 * options.sigma;
        let geometry = GridGeometry::covering(points.iter().copied(), resolution, pad)?;
        let mut grid = ProbabilityGrid::new(geometry, options)?;
        grid.insert_points(&Pose2::IDENTITY, points)?;
        Ok(grid)
    }

    /// A grid over `geometry` with the given cell values (row-major from the lowest row),
    /// as they are ([`quantize`]d): no kernel is applied. Values must be finite and in `[0, 1]`.
    pub fn from_values(
        geometry: GridGeometry,
        values: Vec<f32>,
        options: ProbabilityOptions,
    ) -> Result<ProbabilityGrid> {
        let mut grid = ProbabilityGrid::new(geometry, options)?;
        if values.len() != grid.cells.len() {
            return Err(Error::InvalidParameter {
                name: "values",
                reason: format!(
                    "expected {} x {} = {} values, got {}",
                    grid.width,
                    grid.height,
                    grid.cells.len(),
                    values.len()
                ),
            });
        }
        if values.iter().any(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "grid values",
            });
        }
        if let Some(v) = values.iter().find(|v| !(0.0..=1.0).contains(*v)) {
            return Err(Error::InvalidParameter {
                name: "values",
                reason: format!("must be in [0, 1], got {v}"),
            });
        }
        grid.cells = values.into_iter().map(quantize).collect();
        Ok(grid)
    }

    /// A grid over the occupancy grid's geometry: unobserved cells are `unknown`, an
    /// observed cell of probability `p` splats `p` with the kernel (module docs, step 3).
    pub fn from_occupancy(
        occupancy: &OccupancyGrid,
        options: ProbabilityOptions,
    ) -> Result<ProbabilityGrid> {
        let mut grid = ProbabilityGrid::new(*occupancy.geometry(), options)?;
        let probs = occupancy.probabilities();
        let unknown = grid.options.unknown;
        let base: Vec<f32> = probs
            .iter()
            .map(|&p| {
                if p.is_nan() {
                    unknown
                } else {
                    quantize(p.clamp(0.0, 1.0))
                }
            })
            .collect();
        grid.cells.clone_from(&base);
        let (w, h) = (grid.width as i64, grid.height as i64);
        for (i, &p) in base.iter().enumerate() {
            if p > unknown {
                let (x, y) = ((i % grid.width) as i64, (i / grid.width) as i64);
                for &(dx, dy, k) in &grid.stencil {
                    let (cx, cy) = (x + dx, y + dy);
                    if cx >= 0 && cy >= 0 && cx < w && cy < h {
                        let v = splat(unknown, p, k);
                        let c = &mut grid.cells[(cy * w + cx) as usize];
                        if v > *c {
                            *c = v;
                        }
                    }
                }
            }
        }
        Ok(grid)
    }

    pub fn options(&self) -> &ProbabilityOptions {
        &self.options
    }

    /// Cells per metre.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// The value of cells never touched and of everything outside.
    pub fn unknown(&self) -> f32 {
        self.options.unknown
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// Where the grid lies now (its origin moves when it grows).
    pub fn geometry(&self) -> GridGeometry {
        let r = self.resolution;
        GridGeometry {
            origin: [
                self.anchor[0] + self.offset[0] as f64 / r,
                self.anchor[1] + self.offset[1] as f64 / r,
            ],
            resolution: r,
            width: self.width,
            height: self.height,
        }
    }

    /// Cell values, row-major from the lowest row.
    pub fn values(&self) -> &[f32] {
        &self.cells
    }

    /// All cells as a view (outside = `unknown`).
    pub fn view(&self) -> CellView<'_> {
        CellView {
            data: &self.cells,
            x0: 0,
            y0: 0,
            width: self.width,
            height: self.height,
            outside: self.options.unknown,
        }
    }

    /// The lattice cell (relative to the anchor) holding `p`, or an error for points
    /// absurdly far away (or non-finite).
    #[inline]
    fn lattice_cell(&self, p: [f64; 2]) -> Result<(i64, i64)> {
        let x = floor_index((p[0] - self.anchor[0]) * self.resolution);
        let y = floor_index((p[1] - self.anchor[1]) * self.resolution);
        if !(x.abs() <= MAX_CELL_COORD && y.abs() <= MAX_CELL_COORD) {
            return Err(far_point_error(p, x, y));
        }
        Ok((x as i64, y as i64))
    }

    /// The grid cell holding `p` (may lie outside the grid); errors for non-finite
    /// points or points more than 2^40 cells away.
    #[inline]
    pub fn cell_of(&self, p: [f64; 2]) -> Result<(i64, i64)> {
        let (x, y) = self.lattice_cell(p)?;
        Ok((x - self.offset[0], y - self.offset[1]))
    }

    /// The cells of `points` rotated by `(sin, cos)` and translated by `t`: the same as
    /// [`ProbabilityGrid::cell_of`] of `[t[0] + cos p[0] - sin p[1], t[1] + sin p[0] + cos p[1]]`
    /// for each point, and the same error for the first point it refuses. The searches
    /// discretise a scan at every angle of their window through this (`matching/search.rs`).
    pub fn cells_of_rotated(
        &self,
        t: [f64; 2],
        sin: f64,
        cos: f64,
        points: &[[f64; 2]],
    ) -> Result<Vec<(i64, i64)>> {
        // floor(v) for |v| < 2^51 without a branch or a libm call, so that the loop
        // vectorises: adding 1.5 * 2^52 rounds v to the nearest integer r (exactly: the
        // sum has no fractional bits), floor(v) is r or r - 1, and the integer sits in the
        // low bits of (floor(v) + 1.5 * 2^52).
        const MAGIC: f64 = 6_755_399_441_055_744.0;
        let floor = |v: f64| -> i64 {
            let r = (v + MAGIC) - MAGIC;
            let f = r - if r > v { 1.0 } else { 0.0 };
            (f + MAGIC).to_bits() as i64 - MAGIC.to_bits() as i64
        };
        let (anchor, res, offset) = (self.anchor, self.resolution, self.offset);
        let mut cells = vec![(0i64, 0i64); points.len()];
        let mut usable = true;
        for (cell, p) in cells.iter_mut().zip(points) {
            let vx = ((t[0] + cos * p[0] - sin * p[1]) - anchor[0]) * res;
            let vy = ((t[1] + sin * p[0] + cos * p[1]) - anchor[1]) * res;
            // Strictly inside the lattice bound (NaN fails): then floor is exact above.
            usable &= vx.abs() < MAX_CELL_COORD && vy.abs() < MAX_CELL_COORD;
            *cell = (floor(vx) - offset[0], floor(vy) - offset[1]);
        }
        if usable {
            return Ok(cells);
        }
        // Some point is at or beyond the bound: the exact check (and error) of cell_of.
        points
            .iter()
            .map(|p| {
                self.cell_of([
                    t[0] + cos * p[0] - sin * p[1],
                    t[1] + sin * p[0] + cos * p[1],
                ])
            })
            .collect()
    }

    /// The value of grid cell `c` (`unknown` outside).
    pub fn value(&self, c: (i64, i64)) -> f32 {
        self.view().get(c.0, c.1)
    }

    /// The value at world point `p` (`unknown` outside or for unusable points).
    pub fn value_at(&self, p: [f64; 2]) -> f32 {
        self.cell_of(p)
            .map(|c| self.value(c))
            .unwrap_or(self.options.unknown)
    }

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
        let (w, h) = (self.width as i64, self.height as i64);
        let (unknown, hit) = (self.options.unknown, self.options.hit);
        for &(lx, ly) in &cells {
            let (x, y) = (lx - self.offset[0], ly - self.offset[1]);
            for &(dx, dy, k) in &self.stencil {
                let (cx, cy) = (x + dx, y + dy);
                if cx >= 0 && cy >= 0 && cx < w && cy < h {
                    let v = splat(unknown, hit, k);
                    let c = &mut self.cells[(cy * w + cx) as usize];
                    if v > *c {
                        *c = v;
                    }
                }
            }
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
}

/// Kernel (K): the value a source of value `p` gives a cell at kernel weight `k`, quantized.
#[inline]
fn splat(unknown: f32, p: f32, k: f64) -> f32 {
    quantize((unknown as f64 + (p as f64 - unknown as f64) * k) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts(sigma: f64) -> ProbabilityOptions {
        ProbabilityOptions {
            sigma,
            unknown: 0.1,
            hit: 1.0,
            margin: 0.0,
        }
    }

    #[test]
    fn values_are_quantized() {
        assert_eq!(quantize(0.1), 0.1);
        assert_eq!(quantize(0.9), 0.9);
        assert_eq!(quantize(1.0), 1.0);
        assert_eq!(quantize(0.0), 0.0);
        assert_eq!(quantize(1e-10), 0.0);
        assert_eq!(quantize(1e-8) as f64, VALUE_QUANTUM);
        let g = GridGeometry::new([0.0, 0.0], 1.0, 2, 1).unwrap();
        let grid = ProbabilityGrid::from_values(g, vec![0.3, 1.2e-8], opts(0.0)).unwrap();
        assert_eq!(grid.values(), &[0.3, (2.0 * VALUE_QUANTUM) as f32]);
    }

    #[test]
    fn hits_without_kernel_mark_only_their_cells() {
        let g = GridGeometry::new([0.0, 0.0], 1.0, 4, 3).unwrap();
        let mut grid = ProbabilityGrid::new(g, opts(0.0)).unwrap();
        grid.insert_points(&Pose2::IDENTITY, &[[1.5, 1.5], [3.2, 0.1]])
            .unwrap();
        assert_eq!(grid.value((1, 1)), 1.0);
        assert_eq!(grid.value((3, 0)), 1.0);
        assert_eq!(grid.value((0, 0)), 0.1);
        assert_eq!(grid.value((-1, 0)), 0.1);
        assert_eq!(grid.value((4, 0)), 0.1);
        assert_eq!(grid.value_at([1.99, 1.0]), 1.0);
        assert_eq!((grid.width(), grid.height()), (4, 3));
    }

    #[test]
    fn kernel_values_follow_the_kernel() {
        // One hit at the centre of cell (3, 3) of a 1 m grid, sigma 1 m: radius 3 cells.
        let g = GridGeometry::new([0.0, 0.0], 1.0, 7, 7).unwrap();
        let mut grid = ProbabilityGrid::new(g, opts(1.0)).unwrap();
        grid.insert_points(&Pose2::IDENTITY, &[[3.5, 3.5]]).unwrap();
        let expect = |d2: f64| (0.1f32 as f64 + (1.0 - 0.1f32 as f64) * (-d2 / 2.0).exp()) as f32;
        assert_eq!(grid.value((3, 3)), 1.0);
        assert_eq!(grid.value((4, 3)), expect(1.0));
        assert_eq!(grid.value((4, 4)), expect(2.0));
        assert_eq!(grid.value((6, 3)), expect(9.0));
        // (6, 5) is at distance^2 = 13 > 9: outside the truncated kernel.
        assert_eq!(grid.value((6, 5)), 0.1);
        // A second hit next to it keeps the maximum.
        grid.insert_points(&Pose2::IDENTITY, &[[4.5, 3.5]]).unwrap();
        assert_eq!(grid.value((4, 3)), 1.0);
        assert_eq!(grid.value((3, 3)), 1.0);
        assert_eq!(grid.value((5, 3)), expect(1.0));
    }

    #[test]
    fn pose_moves_points_into_the_world() {
        let g = GridGeometry::new([0.0, 0.0], 10.0, 20, 20).unwrap();
        let mut grid = ProbabilityGrid::new(g, opts(0.0)).unwrap();
        grid.insert_points(
            &Pose2::new(1.0, 0.5, std::f64::consts::FRAC_PI_2),
            &[[0.5, 0.0]],
        )
        .unwrap();
        // (0.5, 0) rotated a quarter turn is (0, 0.5); plus (1, 0.5) -> (1.0, 1.0) + tiny rounding.
        let c = grid.cell_of([1.0 + 1e-9, 1.0 + 1e-9]).unwrap();
        assert_eq!(grid.value(c), 1.0);
    }

    #[test]
    fn grows_and_keeps_cells_in_place() {
        let g = GridGeometry::new([0.0, 0.0], 10.0, 10, 10).unwrap();
        let mut grid = ProbabilityGrid::new(
            g,
            ProbabilityOptions {
                margin: 0.2,
                ..opts(0.1)
            },
        )
        .unwrap();
        grid.insert_points(&Pose2::IDENTITY, &[[0.55, 0.55]])
            .unwrap();
        let before: Vec<(usize, f32)> = grid
            .values()
            .iter()
            .copied()
            .enumerate()
            .filter(|(_, v)| *v > 0.1)
            .collect();
        let snapshot: Vec<([f64; 2], f32)> = before
            .iter()
            .map(|&(i, v)| {
                let geo = grid.geometry();
                let (x, y) = ((i % geo.width) as f64, (i / geo.width) as f64);
                (
                    [
                        geo.origin[0] + (x + 0.5) / 10.0,
                        geo.origin[1] + (y + 0.5) / 10.0,
                    ],
                    v,
                )
            })
            .collect();
        // Far to the lower left and upper right: both sides grow.
        grid.insert_points(&Pose2::IDENTITY, &[[-3.05, -2.05], [4.05, 3.05]])
            .unwrap();
        let geo = grid.geometry();
        assert!(
            geo.origin[0] <= -3.05 - 0.3 + 1e-9 && geo.origin[1] <= -2.05 - 0.3 + 1e-9,
            "{geo:?}"
        );
        assert!(geo.origin[0] + geo.width as f64 / 10.0 >= 4.05 + 0.3);
        for (p, v) in snapshot {
            assert_eq!(grid.value_at(p), v, "at {p:?}");
        }
        assert_eq!(grid.value_at([-3.05, -2.05]), 1.0);
        assert_eq!(grid.value_at([4.05, 3.05]), 1.0);
        // Growing is amortized: a small step past the edge grows by half the size.
        let w = grid.width();
        let edge = geo.origin[0] + geo.width as f64 / 10.0;
        grid.insert_points(&Pose2::IDENTITY, &[[edge - 0.25, 0.0]])
            .unwrap();
        assert!(grid.width() >= w + w / 2, "{} vs {w}", grid.width());
    }

    #[test]
    fn from_points_covers_with_margin() {
        let pts = [[0.0, 0.0], [2.0, 1.0]];
        let grid = ProbabilityGrid::from_points(&pts, 20.0, ProbabilityOptions::default()).unwrap();
        assert_eq!(grid.value_at([0.0, 0.0]), 1.0);
        assert_eq!(grid.value_at([2.0, 1.0]), 1.0);
        let geo = grid.geometry();
        assert!(geo.origin[0] <= -1.15 && geo.origin[1] <= -1.15);
        // Kernel halfway: 1 sigma away (one cell at 20 cells/m, sigma 5 cm) -> exp(-1/2).
        let v = grid.value_at([0.05, 0.0]) as f64;
        assert!((v - (0.1 + 0.9 * (-0.5f64).exp())).abs() < 1e-6, "{v}");
    }

    #[test]
    fn from_occupancy_uses_probabilities() {
        let g = GridGeometry::new([0.0, 0.0], 10.0, 30, 10).unwrap();
        let mut occ = OccupancyGrid::new(g, 0.7, 0.4, 0.98).unwrap();
        occ.insert(&Pose2::new(0.05, 0.55, 0.0), &[[2.0, 0.0]])
            .unwrap();
        let probs = occ.probabilities();
        let grid = ProbabilityGrid::from_occupancy(
            &occ,
            ProbabilityOptions {
                sigma: 0.0,
                ..opts(0.0)
            },
        )
        .unwrap();
        for (i, (&p, &v)) in probs.iter().zip(grid.values()).enumerate() {
            if p.is_nan() {
                assert_eq!(v, 0.1, "cell {i}");
            } else {
                assert_eq!(v, p, "cell {i}");
            }
        }
        // With a kernel, the wall's probability 0.7 spreads to its neighbours.
        let blurred = ProbabilityGrid::from_occupancy(&occ, opts(0.1)).unwrap();
        let expect = (0.1f32 as f64 + (0.7f32 as f64 - 0.1f32 as f64) * (-0.5f64).exp()) as f32;
        let wall = probs[5 * 30 + 20];
        assert!((wall - 0.7).abs() < 1e-6);
        let expect_wall_side =
            (0.1f32 as f64 + (wall as f64 - 0.1f32 as f64) * (-0.5f64).exp()) as f32;
        assert!((expect - expect_wall_side).abs() < 1e-6);
        assert_eq!(blurred.value((20, 6)), expect_wall_side);
        assert_eq!(blurred.value((20, 5)), wall);
    }

    #[test]
    fn rotated_cells_are_cell_of_every_point() {
        // Against cell_of point by point: random points and angles, points on cell
        // borders (exact and one ulp off), negative zero, and the lattice bound.
        let mut rng = crate::matching::search::scenes::Rng(11);
        let mut grid = ProbabilityGrid::new(
            GridGeometry::new([-3.3, 1.7], 20.0, 40, 30).unwrap(),
            opts(0.05),
        )
        .unwrap();
        grid.insert_points(&Pose2::IDENTITY, &[[-9.0, -4.0], [8.0, 6.0]])
            .unwrap(); // grown: offset != 0
        let mut points: Vec<[f64; 2]> = (0..500)
            .map(|_| [rng.uniform(-40.0, 40.0), rng.uniform(-40.0, 40.0)])
            .collect();
        for k in -60..60 {
            let v = k as f64 * 0.05 - 3.3;
            points.extend([
                [v, 1.7],
                [f64::from_bits(v.to_bits() + 1), 0.0],
                [f64::from_bits(v.to_bits() - 1), -0.0],
            ]);
        }
        points.extend([[0.0, -0.0], [-0.0, 0.0], [1e-300, -1e-300], [-0.025, 0.025]]);
        let check = |t: [f64; 2], theta: f64, pts: &[[f64; 2]]| {
            let (s, c) = theta.sin_cos();
            let expected: Result<Vec<_>> = pts
                .iter()
                .map(|p| grid.cell_of([t[0] + c * p[0] - s * p[1], t[1] + s * p[0] + c * p[1]]))
                .collect();
            let got = grid.cells_of_rotated(t, s, c, pts);
            assert_eq!(
                format!("{got:?}"),
                format!("{expected:?}"),
                "t {t:?} theta {theta}"
            );
        };
        check([0.0, 0.0], 0.0, &points);
        for _ in 0..50 {
            check(
                [rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0)],
                rng.uniform(-3.2, 3.2),
                &points,
            );
        }
        // At and beyond the bound of 2^40 cells, non-finite points: the errors of cell_of.
        let edge = MAX_CELL_COORD / 20.0 - 3.3;
        for bad in [
            [edge, 0.0],
            [edge + 0.01, 0.0],
            [-edge - 6.6, 0.0],
            [1e300, 0.0],
            [f64::NAN, 0.0],
            [0.0, f64::INFINITY],
        ] {
            check([0.0, 0.0], 0.0, &[[1.0, 1.0], bad, [f64::NAN, 0.0]]);
        }
        check([0.0, 0.0], 0.3, &[]);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let g = GridGeometry::new([0.0, 0.0], 1.0, 3, 3).unwrap();
        for bad in [
            ProbabilityOptions {
                sigma: -1.0,
                ..opts(0.0)
            },
            ProbabilityOptions {
                sigma: f64::NAN,
                ..opts(0.0)
            },
            ProbabilityOptions {
                unknown: 1.5,
                ..opts(0.0)
            },
            ProbabilityOptions {
                hit: 0.05,
                ..opts(0.0)
            },
            ProbabilityOptions {
                margin: -1.0,
                ..opts(0.0)
            },
        ] {
            assert!(
                matches!(
                    ProbabilityGrid::new(g, bad),
                    Err(Error::InvalidParameter { .. })
                ),
                "{bad:?}"
            );
        }
        let bad_geo = GridGeometry {
            origin: [0.0, 0.0],
            resolution: 0.0,
            width: 3,
            height: 3,
        };
        assert!(ProbabilityGrid::new(bad_geo, opts(0.0)).is_err());
        let bad_geo = GridGeometry {
            origin: [0.0, 0.0],
            resolution: 1.0,
            width: 0,
            height: 3,
        };
        assert!(ProbabilityGrid::new(bad_geo, opts(0.0)).is_err());
        assert!(ProbabilityGrid::new(
            g,
            ProbabilityOptions {
                sigma: 1e6,
                ..opts(0.0)
            }
        )
        .is_err());
        assert!(matches!(
            ProbabilityGrid::from_points(&[], 1.0, opts(0.0)),
            Err(Error::EmptyScan { .. })
        ));
        assert!(ProbabilityGrid::from_points(&[[0.0, 0.0]], -1.0, opts(0.0)).is_err());
        let mut grid = ProbabilityGrid::new(g, opts(0.0)).unwrap();
        assert!(matches!(
            grid.insert_points(&Pose2::IDENTITY, &[[f64::NAN, 0.0]]),
            Err(Error::NonFinite { .. })
        ));
        assert!(grid
            .insert_points(&Pose2::new(f64::INFINITY, 0.0, 0.0), &[[0.0, 0.0]])
            .is_err());
        assert!(matches!(
            grid.insert_points(&Pose2::IDENTITY, &[[1e300, 0.0]]),
            Err(Error::TooLarge { .. })
        ));
        assert!(matches!(
            grid.insert_points(&Pose2::IDENTITY, &[[1e6, 1e6]]),
            Err(Error::TooLarge { .. })
        ));
        assert_eq!((grid.width(), grid.height()), (3, 3));
        assert!(ProbabilityGrid::from_values(g, vec![0.5; 8], opts(0.0)).is_err());
        assert!(ProbabilityGrid::from_values(g, vec![f32::NAN; 9], opts(0.0)).is_err());
        assert!(ProbabilityGrid::from_values(g, vec![1.5; 9], opts(0.0)).is_err());
        assert!(ProbabilityGrid::from_values(g, vec![0.5; 9], opts(0.0)).is_ok());
        assert_eq!(grid.value_at([f64::NAN, 0.0]), 0.1);
        assert!(grid.cell_of([f64::NAN, 0.0]).is_err());
    }
}
