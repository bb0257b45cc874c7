//! Which square cells of the plane points have already fallen in: keeps the first point
//! per cell (a submap's fused points per voxel, the global query's one point per cell).

use std::collections::HashSet;

/// The cells (side `cell` metres, cell `(floor(x / cell), floor(y / cell))`) that points
/// offered so far fell in.
#[derive(Clone, Debug, Default)]
pub struct CellSet {
    cell: f64,
    seen: HashSet<(i64, i64)>,
}

impl CellSet {
    /// An empty set of cells of side `cell` (> 0; checked by the callers' options).
    pub fn new(cell: f64) -> CellSet {
        CellSet {
            cell,
            seen: HashSet::new(),
        }
    }

    /// Marks `p`'s cell; true if it was not marked before (`p` is its cell's first point).
    pub fn insert(&mut self, p: [f64; 2]) -> bool {
        self.seen.insert((
            (p[0] / self.cell).floor() as i64,
            (p[1] / self.cell).floor() as i64,
        ))
    }

    /// Forgets every cell (keeps the allocation's size small: a new set).
    pub fn clear(&mut self) {
        self.seen = HashSet::new();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_point_per_cell_is_new() {
        let mut cells = CellSet::new(0.5);
        assert!(cells.insert([0.1, 0.1]));
        assert!(!cells.insert([0.49, 0.0]));
        assert!(cells.insert([-0.1, 0.0]), "floor: -0.1 is in cell -1");
        assert!(cells.insert([0.5, 0.0]));
        cells.clear();
        assert!(cells.insert([0.1, 0.1]));
    }
}
