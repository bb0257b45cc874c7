//! The block-sparse normal equations of a pose graph and their faer sparse Cholesky.
//!
//! `H` has one 3x3 block row/column per free node. Only the upper triangle is stored, as a
//! scalar CSC matrix whose pattern is laid out so that every block lands at a computable
//! offset (no searching while assembling):
//!
//! - scalar column `3b + k` of block column `b` holds, in order, the three rows of every
//!   block `(a, b)` with `a < b` that some edge couples (sorted by `a`), then the rows
//!   `3b ..= 3b + k` of the diagonal block;
//! - so entry `(r, k)` of block `(a_m, b)` sits at `col_ptr[3b + k] + 3m + r`, and of the
//!   diagonal block at `col_ptr[3b + k] + 3 * above[b] + r` (`r <= k`).
//!
//! Everything that depends on the structure only (the pattern, each edge's block offsets,
//! the block AMD ordering and symbolic factorization, the numeric and scratch buffers) is built
//! once in [`BlockSystem::new`] and reused by every factorization of the same structure.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::perm::PermRef;
use faer::sparse::linalg::amd;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

use super::{Mat3, PoseGraph};
use crate::error::{Error, Result};

const NOT_FREE: usize = usize::MAX;

/// Where an edge's contributions go.
#[derive(Clone, Copy, Debug)]
pub(crate) struct EdgeSlot {
    /// Block index of `from` and `to`, `None` if fixed.
    pub bi: Option<usize>,
    pub bj: Option<usize>,
    /// Position `m` of the off-diagonal block among the above-diagonal blocks of its column
    /// (meaningful only when both nodes are free and distinct).
    m: usize,
}

/// What decides the pattern: the node count, the free nodes and the edge endpoints.
#[derive(Clone, Debug, PartialEq)]
struct StructureKey {
    free_index: Vec<usize>,
    endpoints: Vec<(usize, usize)>,
}

pub(crate) struct BlockSystem {
    key: StructureKey,
    n_blocks: usize,
    above: Vec<usize>,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    pub slots: Vec<EdgeSlot>,
    /// Upper triangle of `H` (undamped), in pattern order.
    values: Vec<f64>,
    damped: Vec<f64>,
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    mem: MemBuffer,
}

fn structure_key(graph: &PoseGraph) -> StructureKey {
    let mut free_index = vec![NOT_FREE; graph.nodes().len()];
    let mut next = 0;
    for (i, f) in free_index.iter_mut().enumerate() {
        if !graph.is_fixed(i) {
            *f = next;
            next += 1;
        }
    }
    StructureKey {
        free_index,
        endpoints: graph.edges().iter().map(|e| (e.from, e.to)).collect(),
    }
}

fn faer_error(what: &str, e: impl std::fmt::Debug) -> Error {
    Error::Numerical {
        what: format!("{what}: {e:?}"),
    }
}

/// AMD on the block graph (upper pattern of each block column: `rows_of[b]` then `b`),
/// expanded to the scalars: the three scalars of a node stay together, so supernodes align
/// with the 3x3 blocks. Returns the forward and inverse scalar permutations.
fn block_amd(rows_of: &[Vec<usize>]) -> Result<(Vec<usize>, Vec<usize>)> {
    let nb = rows_of.len();
    let mut col_ptr = Vec::with_capacity(nb + 1);
    let mut row_idx = Vec::new();
    col_ptr.push(0);
    for (b, rows) in rows_of.iter().enumerate() {
        row_idx.extend_from_slice(rows);
        row_idx.push(b);
        col_ptr.push(row_idx.len());
    }
    let pattern = SymbolicSparseColMatRef::new_checked(nb, nb, &col_ptr, None, &row_idx);
    let (mut fwd, mut inv) = (vec![0usize; nb], vec![0usize; nb]);
    let mut mem =
        MemBuffer::try_new(amd::order_scratch::<usize>(nb, row_idx.len())).map_err(|_| {
            Error::TooLarge {
                what: "AMD workspace".into(),
            }
        })?;
    amd::order(
        &mut fwd,
        &mut inv,
        pattern,
        Default::default(),
        MemStack::new(&mut mem),
    )
    .map_err(|e| faer_error("AMD ordering", e))?;
    let expand = |p: &[usize]| {
        p.iter()
            .flat_map(|&b| [3 * b, 3 * b + 1, 3 * b + 2])
            .collect()
    };
    Ok((expand(&fwd), expand(&inv)))
}

