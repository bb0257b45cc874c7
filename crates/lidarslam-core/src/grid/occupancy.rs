//! Occupancy grid mapping with log-odds and ray casting (Moravec & Elfes 1985;
//! Thrun, Burgard & Fox, "Probabilistic Robotics", ch. 9).
//!
//! For each scan, every cell on a beam between the sensor and the return is observed
//! free once, and the return's cell is observed occupied; cells hit by this scan are
//! never also made free by it (hits win). Log-odds are clamped so the map stays
//! responsive. Beams are traced with Bresenham's line between cell centres.
//!
//! A grid may hold only a band of rows of its geometry ([`OccupancyGrid::band`]): beams
//! are traced over the whole geometry, exactly as for the full grid, and only the cells
//! in the band are kept. Every cell sees the same updates in the same order, so a band
//! equals the same rows of the full grid. [`map_pixels`] builds a large map band by
//! band, with memory for one band and one byte per cell of the result.

use crate::error::{finite_points, Error, Result};
use crate::geometry::Pose2;
use crate::grid::GridGeometry;

/// Log-odds occupancy grid (of all rows of its geometry, or of a band of them).
#[derive(Clone, Debug)]
pub struct OccupancyGrid {
    geometry: GridGeometry,
    /// The rows held: `row0 .. row0 + rows` of the geometry.
    row0: usize,
    rows: usize,
    log_odds: Vec<f32>,
    observed: Vec<bool>,
    /// Per-cell mark of the last scan that touched it (each cell updated once per scan).
    stamp: Vec<u32>,
    scans: u32,
    hit: f32,
    miss: f32,
    clamp: f32,
}

/// Log-odds of a probability.
fn logit(p: f64) -> f32 {
    (p / (1.0 - p)).ln() as f32
}

impl OccupancyGrid {
    /// `p_hit` and `p_miss` are the probabilities an observation of occupied / free
    /// stands for (e.g. 0.7 and 0.4); `p_clamp` bounds the cell probability (e.g. 0.98).
    pub fn new(
        geometry: GridGeometry,
        p_hit: f64,
        p_miss: f64,
        p_clamp: f64,
    ) -> Result<OccupancyGrid> {
        OccupancyGrid::band(geometry, 0, geometry.height, p_hit, p_miss, p_clamp)
    }

    /// A grid holding rows `row0 .. row0 + rows` of `geometry` only (module docs): the
    /// same values there as [`OccupancyGrid::new`]'s after the same inserts.
    pub fn band(
        geometry: GridGeometry,
        row0: usize,
        rows: usize,
        p_hit: f64,
        p_miss: f64,
        p_clamp: f64,
    ) -> Result<OccupancyGrid> {
        let prob = |name, p: f64, lo: f64| {
            if p.is_finite() && p > lo && p < 1.0 {
                Ok(p)
            } else {
                Err(Error::InvalidParameter {
                    name,
                    reason: format!("must be in ({lo}, 1), got {p}"),
                })
            }
        };
        let (p_hit, p_miss, p_clamp) = (
            prob("p_hit", p_hit, 0.5)?,
            prob("p_miss", p_miss, 0.0)?,
            prob("p_clamp", p_clamp, 0.5)?,
        );
        if p_miss >= 0.5 {
            return Err(Error::InvalidParameter {
                name: "p_miss",
                reason: format!("must be below 0.5, got {p_miss}"),
            });
        }
        if rows == 0
            || row0
                .checked_add(rows)
                .is_none_or(|end| end > geometry.height)
        {
            return Err(Error::InvalidParameter {
                name: "rows",
                reason: format!(
                    "band {row0} + {rows} must be non-empty and within the {} rows",
                    geometry.height
                ),
            });
        }
        let n = geometry.width * rows;
        Ok(OccupancyGrid {
            geometry,
            row0,
            rows,
            log_odds: vec![0.0; n],
            observed: vec![false; n],
            stamp: vec![0; n],
            scans: 0,
            hit: logit(p_hit),
            miss: logit(p_miss),
            clamp: logit(p_clamp),
        })
    }

    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// Inserts one scan: `points` are returns in the sensor frame, `pose` the sensor's pose.
    pub fn insert(&mut self, pose: &Pose2, points: &[[f64; 2]]) -> Result<()> {
        if !pose.is_finite() {
            return Err(Error::NonFinite { what: "scan pose" });
        }
        finite_points("scan points", points)?;
        self.scans = self.scans.wrapping_add(1);
        if self.scans == 0 {
            self.stamp.iter_mut().for_each(|s| *s = 0);
            self.scans = 1;
        }
        let g = self.geometry;
        let origin = g.cell_of([pose.x, pose.y]);
        let ends: Vec<(i64, i64)> = pose
            .transform_points(points)
            .into_iter()
            .map(|p| g.cell_of(p))
            .collect();
        // The band's rows, and the index of cell `c` in it (`None` outside).
        let (lo, hi) = (self.row0 as i64, (self.row0 + self.rows) as i64);
        let slot = |c: (i64, i64)| {
            (g.contains(c) && c.1 >= lo && c.1 < hi)
                .then(|| (c.1 - lo) as usize * g.width + c.0 as usize)
        };
        // Hits first, so that the rays of this scan never clear a cell it saw occupied.
        let hit_mark = self.scans;
        for &c in &ends {
            if let Some(i) = slot(c) {
                if self.stamp[i] != hit_mark {
                    self.stamp[i] = hit_mark;
                    self.log_odds[i] = (self.log_odds[i] + self.hit).min(self.clamp);
                    self.observed[i] = true;
                }
            }
        }
        for &end in &ends {
            // Rows are monotone along a beam: skip beams that miss the band, and stop
            // tracing once a beam has left it.
            if origin.1.max(end.1) < lo || origin.1.min(end.1) >= hi {
                continue;
            }
            let up = end.1 > origin.1;
            bresenham(origin, end, |c| {
                if (up && c.1 >= hi) || (!up && c.1 < lo) {
                    return false;
                }
                if c == end {
                    return true;
                }
                if let Some(i) = slot(c) {
                    if self.stamp[i] != hit_mark {
                        self.stamp[i] = hit_mark;
                        self.log_odds[i] = (self.log_odds[i] + self.miss).max(-self.clamp);
                        self.observed[i] = true;
                    }
                }
                true
            });
        }
        Ok(())
    }

