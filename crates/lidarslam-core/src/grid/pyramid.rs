//! The max-pooled multi-resolution pyramid of Hess, Kohler, Rapp & Andor,
//! "Real-Time Loop Closure in 2D LIDAR SLAM", ICRA 2016, Sec. V.B ("precomputed grids").
//!
//! Level `h` has the resolution of the original grid and holds at cell `(x, y)` the
//! maximum of the `2^h x 2^h` block of original cells starting there:
//!
//! `M_h(x, y) = max { M_0(x', y') : x <= x' < x + 2^h, y <= y' < y + 2^h }`
//!
//! so a branch-and-bound node at level `h`, whose leaves are the `2^h x 2^h`
//! translations starting at its own, scores at least as high as any of its leaves.
//! Original cells outside the grid count as `unknown`, so a level covers the cells
//! `x in [-(2^h - 1), width)` (and the same for `y`); beyond that every block lies
//! outside and its max is `unknown`.
//!
//! Steps (O(cells) per level):
//! 1. Level 0 is a copy of the grid.
//! 2. Level `h` from level `h - 1` with `s = 2^(h-1)`: a block of side `2^h` is the
//!    union of two blocks of side `s` on each axis, so
//!    `M_h(x, y) = max(M_{h-1}(x, y), M_{h-1}(x + s, y), M_{h-1}(x, y + s), M_{h-1}(x + s, y + s))`,
//!    done as a row pass then a column pass (two maxima per cell). This is the
//!    doubling form of the paper's sliding-window maximum and gives identical values.
//!
//! Storage: a grid of at most 256 distinct values (a submap grid is one unless its hit
//! kernel is very wide: its cells hold `unknown` or one of the kernel's few weights) keeps its levels as byte
//! codes into the sorted table of those values. The maximum of two codes is the code of
//! the maximum of their values, so the levels are built on the codes, and a lookup gives
//! back the very f32 value (scores are unchanged, bit for bit) from a quarter of the
//! memory. Other grids keep f32 levels.

use crate::error::{Error, Result};
use crate::grid::cells::{CellView, Cells, CodedView};
use crate::grid::probability::ProbabilityGrid;

/// Most levels a pyramid may have (2^11 = 2048-cell blocks at the top).
pub const MAX_LEVELS: usize = 12;
/// Most cells all levels together may hold (1 GiB of f32).
const MAX_TOTAL_CELLS: u64 = 1 << 28;

#[derive(Clone, Debug)]
struct Level<T> {
    data: Vec<T>,
    /// First cell coordinate on both axes: `-(2^h - 1)`.
    start: i64,
    width: usize,
    height: usize,
}

#[derive(Clone, Debug)]
enum Levels {
    Values(Vec<Level<f32>>),
    /// Codes into `MaxPyramid::palette`.
    Codes(Vec<Level<u8>>),
}

/// Precomputed max-pooled grids, level 0 (the grid itself) to `levels() - 1`.
#[derive(Clone, Debug)]
pub struct MaxPyramid {
    levels: Levels,
    unknown: f32,
    /// The values of the codes, ascending (unused entries repeat the largest).
    palette: Box<[f32; 256]>,
    /// The code of `unknown`.
    unknown_code: u8,
}

/// A level of a pyramid: its f32 values, or their codes (module docs).
#[derive(Clone, Copy, Debug)]
pub enum LevelView<'a> {
    Values(CellView<'a>),
    Codes(CodedView<'a>),
}

impl Cells for LevelView<'_> {
    #[inline]
    fn value(&self, x: i64, y: i64) -> f32 {
        match self {
            LevelView::Values(v) => v.value(x, y),
            LevelView::Codes(v) => v.value(x, y),
        }
    }
}

/// The distinct values of `values` and `unknown`, ascending, if there are at most 256
/// (and no NaN or -0.0, whose maxima the codes' order would not reproduce).
fn distinct_values(values: &[f32], unknown: f32) -> Option<Vec<f32>> {
    let usable = |v: f32| !v.is_nan() && v.to_bits() != (-0.0f32).to_bits();
    if !usable(unknown) {
        return None;
    }
    let mut distinct = vec![unknown];
    let mut last = unknown;
    for &v in values {
        if v.to_bits() == last.to_bits() {
            continue;
        }
        last = v;
        if !distinct.iter().any(|d| d.to_bits() == v.to_bits()) {
            if distinct.len() == 256 || !usable(v) {
                return None;
            }
            distinct.push(v);
        }
    }
    distinct.sort_by(f32::total_cmp);
    Some(distinct)
}

