//! Read-only views of cell values: what scan scores are summed from. The probability
//! grid ([`super::probability::ProbabilityGrid::view`]), the max pyramid's levels
//! (`grid/pyramid.rs`) and the searches (`matching/search.rs`, `correlative.rs`,
//! `branch_and_bound.rs`) share them.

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
