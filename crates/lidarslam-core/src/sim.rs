//! Ray casting for the simulated world: exact against line segments and circles,
//! or on the world rasterized at a resolution (cells per metre), as the study's
//! simulated lidar saw an occupancy map of a set resolution.
//!
//! Polygons are given as their edges (segments). A range is the distance from the
//! beam origin to the first surface hit; `f64::INFINITY` means no return within
//! `max_range`.

use rayon::prelude::*;

use crate::error::{finite_points, non_negative, positive, Error, Result};
use crate::geometry::Pose2;

/// Anything a beam can be cast into.
pub trait RayCaster: Sync {
    /// Distance along the unit direction `(cos a, sin a)` from `origin` to the first
    /// surface, or `INFINITY` if none lies within `max_range`.
    fn cast(&self, origin: [f64; 2], angle: f64, max_range: f64) -> f64;
}

/// A world of line segments `[x0, y0, x1, y1]` and circles `[cx, cy, r]`.
#[derive(Clone, Debug, Default)]
pub struct World {
    segments: Vec<[f64; 4]>,
    circles: Vec<[f64; 3]>,
}

impl World {
    pub fn new(segments: Vec<[f64; 4]>, circles: Vec<[f64; 3]>) -> Result<World> {
        if segments
            .iter()
            .flatten()
            .chain(circles.iter().flatten())
            .any(|v| !v.is_finite())
        {
            return Err(Error::NonFinite {
                what: "world geometry",
            });
        }
        for c in &circles {
            positive("circle radius", c[2])?;
        }
        Ok(World { segments, circles })
    }

    pub fn segments(&self) -> &[[f64; 4]] {
        &self.segments
    }

    pub fn circles(&self) -> &[[f64; 3]] {
        &self.circles
    }

    /// Axis-aligned bounds `[xmin, ymin, xmax, ymax]` of all geometry.
    pub fn bounds(&self) -> Option<[f64; 4]> {
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut grow = |x: f64, y: f64| {
            b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
        };
        for s in &self.segments {
            grow(s[0], s[1]);
            grow(s[2], s[3]);
        }
        for c in &self.circles {
            grow(c[0] - c[2], c[1] - c[2]);
            grow(c[0] + c[2], c[1] + c[2]);
        }
        b[0].is_finite().then_some(b)
    }

    /// Rasterizes the world into cells of `1 / resolution` metres: every cell a
    /// segment passes through is occupied; circles are drawn as polygons whose
    /// chords stay within a quarter cell of the circle.
    pub fn rasterize(&self, resolution: f64) -> Result<RasterWorld> {
        let resolution = positive("resolution", resolution)?;
        let b = self.bounds().ok_or(Error::EmptyScan { what: "world" })?;
        // Cell edges sit on multiples of 1 / resolution, with two free cells of margin.
        let margin = 2.0 / resolution;
        let origin = [
            ((b[0] - margin) * resolution).floor() / resolution,
            ((b[1] - margin) * resolution).floor() / resolution,
        ];
        let width = ((b[2] + margin - origin[0]) * resolution).ceil() as usize + 1;
        let height = ((b[3] + margin - origin[1]) * resolution).ceil() as usize + 1;
        if (width as u128) * (height as u128) > 4_000_000_000 {
            return Err(Error::TooLarge {
                what: format!("a {width} x {height} raster of the world at {resolution} cells/m"),
            });
        }
        let words = width.div_ceil(64);
        let block_width = width.div_ceil(BLOCK);
        let blocks = vec![false; block_width * height.div_ceil(BLOCK)];
        let mut grid = RasterWorld {
            origin,
            resolution,
            width,
            height,
            words,
            bits: vec![0; words * height],
            blocks,
            block_width,
        };
        let mut edges: Vec<[f64; 4]> = self.segments.clone();
        for c in &self.circles {
            let n =
                ((std::f64::consts::PI * (2.0 * c[2] * resolution).sqrt()).ceil() as usize).max(16);
            let at = |k: usize| {
                let a = 2.0 * std::f64::consts::PI * (k % n) as f64 / n as f64;
                [c[0] + c[2] * a.cos(), c[1] + c[2] * a.sin()]
            };
            edges.extend((0..n).map(|k| {
                let (p, q) = (at(k), at(k + 1));
                [p[0], p[1], q[0], q[1]]
            }));
        }
        for e in &edges {
            let a = grid.to_grid([e[0], e[1]]);
            let q = grid.to_grid([e[2], e[3]]);
            let len = ((q[0] - a[0]).powi(2) + (q[1] - a[1]).powi(2)).sqrt();
            let (w, h) = (grid.width as i64, grid.height as i64);
            let mut cells = Vec::new();
            traverse(a, q, len, |cx, cy, _| {
                if cx >= 0 && cy >= 0 && cx < w && cy < h {
                    cells.push((cx as usize, cy as usize));
                }
                false
            });
            for (cx, cy) in cells {
                grid.set(cx, cy);
            }
        }
        Ok(grid)
    }
}

fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

impl RayCaster for World {
    fn cast(&self, o: [f64; 2], angle: f64, max_range: f64) -> f64 {
        let d = [angle.cos(), angle.sin()];
        let mut best = f64::INFINITY;
        for s in &self.segments {
            let e = [s[2] - s[0], s[3] - s[1]];
            let denom = cross(d, e);
            if denom.abs() < 1e-15 {
                continue; // parallel: a beam along a wall does not hit it
            }
            let ao = [s[0] - o[0], s[1] - o[1]];
            let t = cross(ao, e) / denom;
            let u = cross(ao, d) / denom;
            if t >= 0.0 && (0.0..=1.0).contains(&u) && t < best {
                best = t;
            }
        }
        for c in &self.circles {
            let f = [o[0] - c[0], o[1] - c[1]];
            let b = f[0] * d[0] + f[1] * d[1];
            let cc = f[0] * f[0] + f[1] * f[1] - c[2] * c[2];
            let disc = b * b - cc;
            if disc < 0.0 {
                continue;
            }
            let root = disc.sqrt();
            let t = if -b - root >= 0.0 {
                -b - root
            } else {
                -b + root
            };
            if t >= 0.0 && t < best {
                best = t;
            }
        }
        if best <= max_range {
            best
        } else {
            f64::INFINITY
        }
    }
}

/// The world as an occupancy bit grid: cell `(i, j)` covers
/// `[ox + i/res, ox + (i+1)/res) x [oy + j/res, oy + (j+1)/res)`.
#[derive(Clone, Debug)]
pub struct RasterWorld {
    origin: [f64; 2],
    resolution: f64,
    width: usize,
    height: usize,
    words: usize,
    bits: Vec<u64>,
    /// Which BLOCK x BLOCK blocks hold an occupied cell: beams skip empty blocks whole.
    blocks: Vec<bool>,
    block_width: usize,
}

/// Side of the coarse blocks of a [`RasterWorld`], in cells.
const BLOCK: usize = 16;

impl RasterWorld {
    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    pub fn origin(&self) -> [f64; 2] {
        self.origin
    }

    fn to_grid(&self, p: [f64; 2]) -> [f64; 2] {
        [
            (p[0] - self.origin[0]) * self.resolution,
            (p[1] - self.origin[1]) * self.resolution,
        ]
    }

    fn set(&mut self, x: usize, y: usize) {
        self.bits[y * self.words + x / 64] |= 1 << (x % 64);
        self.blocks[(y / BLOCK) * self.block_width + x / BLOCK] = true;
    }

    fn block_occupied(&self, bx: i64, by: i64) -> bool {
        bx >= 0
            && by >= 0
            && (bx as usize) < self.block_width
            && (by as usize) * self.block_width < self.blocks.len()
            && self.blocks[by as usize * self.block_width + bx as usize]
    }

    /// The plain cell-by-cell traversal: the reference the blocked one must equal.
    #[cfg(test)]
    fn cast_plain(&self, start: [f64; 2], end: [f64; 2], reach: f64) -> f64 {
        let mut hit = f64::INFINITY;
        traverse(start, end, reach, |cx, cy, t| {
            if self.occupied(cx, cy) {
                hit = t;
                true
            } else {
                false
            }
        });
        hit
    }