/// Levels 1 to `levels - 1` over `base` (`w` x `h`, level 0), by the doubling steps of
/// the module docs; `max` is the maximum of two cell values.
fn build<T: Copy>(
    base: Vec<T>,
    w: usize,
    h: usize,
    levels: usize,
    unknown: T,
    max: fn(T, T) -> T,
) -> Vec<Level<T>> {
    let mut out = vec![Level {
        data: base,
        start: 0,
        width: w,
        height: h,
    }];
    for l in 1..levels {
        let prev = out[l - 1].view(unknown);
        let s = 1i64 << (l - 1);
        let start = -((1i64 << l) - 1);
        let (nw, nh) = (w + (1 << l) - 1, h + (1 << l) - 1);
        // Row pass over the previous level's rows: R(x, y) = max(P(x, y), P(x + s, y)).
        let (ry0, rh) = (prev.y0, prev.height);
        let mut rows = vec![unknown; nw * rh];
        for j in 0..rh {
            let y = ry0 + j as i64;
            let row = &mut rows[j * nw..(j + 1) * nw];
            for (i, v) in row.iter_mut().enumerate() {
                let x = start + i as i64;
                *v = max(prev.get(x, y), prev.get(x + s, y));
            }
        }
        let rview = CellView {
            data: &rows,
            x0: start,
            y0: ry0,
            width: nw,
            height: rh,
            outside: unknown,
        };
        // Column pass: M(x, y) = max(R(x, y), R(x, y + s)).
        let mut data = vec![unknown; nw * nh];
        for j in 0..nh {
            let y = start + j as i64;
            let (a, b) = (rview.row(y), rview.row(y + s));
            let dst = &mut data[j * nw..(j + 1) * nw];
            match (a, b) {
                (Some(a), Some(b)) => dst
                    .iter_mut()
                    .zip(a.iter().zip(b))
                    .for_each(|(d, (p, q))| *d = max(*p, *q)),
                (Some(a), None) | (None, Some(a)) => dst
                    .iter_mut()
                    .zip(a)
                    .for_each(|(d, p)| *d = max(*p, unknown)),
                (None, None) => {}
            }
        }
        out.push(Level {
            data,
            start,
            width: nw,
            height: nh,
        });
    }
    out
}

impl MaxPyramid {
    /// Builds `levels` levels (1 to [`MAX_LEVELS`]) over `grid`.
    pub fn new(grid: &ProbabilityGrid, levels: usize) -> Result<MaxPyramid> {
        if levels == 0 || levels > MAX_LEVELS {
            return Err(Error::InvalidParameter {
                name: "levels",
                reason: format!("must be in 1..={MAX_LEVELS}, got {levels}"),
            });
        }
        let (w, h) = (grid.width(), grid.height());
        let total: u64 = (0..levels)
            .map(|l| ((w + (1 << l) - 1) as u64) * ((h + (1 << l) - 1) as u64))
            .sum();
        if total > MAX_TOTAL_CELLS {
            return Err(Error::TooLarge {
                what: format!("a {levels}-level pyramid over a {w} x {h} grid"),
            });
        }
        let unknown = grid.unknown();
        let mut palette = Box::new([unknown; 256]);
        let mut unknown_code = 0;
        let levels = match distinct_values(grid.values(), unknown) {
            Some(distinct) => {
                palette[..distinct.len()].copy_from_slice(&distinct);
                let top = distinct[distinct.len() - 1];
                palette[distinct.len()..].iter_mut().for_each(|v| *v = top);
                let code = |v: f32| {
                    distinct
                        .binary_search_by(|d| d.total_cmp(&v))
                        .expect("every value has a code") as u8
                };
                unknown_code = code(unknown);
                let mut last = (unknown, unknown_code);
                let codes: Vec<u8> = grid
                    .values()
                    .iter()
                    .map(|&v| {
                        if v.to_bits() != last.0.to_bits() {
                            last = (v, code(v));
                        }
                        last.1
                    })
                    .collect();
                Levels::Codes(build(codes, w, h, levels, unknown_code, std::cmp::max))
            }
            None => Levels::Values(build(
                grid.values().to_vec(),
                w,
                h,
                levels,
                unknown,
                f32::max,
            )),
        };
        Ok(MaxPyramid {
            levels,
            unknown,
            palette,
            unknown_code,
        })
    }