impl BlockSystem {
    /// Builds the pattern and the symbolic factorization; `None` if no node is free.
    pub fn new(graph: &PoseGraph) -> Result<Option<Self>> {
        let key = structure_key(graph);
        let n_blocks = key.free_index.iter().filter(|&&f| f != NOT_FREE).count();
        if n_blocks == 0 {
            return Ok(None);
        }
        // Above-diagonal block rows of each block column, sorted and deduplicated.
        let mut rows_of: Vec<Vec<usize>> = vec![Vec::new(); n_blocks];
        for &(i, j) in &key.endpoints {
            let (bi, bj) = (key.free_index[i], key.free_index[j]);
            if bi != NOT_FREE && bj != NOT_FREE && bi != bj {
                rows_of[bi.max(bj)].push(bi.min(bj));
            }
        }
        for r in &mut rows_of {
            r.sort_unstable();
            r.dedup();
        }
        let above: Vec<usize> = rows_of.iter().map(Vec::len).collect();
        let n = 3 * n_blocks;
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        col_ptr.push(0);
        for (b, rows) in rows_of.iter().enumerate() {
            for k in 0..3 {
                for &a in rows {
                    row_idx.extend([3 * a, 3 * a + 1, 3 * a + 2]);
                }
                row_idx.extend((0..=k).map(|r| 3 * b + r));
                col_ptr.push(row_idx.len());
            }
        }
        let slots = key
            .endpoints
            .iter()
            .map(|&(i, j)| {
                let (bi, bj) = (key.free_index[i], key.free_index[j]);
                let m = if bi != NOT_FREE && bj != NOT_FREE && bi != bj {
                    rows_of[bi.max(bj)].binary_search(&bi.min(bj)).unwrap_or(0)
                } else {
                    0
                };
                let free = |b: usize| (b != NOT_FREE).then_some(b);
                EdgeSlot {
                    bi: free(bi),
                    bj: free(bj),
                    m,
                }
            })
            .collect();
        let pattern = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
        let ordering = block_amd(&rows_of)?;
        let perm = PermRef::new_checked(&ordering.0, &ordering.1, n);
        // faer picks simplicial or supernodal from the flop count (supernodal wins on the
        // larger graphs, e.g. city10000; simplicial on intel-sized ones).
        let symbolic = factorize_symbolic_cholesky(
            pattern,
            Side::Upper,
            SymmetricOrdering::Custom(perm),
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| faer_error("symbolic Cholesky", e))?;
        let req = StackReq::or(
            symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
        );
        let mem = MemBuffer::try_new(req).map_err(|_| Error::TooLarge {
            what: "Cholesky workspace".into(),
        })?;
        let nnz = row_idx.len();
        Ok(Some(BlockSystem {
            key,
            n_blocks,
            above,
            col_ptr,
            row_idx,
            slots,
            values: vec![0.0; nnz],
            damped: vec![0.0; nnz],
            l_values: vec![0.0; symbolic.len_val()],
            symbolic,
            mem,
        }))
    }

    /// Does `graph` have the structure this system was built for?
    pub fn matches(&self, graph: &PoseGraph) -> bool {
        let k = &self.key;
        k.free_index.len() == graph.nodes().len()
            && k.endpoints.len() == graph.edges().len()
            && k.free_index
                .iter()
                .enumerate()
                .all(|(i, &f)| (f == NOT_FREE) == graph.is_fixed(i))
            && k.endpoints
                .iter()
                .zip(graph.edges())
                .all(|(&(i, j), e)| e.from == i && e.to == j)
    }

