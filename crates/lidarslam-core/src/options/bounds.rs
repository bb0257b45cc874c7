//! Upper (and lower) bounds of the options that scale the work or the memory of one
//! scan, one loop-closure search, one optimization or one map. Each sits well above
//! every default and every value the configurations, tests and benchmarks use; beyond
//! it a value stops buying anything and only makes a run hang or run out of memory.
//! The matchers also refuse, at run time, a search whose product of sizes is too large
//! (`matching/search.rs`); these bounds reject the plainly absurd values up front.

/// A search window each way, metres: a match farther than this from the estimate
/// would need overlap beyond the range at which submaps keep their grids (30 m by
/// default), and every metre more adds `(2 w / cell)` translations on each axis.
pub const MAX_WINDOW_M: f64 = 20.0;

/// Smallest grid cell, metres: below a lidar's range noise (about a centimetre) a finer
/// cell resolves nothing, and halving a cell quadruples a grid and doubles the angles
/// of a search (Equation (7) of `matching/search.rs`).
pub const MIN_CELL_M: f64 = 0.01;

/// Largest grid cell, metres: coarser than any room, a grid no longer locates anything.
pub const MAX_CELL_M: f64 = 10.0;

/// Largest cell count of the grid around one scan, `(2 (grid_range + margin) / cell)^2`
/// (2^26 cells: 256 MiB of `f32`): a submap's grid holds at least that.
pub const MAX_SCAN_GRID_CELLS: f64 = (1u64 << 26) as f64;

/// Most candidates per point of one correlative window of the frontend (translations
/// times angles, the angular step taken at the submaps' grid range): `2^24`, about 190
/// times the default retry window's, and room for the default windows on the finest
/// cells ([`MIN_CELL_M`]).
pub const MAX_CANDIDATES_PER_POINT: f64 = (1u64 << 24) as f64;