    /// The rows held: `(first row, number of rows)` of the geometry.
    pub fn rows(&self) -> (usize, usize) {
        (self.row0, self.rows)
    }

    /// Occupancy probabilities of the rows held, row-major from the lowest row; NaN where
    /// never observed.
    pub fn probabilities(&self) -> Vec<f32> {
        self.log_odds
            .iter()
            .zip(&self.observed)
            .map(|(&l, &o)| if o { probability(l) } else { f32::NAN })
            .collect()
    }

    /// The rows held as map_server grey values (row-major from the lowest row), the
    /// rule of `lidarslam.io.mapfile.probabilities_to_pixels` applied to
    /// [`OccupancyGrid::probabilities`]: `round(255 (1 - p))` in f64, ties to even (numpy's
    /// `rint`), for observed cells, a 205 among them written as 204; [`UNKNOWN_PIXEL`]
    /// (205) for the others.
    pub fn pixels(&self) -> Vec<u8> {
        self.log_odds
            .iter()
            .zip(&self.observed)
            .map(|(&l, &o)| {
                if o {
                    pixel(probability(l))
                } else {
                    UNKNOWN_PIXEL
                }
            })
            .collect()
    }
}

/// The grey value map_server reads as unknown.
pub const UNKNOWN_PIXEL: u8 = 205;

/// The probability of log-odds `l`.
#[inline]
fn probability(l: f32) -> f32 {
    1.0 - 1.0 / (1.0 + l.exp())
}

/// The grey value of an observed cell of probability `p` (see [`OccupancyGrid::pixels`]).
#[inline]
fn pixel(p: f32) -> u8 {
    let v = (255.0 * (1.0 - p as f64)).round_ties_even() as u8;
    if v == UNKNOWN_PIXEL {
        UNKNOWN_PIXEL - 1
    } else {
        v
    }
}

/// Cells per band of [`map_pixels`] (9 bytes of state each: about 36 MB).
const BAND_CELLS: usize = 1 << 22;

/// The geometry of a map of scans `points[k]` (sensor frame) taken at `poses[k]`: the grid
/// [`GridGeometry::covering`] every pose and return, `margin` metres around them.
pub fn map_geometry(
    poses: &[Pose2],
    points: &[&[[f64; 2]]],
    resolution: f64,
    margin: f64,
) -> Result<GridGeometry> {
    if poses.len() != points.len() {
        return Err(Error::InvalidParameter {
            name: "points",
            reason: format!("{} scans for {} poses", points.len(), poses.len()),
        });
    }
    let world = poses.iter().zip(points).flat_map(|(pose, scan)| {
        std::iter::once([pose.x, pose.y]).chain(pose.transform_points(scan))
    });
    GridGeometry::covering(world, resolution, margin)
}