    /// Block index of each node (`None` if fixed).
    pub fn block_of(&self, node: usize) -> Option<usize> {
        self.key
            .free_index
            .get(node)
            .copied()
            .filter(|&b| b != NOT_FREE)
    }

    pub fn dim(&self) -> usize {
        3 * self.n_blocks
    }

    pub fn clear(&mut self) {
        self.values.fill(0.0);
    }

    /// `H[b, b] += m` (upper triangle only; `m` symmetric).
    #[allow(clippy::needless_range_loop)] // index arithmetic reads better than iterators here
    pub fn add_diagonal(&mut self, b: usize, m: &Mat3) {
        let base = 3 * self.above[b];
        for k in 0..3 {
            let start = self.col_ptr[3 * b + k] + base;
            for r in 0..=k {
                self.values[start + r] += m[r][k];
            }
        }
    }

    /// `H[bi, bj] += m` for the off-diagonal block of `slot` (`m` = `J_from^T W J_to`);
    /// `bi != bj`, both free.
    #[allow(clippy::needless_range_loop)]
    pub fn add_off_diagonal(&mut self, slot: EdgeSlot, bi: usize, bj: usize, m: &Mat3) {
        // The block is stored at (min, max); transpose when `from` is the larger index.
        let b = bi.max(bj);
        let transpose = bi > bj;
        for k in 0..3 {
            let start = self.col_ptr[3 * b + k] + 3 * slot.m;
            for r in 0..3 {
                self.values[start + r] += if transpose { m[k][r] } else { m[r][k] };
            }
        }
    }

    /// The diagonal of `H`, scalar by scalar.
    pub fn diagonal(&self) -> Vec<f64> {
        (0..self.dim())
            .map(|c| self.values[self.col_ptr[c + 1] - 1])
            .collect()
    }

    /// Solves `(H + diag(damping)) x = rhs` in place. `Ok(false)` if the damped matrix is not
    /// numerically positive definite (the caller raises the damping).
    pub fn solve_damped(&mut self, damping: &[f64], rhs: &mut [f64]) -> Result<bool> {
        let n = self.dim();
        self.damped.copy_from_slice(&self.values);
        for (c, d) in damping.iter().enumerate().take(n) {
            self.damped[self.col_ptr[c + 1] - 1] += d;
        }
        let pattern =
            SymbolicSparseColMatRef::new_checked(n, n, &self.col_ptr, None, &self.row_idx);
        let a = SparseColMatRef::new(pattern, &self.damped);
        let stack = MemStack::new(&mut self.mem);
        let llt = match self.symbolic.factorize_numeric_llt::<f64>(
            &mut self.l_values,
            a,
            Side::Upper,
            LltRegularization::default(),
            Par::Seq,
            stack,
            Default::default(),
        ) {
            Ok(llt) => llt,
            // The only failure is a non-positive pivot.
            Err(_) => return Ok(false),
        };
        let stack = MemStack::new(&mut self.mem);
        llt.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(rhs, n, 1),
            Par::Seq,
            stack,
        );
        Ok(rhs.iter().all(|v| v.is_finite()))
    }
}

impl BlockSystem {
    /// `y = H x` (the undamped `H`, from its upper triangle).
    pub fn mul_vec(&self, x: &[f64], y: &mut [f64]) {
        y.fill(0.0);
        for c in 0..self.dim() {
            for k in self.col_ptr[c]..self.col_ptr[c + 1] {
                let (r, v) = (self.row_idx[k], self.values[k]);
                y[r] += v * x[c];
                if r != c {
                    y[c] += v * x[r];
                }
            }
        }
    }
}
