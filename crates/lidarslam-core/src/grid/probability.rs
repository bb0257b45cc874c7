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

mod insert;
#[cfg(test)]
mod tests;

use crate::error::{finite_points, non_negative, Error, Result};
use crate::geometry::Pose2;
use crate::grid::cells::CellView;
use crate::grid::occupancy::OccupancyGrid;
use crate::grid::GridGeometry;
use insert::{stencil, Stencil};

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
        for (i, &p) in base.iter().enumerate() {
            if p > unknown {
                let (x, y) = ((i % grid.width) as i64, (i / grid.width) as i64);
                grid.splat_kernel(x, y, p);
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
}