/// The occupancy map of scans `points[k]` (sensor frame) taken at `poses[k]`, as
/// [`OccupancyGrid::pixels`] of the grid of [`map_geometry`] over all poses and
/// returns (`resolution` cells per metre, `margin` metres), with that geometry. Built band
/// by band (module docs): the same pixels as one full grid, with memory for a band of
/// about [`BAND_CELLS`] cells and one byte per cell of the map.
pub fn map_pixels(
    poses: &[Pose2],
    points: &[&[[f64; 2]]],
    resolution: f64,
    margin: f64,
    p_hit: f64,
    p_miss: f64,
    p_clamp: f64,
) -> Result<(Vec<u8>, GridGeometry)> {
    let geometry = map_geometry(poses, points, resolution, margin)?;
    // Each scan's rows (sensor and returns), to skip the scans that miss a band.
    let spans: Vec<(i64, i64)> = poses
        .iter()
        .zip(points)
        .map(|(pose, scan)| {
            let rows = std::iter::once(geometry.cell_of([pose.x, pose.y]).1).chain(
                pose.transform_points(scan)
                    .into_iter()
                    .map(|p| geometry.cell_of(p).1),
            );
            rows.fold((i64::MAX, i64::MIN), |(lo, hi), r| (lo.min(r), hi.max(r)))
        })
        .collect();
    let (w, h) = (geometry.width, geometry.height);
    let band_rows = (BAND_CELLS / w).clamp(1, h);
    let mut pixels = Vec::with_capacity(w * h);
    for row0 in (0..h).step_by(band_rows) {
        let rows = band_rows.min(h - row0);
        let mut band = OccupancyGrid::band(geometry, row0, rows, p_hit, p_miss, p_clamp)?;
        for ((pose, scan), &(lo, hi)) in poses.iter().zip(points).zip(&spans) {
            // A stop request is honoured between scans (each band traces every scan).
            crate::interrupt::check()?;
            if hi >= row0 as i64 && lo < (row0 + rows) as i64 {
                band.insert(pose, scan)?;
            }
        }
        pixels.extend(band.pixels());
    }
    Ok((pixels, geometry))
}