    /// Cells of block `(bx, by)` met by the beam between distances `t0` and `t1`.
    fn cast_in_block(
        &self,
        start: [f64; 2],
        d: [f64; 2],
        t0: f64,
        t1: f64,
        (bx, by): (i64, i64),
    ) -> f64 {
        let b = BLOCK as i64;
        let a = [start[0] + d[0] * t0, start[1] + d[1] * t0];
        let e = [start[0] + d[0] * t1, start[1] + d[1] * t1];
        let mut hit = f64::INFINITY;
        traverse(a, e, t1 - t0, |cx, cy, t| {
            if cx.div_euclid(b) == bx && cy.div_euclid(b) == by && self.occupied(cx, cy) {
                hit = t0 + t;
                true
            } else {
                false
            }
        });
        hit
    }

    /// Is cell `(x, y)` occupied? Cells outside the grid are free.
    pub fn occupied(&self, x: i64, y: i64) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < self.width
            && (y as usize) < self.height
            && self.bits[y as usize * self.words + x as usize / 64] >> (x as usize % 64) & 1 == 1
    }

    pub fn count_occupied(&self) -> usize {
        self.bits.iter().map(|w| w.count_ones() as usize).sum()
    }
}

impl RayCaster for RasterWorld {
    /// Exact on the grid: the distance to where the beam enters the first occupied cell
    /// (0 if it starts inside one).
    ///
    /// The beam walks the coarse blocks and only descends, cell by cell, into blocks
    /// that hold an occupied cell.
    fn cast(&self, o: [f64; 2], angle: f64, max_range: f64) -> f64 {
        let start = self.to_grid(o);
        let reach = max_range * self.resolution;
        let d = [angle.cos(), angle.sin()];
        let bs = BLOCK as f64;
        let (cs, ce) = (
            [start[0] / bs, start[1] / bs],
            [
                (start[0] + reach * d[0]) / bs,
                (start[1] + reach * d[1]) / bs,
            ],
        );
        let mut hit = f64::INFINITY;
        let mut pending: Option<(i64, i64, f64)> = None; // an occupied block and where the beam entered it
        traverse(cs, ce, reach / bs, |bx, by, t| {
            if let Some((px, py, t0)) = pending.take() {
                hit = self.cast_in_block(start, d, t0, t * bs, (px, py));
                if hit.is_finite() {
                    return true;
                }
            }
            if self.block_occupied(bx, by) {
                pending = Some((bx, by, t * bs));
            }
            false
        });
        if let (false, Some((px, py, t0))) = (hit.is_finite(), pending) {
            hit = self.cast_in_block(start, d, t0, reach, (px, py));
        }
        if hit.is_finite() && hit <= reach {
            hit / self.resolution
        } else {
            f64::INFINITY
        }
    }
}

/// Amanatides & Woo (1987) traversal of the unit cells met by the segment
/// `a -> b` (grid units; `len` = |b - a|), in order. Calls `visit(cx, cy, t)`
/// with `t` the distance from `a` at which the segment enters the cell;
/// stops early when `visit` returns true.
fn traverse(a: [f64; 2], b: [f64; 2], len: f64, mut visit: impl FnMut(i64, i64, f64) -> bool) {
    let (mut cx, mut cy) = (a[0].floor() as i64, a[1].floor() as i64);
    let (ex, ey) = (b[0].floor() as i64, b[1].floor() as i64);
    if visit(cx, cy, 0.0) {
        return;
    }
    if len <= 0.0 {
        return;
    }
    let d = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
    let step = |dv: f64| if dv > 0.0 { 1 } else { -1 };
    let (sx, sy) = (step(d[0]), step(d[1]));
    let first = |p: f64, c: i64, dv: f64| {
        if dv > 0.0 {
            ((c + 1) as f64 - p) / dv
        } else if dv < 0.0 {
            (c as f64 - p) / dv
        } else {
            f64::INFINITY
        }
    };
    let mut tx = first(a[0], cx, d[0]);
    let mut ty = first(a[1], cy, d[1]);
    let dtx = if d[0] != 0.0 {
        1.0 / d[0].abs()
    } else {
        f64::INFINITY
    };
    let dty = if d[1] != 0.0 {
        1.0 / d[1].abs()
    } else {
        f64::INFINITY
    };
    let max_steps = (ex - cx).unsigned_abs() + (ey - cy).unsigned_abs();
    for _ in 0..max_steps {
        let t = if tx < ty {
            cx += sx;
            let t = tx;
            tx += dtx;
            t
        } else {
            cy += sy;
            let t = ty;
            ty += dty;
            t
        };
        if t > len || visit(cx, cy, t) {
            return;
        }
    }
}