    /// Number of levels.
    pub fn levels(&self) -> usize {
        match &self.levels {
            Levels::Values(l) => l.len(),
            Levels::Codes(l) => l.len(),
        }
    }

    /// Are the levels kept as byte codes (module docs)?
    pub fn is_coded(&self) -> bool {
        matches!(self.levels, Levels::Codes(_))
    }

    /// Bytes the levels take.
    pub fn memory_bytes(&self) -> usize {
        match &self.levels {
            Levels::Values(l) => l.iter().map(|l| l.data.len() * 4).sum(),
            Levels::Codes(l) => {
                l.iter().map(|l| l.data.len()).sum::<usize>() + std::mem::size_of::<[f32; 256]>()
            }
        }
    }

    /// Level `h` as a view (cells outside it are `unknown`), or `None` past the top.
    pub fn level(&self, h: usize) -> Option<LevelView<'_>> {
        match &self.levels {
            Levels::Values(l) => l.get(h).map(|l| LevelView::Values(l.view(self.unknown))),
            Levels::Codes(l) => l.get(h).map(|l| {
                LevelView::Codes(CodedView {
                    codes: l.view(self.unknown_code),
                    palette: &self.palette,
                })
            }),
        }
    }

    /// `M_h(c)`; `unknown` for `h` past the top.
    pub fn value(&self, h: usize, c: (i64, i64)) -> f32 {
        self.level(h)
            .map(|v| v.value(c.0, c.1))
            .unwrap_or(self.unknown)
    }
}