/// Bresenham's line from cell `a` to cell `b`, both included, until `visit` returns false.
fn bresenham(a: (i64, i64), b: (i64, i64), mut visit: impl FnMut((i64, i64)) -> bool) {
    let (dx, dy) = ((b.0 - a.0).abs(), -(b.1 - a.1).abs());
    let (sx, sy) = (
        if a.0 < b.0 { 1 } else { -1 },
        if a.1 < b.1 { 1 } else { -1 },
    );
    let (mut x, mut y, mut err) = (a.0, a.1, dx + dy);
    loop {
        if !visit((x, y)) || (x, y) == b {
            return;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bresenham_hits_both_ends() {
        let mut v = Vec::new();
        bresenham((0, 0), (3, 1), |c| {
            v.push(c);
            true
        });
        assert_eq!(v, vec![(0, 0), (1, 0), (2, 1), (3, 1)]);
        v.clear();
        bresenham((2, 2), (2, 2), |c| {
            v.push(c);
            true
        });
        assert_eq!(v, vec![(2, 2)]);
        v.clear();
        bresenham((0, 0), (3, 1), |c| {
            v.push(c);
            c.0 < 1
        });
        assert_eq!(v, vec![(0, 0), (1, 0)]);
    }

    /// Scans from random poses in a 6 m x 4 m box, some returns far outside it.
    fn random_scans(n: usize, seed: u64) -> (Vec<Pose2>, Vec<Vec<[f64; 2]>>) {
        let mut rng = crate::testing::Rng(seed);
        let poses: Vec<Pose2> = (0..n)
            .map(|_| Pose2::new(6.0 * rng.next(), 4.0 * rng.next(), 7.0 * rng.next()))
            .collect();
        let scans = (0..n)
            .map(|_| {
                (0..40)
                    .map(|_| {
                        [
                            8.0 * rng.next() - 4.0,
                            if rng.next() < 0.1 {
                                20.0
                            } else {
                                3.0 * rng.next()
                            },
                        ]
                    })
                    .collect()
            })
            .collect();
        (poses, scans)
    }

    #[test]
    fn bands_equal_the_full_grid() {
        let (poses, scans) = random_scans(30, 5);
        let world = poses
            .iter()
            .zip(&scans)
            .flat_map(|(p, s)| p.transform_points(s));
        let g = GridGeometry::covering(world, 10.0, 0.3).unwrap();
        let mut full = OccupancyGrid::new(g, 0.7, 0.4, 0.9).unwrap();
        for (p, s) in poses.iter().zip(&scans) {
            full.insert(p, s).unwrap();
        }
        let (probs, pixels) = (full.probabilities(), full.pixels());
        for rows in [1, 7, g.height / 2, g.height] {
            for row0 in (0..g.height).step_by(rows) {
                let rows = rows.min(g.height - row0);
                let mut band = OccupancyGrid::band(g, row0, rows, 0.7, 0.4, 0.9).unwrap();
                for (p, s) in poses.iter().zip(&scans) {
                    band.insert(p, s).unwrap();
                }
                let cells = row0 * g.width..(row0 + rows) * g.width;
                let same = |a: &f32, b: &f32| a.to_bits() == b.to_bits();
                assert!(
                    band.probabilities()
                        .iter()
                        .zip(&probs[cells.clone()])
                        .all(|(a, b)| same(a, b)),
                    "rows {row0} + {rows}"
                );
                assert_eq!(band.pixels(), &pixels[cells]);
            }
        }
        assert!(OccupancyGrid::band(g, g.height - 1, 2, 0.7, 0.4, 0.9).is_err());
        assert!(OccupancyGrid::band(g, 0, 0, 0.7, 0.4, 0.9).is_err());
    }

    #[test]
    fn map_pixels_equal_the_full_grid() {
        let (poses, scans) = random_scans(200, 9);
        // 100 cells/m, 1.2 m margin: about 1600 x 2900 cells, three bands.
        let refs: Vec<&[[f64; 2]]> = scans.iter().map(|s| s.as_slice()).collect();
        let (pixels, g) = map_pixels(&poses, &refs, 100.0, 1.2, 0.7, 0.4, 0.98).unwrap();
        assert!(g.width * g.height > 2 * BAND_CELLS, "{g:?}");
        let mut full = OccupancyGrid::new(g, 0.7, 0.4, 0.98).unwrap();
        for (p, s) in poses.iter().zip(&scans) {
            full.insert(p, s).unwrap();
        }
        assert!(pixels == full.pixels());
        assert!(
            pixels.contains(&UNKNOWN_PIXEL)
                && pixels.iter().any(|&v| v < 50)
                && pixels.iter().any(|&v| v > 205)
        );
        assert!(map_pixels(&poses[1..], &refs, 100.0, 1.2, 0.7, 0.4, 0.98).is_err());
        let bad: Vec<&[[f64; 2]]> = vec![&[[f64::NAN, 0.0]]];
        assert!(map_pixels(&poses[..1], &bad, 10.0, 1.0, 0.7, 0.4, 0.98).is_err());
    }

    #[test]
    fn pixels_follow_the_map_server_rule() {
        assert_eq!(pixel(0.0), 255);
        assert_eq!(pixel(1.0), 0);
        assert_eq!(pixel(0.5), 128); // 127.5: ties to even
        assert_eq!(pixel(1.0 - 205.0 / 255.0), 204);
        assert_eq!(pixel(1.0 - 206.0 / 255.0), 206);
    }

    #[test]
    fn a_wall_seen_twice_is_occupied_and_the_way_free() {
        let g = GridGeometry::new([0.0, 0.0], 10.0, 30, 10).unwrap();
        let mut m = OccupancyGrid::new(g, 0.7, 0.4, 0.98).unwrap();
        let pose = Pose2::new(0.05, 0.55, 0.0);
        m.insert(&pose, &[[2.0, 0.0]]).unwrap();
        m.insert(&pose, &[[2.0, 0.0]]).unwrap();
        let p = m.probabilities();
        let at = |x: usize, y: usize| p[y * 30 + x];
        let l = 2.0 * (0.7f64 / 0.3).ln();
        assert!((at(20, 5) as f64 - (1.0 - 1.0 / (1.0 + l.exp()))).abs() < 1e-6);
        let l = 2.0 * (0.4f64 / 0.6).ln();
        assert!((at(10, 5) as f64 - (1.0 - 1.0 / (1.0 + l.exp()))).abs() < 1e-6);
        assert!(at(0, 0).is_nan());
        assert!(at(25, 5).is_nan());
    }

    #[test]
    fn rejects_bad_parameters_and_points() {
        let g = GridGeometry::new([0.0, 0.0], 10.0, 3, 3).unwrap();
        assert!(OccupancyGrid::new(g, 0.4, 0.4, 0.98).is_err());
        assert!(OccupancyGrid::new(g, 0.7, 0.6, 0.98).is_err());
        let mut m = OccupancyGrid::new(g, 0.7, 0.4, 0.98).unwrap();
        assert!(m.insert(&Pose2::IDENTITY, &[[f64::NAN, 0.0]]).is_err());
        assert!(GridGeometry::new([0.0, 0.0], 0.0, 3, 3).is_err());
        assert!(GridGeometry::covering([[0.0, 0.0]], 1e9, 1.0).is_err());
    }
}