/// The returns of `beams` beams spread evenly over 360 degrees (the first at -pi) from
/// `pose`, as points in the sensor frame; a beam with no surface within `max_range`
/// gives no point. The scenes of the matcher tests and benches are scanned with it.
pub fn scan_points<C: RayCaster>(
    caster: &C,
    pose: &Pose2,
    beams: usize,
    max_range: f64,
) -> Vec<[f64; 2]> {
    (0..beams)
        .filter_map(|i| {
            let a = -std::f64::consts::PI + 2.0 * std::f64::consts::PI * i as f64 / beams as f64;
            let r = caster.cast([pose.x, pose.y], pose.theta + a, max_range);
            r.is_finite().then(|| [r * a.cos(), r * a.sin()])
        })
        .collect()
}

/// Casts `angles` (radians, in the sensor frame) from every pose; returns the
/// ranges row-major, one row of `angles.len()` per pose. Parallel over poses,
/// and deterministic.
pub fn scan_many<C: RayCaster>(
    caster: &C,
    poses: &[Pose2],
    angles: &[f64],
    max_range: f64,
) -> Result<Vec<f64>> {
    let max_range = non_negative("max_range", max_range)?;
    if poses.iter().any(|p| !p.is_finite()) {
        return Err(Error::NonFinite { what: "poses" });
    }
    finite_points(
        "beam angles",
        &angles.iter().map(|&a| [a, 0.0]).collect::<Vec<_>>(),
    )?;
    let mut out = vec![0.0; poses.len() * angles.len()];
    if angles.is_empty() {
        return Ok(out);
    }
    out.par_chunks_mut(angles.len())
        .zip(poses.par_iter())
        .try_for_each(|(row, pose)| {
            crate::interrupt::check()?;
            for (r, a) in row.iter_mut().zip(angles) {
                *r = caster.cast([pose.x, pose.y], pose.theta + a, max_range);
            }
            Ok::<(), Error>(())
        })?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn square_room() -> World {
        // 4 m x 2 m room from (0,0) to (4,2), one pillar of radius 0.5 at (3, 1).
        let s = vec![
            [0.0, 0.0, 4.0, 0.0],
            [4.0, 0.0, 4.0, 2.0],
            [4.0, 2.0, 0.0, 2.0],
            [0.0, 2.0, 0.0, 0.0],
        ];
        World::new(s, vec![[3.0, 1.0, 0.5]]).unwrap()
    }

    #[test]
    fn exact_hits_walls_and_circle() {
        let w = square_room();
        let o = [1.0, 1.0];
        assert!((w.cast(o, 0.0, 10.0) - 1.5).abs() < 1e-12); // pillar front at x = 2.5
        assert!((w.cast(o, FRAC_PI_2, 10.0) - 1.0).abs() < 1e-12);
        assert!((w.cast(o, PI, 10.0) - 1.0).abs() < 1e-12);
        assert!((w.cast(o, -FRAC_PI_2, 10.0) - 1.0).abs() < 1e-12);
        // 45 degrees up-left from (1,1) hits the corner region: wall y = 2 at x = 0.
        let r = w.cast(o, 3.0 * PI / 4.0, 10.0);
        assert!((r - 2f64.sqrt()).abs() < 1e-12);
        // Out of range means no return.
        assert_eq!(w.cast(o, FRAC_PI_2, 0.5), f64::INFINITY);
    }

    #[test]
    fn exact_inside_circle_hits_its_far_side() {
        let w = World::new(vec![], vec![[0.0, 0.0, 2.0]]).unwrap();
        assert!((w.cast([0.5, 0.0], 0.0, 10.0) - 1.5).abs() < 1e-12);
        assert_eq!(w.cast([3.0, 0.0], 0.0, 10.0), f64::INFINITY);
    }

    #[test]
    fn raster_ranges_are_exact_on_the_grid() {
        // A single vertical wall at x = 1.05: its cells span [1.0, 1.1) at 10 cells/m.
        let w = World::new(vec![[1.05, -3.0, 1.05, 3.0]], vec![]).unwrap();
        let g = w.rasterize(10.0).unwrap();
        // Beam straight ahead from x = 0.05: enters the wall's column at x = 1.0.
        let r = g.cast([0.05, 0.03], 0.0, 5.0);
        assert!((r - 0.95).abs() < 1e-9, "{r}");
        // At 60 degrees the beam crosses x = 1.0 after 0.95 / cos(60).
        let r = g.cast([0.05, 0.03], PI / 3.0, 5.0);
        assert!((r - 1.9).abs() < 1e-9, "{r}");
        // Backwards there is nothing.
        assert_eq!(g.cast([0.05, 0.03], PI, 5.0), f64::INFINITY);
    }

    #[test]
    fn raster_agrees_with_exact_within_a_cell_and_never_leaks() {
        // A diagonal wall and a circle: every beam that hits in the exact world hits the
        // raster no later than the exact range (no leaks between cells), at a point
        // within one cell diagonal of the true surface.
        let w = World::new(vec![[0.0, 0.0, 3.0, 2.9]], vec![[0.5, 2.0, 0.4]]).unwrap();
        let res = 20.0;
        let g = w.rasterize(res).unwrap();
        let mut hits = 0;
        for k in 0..2000 {
            let a = 2.0 * PI * k as f64 / 2000.0;
            let exact = w.cast([2.0, 0.5], a, 10.0);
            let raster = g.cast([2.0, 0.5], a, 10.0);
            if exact.is_finite() {
                hits += 1;
                assert!(raster.is_finite(), "beam {a} leaked through the raster");
                assert!(raster <= exact + 1e-9, "beam {a}: {raster} vs {exact}");
                let p = [2.0 + raster * a.cos(), 0.5 + raster * a.sin()];
                let t = ((p[0] * 3.0 + p[1] * 2.9) / (3.0f64 * 3.0 + 2.9 * 2.9)).clamp(0.0, 1.0);
                let to_wall = ((p[0] - 3.0 * t).powi(2) + (p[1] - 2.9 * t).powi(2)).sqrt();
                let to_circle = (((p[0] - 0.5).powi(2) + (p[1] - 2.0).powi(2)).sqrt() - 0.4).abs();
                assert!(
                    to_wall.min(to_circle) <= 2f64.sqrt() / res + 1e-9,
                    "beam {a}: hit {p:?} off the surface"
                );
            }
        }
        assert!(hits > 500);
    }

    #[test]
    fn blocked_raster_cast_equals_the_plain_traversal() {
        let w = World::new(
            vec![
                [0.0, 0.0, 3.0, 2.9],
                [-1.0, 4.0, 5.0, 4.0],
                [4.2, -1.0, 4.2, 4.5],
            ],
            vec![[0.5, 2.0, 0.4], [2.5, 3.2, 0.05]],
        )
        .unwrap();
        for res in [7.0, 20.0, 113.0] {
            let g = w.rasterize(res).unwrap();
            for (k, o) in [[2.0, 0.5], [1.0, 3.0], [-0.5, -0.5], [3.9, 3.9]]
                .iter()
                .enumerate()
            {
                for i in 0..720 {
                    let a = 2.0 * PI * i as f64 / 720.0 + 0.001 * k as f64;
                    let blocked = g.cast(*o, a, 6.0);
                    let start = g.to_grid(*o);
                    let reach = 6.0 * res;
                    let plain = g.cast_plain(
                        start,
                        [start[0] + reach * a.cos(), start[1] + reach * a.sin()],
                        reach,
                    );
                    let plain = if plain <= reach {
                        plain / res
                    } else {
                        f64::INFINITY
                    };
                    assert!(
                        blocked == plain || (blocked - plain).abs() < 1e-9,
                        "res {res} origin {o:?} angle {a}: blocked {blocked} vs plain {plain}"
                    );
                }
            }
        }
    }

    #[test]
    fn scan_many_is_row_major() {
        let w = square_room();
        let poses = [Pose2::new(1.0, 1.0, 0.0), Pose2::new(1.0, 1.0, FRAC_PI_2)];
        let r = scan_many(&w, &poses, &[0.0, FRAC_PI_2], 10.0).unwrap();
        assert_eq!(r.len(), 4);
        assert!((r[0] - 1.5).abs() < 1e-12 && (r[1] - 1.0).abs() < 1e-12);
        assert!((r[2] - 1.0).abs() < 1e-12 && (r[3] - 1.0).abs() < 1e-12);
        assert!(scan_many(&w, &[Pose2::new(f64::NAN, 0.0, 0.0)], &[0.0], 1.0).is_err());
    }
}