impl<T: Copy> Level<T> {
    fn view(&self, outside: T) -> CellView<'_, T> {
        CellView {
            data: &self.data,
            x0: self.start,
            y0: self.start,
            width: self.width,
            height: self.height,
            outside,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::probability::ProbabilityOptions;
    use crate::grid::GridGeometry;
    use crate::testing::{grid_options, Rng};

    fn brute(grid: &ProbabilityGrid, h: usize, x: i64, y: i64) -> f32 {
        let mut m = f32::NEG_INFINITY;
        for yy in y..y + (1 << h) {
            for xx in x..x + (1 << h) {
                m = m.max(grid.value((xx, yy)));
            }
        }
        m
    }

    #[test]
    fn equals_brute_force_max_on_random_grids() {
        let mut rng = Rng(11);
        for case in 0..25 {
            let (w, h) = (
                1 + (rng.next() * 20.0) as usize,
                1 + (rng.next() * 20.0) as usize,
            );
            let unknown = if case % 2 == 0 { 0.1 } else { 0.5 };
            let values: Vec<f32> = (0..w * h).map(|_| (rng.next() as f32).min(1.0)).collect();
            let opts = grid_options(0.0, unknown);
            let grid = ProbabilityGrid::from_values(
                GridGeometry::new([0.0, 0.0], 1.0, w, h).unwrap(),
                values,
                opts,
            )
            .unwrap();
            let levels = 1 + case % 6;
            let pyr = MaxPyramid::new(&grid, levels).unwrap();
            assert_eq!(pyr.levels(), levels);
            for l in 0..levels {
                let reach = (1i64 << l) + 2;
                for y in -reach..h as i64 + 2 {
                    for x in -reach..w as i64 + 2 {
                        assert_eq!(
                            pyr.value(l, (x, y)),
                            brute(&grid, l, x, y),
                            "case {case} level {l} at ({x}, {y})"
                        );
                    }
                }
            }
        }
    }

    /// Every level, cell by cell, against the brute-force maximum.
    fn assert_brute(grid: &ProbabilityGrid, pyr: &MaxPyramid) {
        let (w, h) = (grid.width() as i64, grid.height() as i64);
        for l in 0..pyr.levels() {
            let reach = (1i64 << l) + 2;
            for y in -reach..h + 2 {
                for x in -reach..w + 2 {
                    assert_eq!(
                        pyr.value(l, (x, y)).to_bits(),
                        brute(grid, l, x, y).to_bits(),
                        "level {l} at ({x}, {y})"
                    );
                }
            }
        }
    }

    #[test]
    fn few_values_are_coded_with_the_same_maxima() {
        let mut rng = Rng(3);
        // A submap-like grid: hits blurred by the kernel (a handful of distinct values).
        let pts: Vec<[f64; 2]> = (0..60)
            .map(|_| [3.0 * rng.next(), 2.0 * rng.next()])
            .collect();
        let grid = ProbabilityGrid::from_points(
            &pts,
            20.0,
            ProbabilityOptions {
                margin: 0.2,
                ..ProbabilityOptions::default()
            },
        )
        .unwrap();
        let pyr = MaxPyramid::new(&grid, 5).unwrap();
        assert!(pyr.is_coded());
        assert_brute(&grid, &pyr);
        assert!(
            pyr.memory_bytes() < 5 * grid.values().len() * 2,
            "{} bytes",
            pyr.memory_bytes()
        );
        // 256 distinct values (unknown among them) are coded; 257 are not.
        let g = GridGeometry::new([0.0, 0.0], 1.0, 16, 17).unwrap();
        let opts = grid_options(0.0, 0.0);
        for (n, coded) in [(256, true), (257, false)] {
            let values: Vec<f32> = (0..16 * 17)
                .map(|i| ((i * 7919) % n) as f32 / 512.0)
                .collect();
            let grid = ProbabilityGrid::from_values(g, values, opts).unwrap();
            let pyr = MaxPyramid::new(&grid, 4).unwrap();
            assert_eq!(pyr.is_coded(), coded, "{n} values");
            assert_brute(&grid, &pyr);
        }
        // -0.0 and 0.0 are not told apart by f32::max: such a grid keeps its values.
        let grid = ProbabilityGrid::from_values(
            g,
            (0..16 * 17)
                .map(|i| if i % 2 == 0 { -0.0 } else { 0.5 })
                .collect(),
            opts,
        )
        .unwrap();
        assert!(!MaxPyramid::new(&grid, 3).unwrap().is_coded());
    }

    #[test]
    fn hand_built_levels() {
        // 4 x 1 grid [0.2, 0.9, 0.3, 0.4], unknown 0.1.
        let opts = grid_options(0.0, 0.1);
        let g = GridGeometry::new([0.0, 0.0], 1.0, 4, 1).unwrap();
        let grid = ProbabilityGrid::from_values(g, vec![0.2, 0.9, 0.3, 0.4], opts).unwrap();
        let pyr = MaxPyramid::new(&grid, 3).unwrap();
        let row = |l: usize, xs: std::ops::Range<i64>| {
            xs.map(|x| pyr.value(l, (x, 0))).collect::<Vec<_>>()
        };
        assert_eq!(row(1, -1..4), vec![0.2, 0.9, 0.9, 0.4, 0.4]);
        assert_eq!(row(2, -3..4), vec![0.2, 0.9, 0.9, 0.9, 0.9, 0.4, 0.4]);
        assert_eq!(pyr.value(2, (-4, 0)), 0.1);
        assert_eq!(pyr.value(2, (0, 1)), 0.1);
        assert_eq!(pyr.value(2, (0, -3)), 0.9);
        assert_eq!(pyr.value(9, (0, 0)), 0.1);
    }

    #[test]
    fn bad_levels_are_errors() {
        let g = GridGeometry::new([0.0, 0.0], 1.0, 2, 2).unwrap();
        let grid = ProbabilityGrid::new(g, ProbabilityOptions::default()).unwrap();
        assert!(matches!(
            MaxPyramid::new(&grid, 0),
            Err(Error::InvalidParameter { .. })
        ));
        assert!(MaxPyramid::new(&grid, MAX_LEVELS + 1).is_err());
        assert!(MaxPyramid::new(&grid, MAX_LEVELS).is_ok());
    }
}
