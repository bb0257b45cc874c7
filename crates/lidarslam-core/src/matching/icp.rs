//! Iterative closest point, point-to-point and point-to-line (Censi, "An ICP variant
//! using a point-to-line metric", ICRA 2008), with a robust kernel.
//!
//! Steps:
//! 1. Target (once): an index for exact nearest-point searches over the target points,
//!    and for each target point the line through its `k` nearest target points (itself
//!    included) by PCA: the normal `n_j` is the eigenvector of the smallest eigenvalue of
//!    their 2x2 covariance. A point whose neighbours all coincide has no line and is
//!    matched point-to-point. The index (`nearest.rs`) is ours: a scan has a few hundred
//!    points and a new target comes with every scan pair, where a general-purpose k-d
//!    tree's build and k-nearest queries cost more than the matching itself. Points in
//!    angular order about the origin (a scan in its sensor frame) are searched along the
//!    scan, from the last answer, without a tree (a "fan"); any other point set (a
//!    submap's) in a k-d tree. Both give the same answers, ties included.
//! 2. Each iteration, at the current pose `T = (t, θ)`, for each scan point `p_i`:
//!    `q_i = R(θ) p_i + t`, its nearest target point `m_j`; pairs farther apart than
//!    `max_correspondence_m` are dropped.
//! 3. Residuals and their Jacobians in `(x, y, θ)`, with `p'_i = R(θ) p_i`:
//!    point-to-point `e_i = q_i - m_j`, `J_i = [I | (-p'_y, p'_x)^T]`       (Equation (1))
//!    point-to-line   `e_i = n_j^T (q_i - m_j)`, `J_i = n_j^T [I | (-p'_y, p'_x)^T]` (Equation (2))
//!    (equations numbered in this file; (2) is Censi's point-to-line distance, with the
//!    line fitted to `k` target points instead of through the two closest).
//! 4. Robust weights (iteratively reweighted least squares) from `|e_i|` and the
//!    kernel scale `k`: Huber `w = min(1, k / |e|)`, Cauchy `w = 1 / (1 + (|e| / k)^2)`.
//! 5. Gauss-Newton: `H = Σ w J^T J`, `g = Σ w J^T e`, solve `H δ = -g` (3x3 Cholesky,
//!    with a tiny ridge if `H` is singular, e.g. along a corridor), `T <- T + δ`.
//! 6. Stop when `|δ_t| < translation_tolerance_m` and `|δ_θ| < rotation_tolerance_rad`
//!    (`converged = true`), or after `max_iterations`.
//! 7. At the final pose: `score` = fraction of scan points with a correspondence within
//!    `max_correspondence_m`; covariance = `σ² H^-1` with
//!    `σ² = Σ w e² / (m - 3)` over the `m` residual rows (`None` if `m <= 3`).

use crate::error::{finite_points, Error, Result};
use crate::geometry::{wrap_angle, Pose2};
use crate::matching::{MatchResult, ScanMatcher};

mod nearest;

use nearest::{before, none_within, Fan, Found, KdTree2, Nearest};

/// Neighbours used for the target's lines by default (Censi uses the 2 closest; we fit 5).
pub const DEFAULT_NEIGHBOURS: usize = 5;

/// The error metric.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IcpMetric {
    PointToPoint,
    PointToLine,
}

/// The robust kernel applied to residual norms.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobustKernel {
    /// Plain least squares.
    None,
    Huber,
    Cauchy,
}

crate::option_enum!(IcpMetric, RobustKernel);

crate::options! {
    /// Options of ICP.
    pub struct IcpOptions {
        /// Error metric: point_to_line (Censi 2008) or point_to_point.
        pub metric: IcpMetric = IcpMetric::PointToLine;
        /// Robust kernel on the residuals: cauchy, huber or none.
        pub kernel: RobustKernel = RobustKernel::Cauchy;
        /// Scale of the robust kernel, metres.
        pub kernel_scale_m: f64 = 0.05 => positive;
        /// Pairs farther apart than this (metres) are not used.
        pub max_correspondence_m: f64 = 0.5 => positive;
        /// Largest number of Gauss-Newton iterations.
        pub max_iterations: usize = 50 => count_within(0, 100_000);
        /// Convergence: translation step below this (metres)...
        pub translation_tolerance_m: f64 = 1e-5 => positive;
        /// ...and rotation step below this (radians).
        pub rotation_tolerance_rad: f64 = 1e-5 => positive;
        /// Weight of a prior pulling the translation toward the prediction, per m^2
        /// (against point residuals in m^2): `w_t |t - t0|^2` is added to the cost. It pins
        /// directions the scan cannot observe (a corridor's axis) at the prediction instead
        /// of letting them drift, as Cartographer's translation weight does.
        pub prior_translation: f64 = 0.0 => non_negative;
        /// Weight of the prior on the rotation, per rad^2: `w_r (θ - θ0)^2`.
        pub prior_rotation: f64 = 0.0 => non_negative;
        /// Fading of the translational prior where the scan observes the position: in the
        /// directions of the eigenvectors of the normal equations' translation block, with
        /// eigenvalues `λ` (the scan's information, per m²), the weight is
        /// `w_t · fade / (fade + λ)`: nearly `w_t` along a corridor's axis (`λ` near 0), a
        /// small fraction of it where many points pin the position, so that a wrong
        /// prediction (a robot that starts or stops turning) no longer biases what the scan
        /// does observe. 0 = no fading (the isotropic `w_t`).
        pub prior_fade: f64 = 0.0 => non_negative;
    }
}

/// The translational prior's 2x2 information matrix (see [`IcpOptions::prior_fade`]):
/// `w Σ fade / (fade + λ_i) v_i v_iᵀ` over the eigenpairs `(λ_i, v_i)` of `h`'s
/// translation block, or `w I` when `fade` is 0.
fn translation_prior(h: &[[f64; 3]; 3], w: f64, fade: f64) -> [[f64; 2]; 2] {
    if fade <= 0.0 || w == 0.0 {
        return [[w, 0.0], [0.0, w]];
    }
    let (a, b, c) = (h[0][0], h[0][1], h[1][1]);
    let (mean, half) = (0.5 * (a + c), (0.25 * (a - c) * (a - c) + b * b).sqrt());
    let (l1, l2) = (mean + half, mean - half);
    // The eigenvector of l1: (b, l1 - a), or an axis when the block is diagonal.
    let v1 = if b != 0.0 {
        let n = b.hypot(l1 - a);
        [b / n, (l1 - a) / n]
    } else if a >= c {
        [1.0, 0.0]
    } else {
        [0.0, 1.0]
    };
    let v2 = [-v1[1], v1[0]];
    let f = |l: f64| w * fade / (fade + l.max(0.0));
    let (f1, f2) = (f(l1), f(l2));
    let m = |i: usize, j: usize| f1 * v1[i] * v1[j] + f2 * v2[i] * v2[j];
    [[m(0, 0), m(0, 1)], [m(1, 0), m(1, 1)]]
}

/// The target scan, indexed, with a line normal per point.
pub struct IcpTarget {
    /// The points in the caller's order.
    points: Vec<[f64; 2]>,
    index: Index,
    /// The line normal of each slot (the index's order, next to its points).
    normals: Vec<Option<[f64; 2]>>,
    /// Points each line is fitted to, and per slot the squared distance of the farthest
    /// of them (see [`IcpTarget::extended`]).
    k: usize,
    kth_d2: Vec<f64>,
}

/// Where nearest target points are searched: along the scan if its points are in
/// angular order (their slots are their indices), else in a k-d tree.
enum Index {
    Fan(Fan),
    /// The tree, and the slot of each point (caller's order).
    Tree(KdTree2, Vec<u32>),
}

impl Index {
    fn tree(points: &[[f64; 2]]) -> Index {
        let tree = KdTree2::new(points);
        let mut slot_of = vec![0; points.len()];
        for (slot, &i) in tree.index.iter().enumerate() {
            slot_of[i as usize] = slot as u32;
        }
        Index::Tree(tree, slot_of)
    }
}

/// The scatter matrix `[a, b, c]` = `[[a, b], [b, c]]` of `pts` about their mean (the
/// normal of their best-fit line, by PCA, is [`normal_of_scatter`] of it).
fn scatter(pts: &[[f64; 2]]) -> [f64; 3] {
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p[0]).sum::<f64>() / n,
        pts.iter().map(|p| p[1]).sum::<f64>() / n,
    );
    let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
    for p in pts {
        let (dx, dy) = (p[0] - mx, p[1] - my);
        a += dx * dx;
        b += dx * dy;
        c += dy * dy;
    }
    [a, b, c]
}

/// The unit eigenvector of the smaller eigenvalue of the scatter matrix `[a, b, c]`, or
/// `None` if it is zero (or not finite).
fn normal_of_scatter([a, b, c]: [f64; 3]) -> Option<[f64; 2]> {
    let spread = a + c;
    if !spread.is_finite() || spread <= 0.0 {
        return None;
    }
    // The major axis makes the angle phi with x, tan(2 phi) = 2b / (a - c); the normal is
    // perpendicular. Without trigonometry: with (d, e) = (a - c, 2b) = r (cos 2phi, sin 2phi),
    // both (d + r, e) = 2r cos(phi) (cos phi, sin phi) and (e, r - d) = 2r sin(phi) (cos phi,
    // sin phi) lie along the axis; the one used is the one without cancellation. (d, e) is
    // first scaled to a maximum of 1 (the direction does not change; no underflow).
    let (mut d, mut e) = (a - c, 2.0 * b);
    let m = d.abs().max(e.abs());
    let u = if m > 0.0 {
        (d, e) = (d / m, e / m);
        let r = (d * d + e * e).sqrt();
        if d >= 0.0 {
            [d + r, e]
        } else {
            [e, r - d]
        }
    } else {
        [1.0, 0.0] // isotropic: any line; the x axis, as atan2(0, 0) = 0 gives
    };
    let len = (u[0] * u[0] + u[1] * u[1]).sqrt();
    Some([-u[1] / len, u[0] / len])
}

impl IcpTarget {
    /// Indexes `points` and fits each point's line to its `neighbours` nearest (>= 2).
    pub fn new(points: &[[f64; 2]], neighbours: usize) -> Result<IcpTarget> {
        finite_points("target scan", points)?;
        if points.is_empty() {
            return Err(Error::EmptyScan {
                what: "target scan",
            });
        }
        if neighbours < 2 {
            return Err(Error::InvalidParameter {
                name: "neighbours",
                reason: format!("must be at least 2, got {neighbours}"),
            });
        }
        if points.len() > u32::MAX as usize {
            return Err(Error::InvalidParameter {
                name: "target scan",
                reason: format!("{} points, at most 2^32 - 1", points.len()),
            });
        }
        let index = Fan::new(points).map_or_else(|| Index::tree(points), Index::Fan);
        Ok(IcpTarget::with_index(points, neighbours, index))
    }

    /// The target of valid `points` searched with `index`, lines to `neighbours` points.
    fn with_index(points: &[[f64; 2]], neighbours: usize, index: Index) -> IcpTarget {
        let k = neighbours.min(points.len());
        let (normals, kth_d2) = match &index {
            Index::Fan(fan) => lines(fan, k, |_| None),
            Index::Tree(tree, _) => lines(tree, k, |_| None),
        };
        IcpTarget {
            points: points.to_vec(),
            index,
            normals,
            k,
            kth_d2,
        }
    }

    /// The same target as `IcpTarget::new(points, neighbours)`, with the lines of this
    /// target's points reused where they cannot have changed: `old_index(i)` is the index
    /// here of `points[i]` if it was among this target's points (None for a new point),
    /// and points kept must keep their relative order. A point's line is fitted to its
    /// `k` nearest points, ordered by distance and then index; unless a new point lies
    /// at most as far from it as the farthest of those, they are the same points in the
    /// same order, so the line is the same to the bit. A submap's target is rebuilt
    /// after every scan that adds a few points to thousands; this refits only the lines
    /// near the new points.
    pub fn extended(
        &self,
        points: &[[f64; 2]],
        neighbours: usize,
        old_index: impl Fn(usize) -> Option<usize>,
    ) -> Result<IcpTarget> {
        let fresh = || IcpTarget::new(points, neighbours);
        let k = neighbours.min(points.len());
        let Index::Tree(_, old_slot_of) = &self.index else {
            return fresh();
        };
        if k != self.k || neighbours < 2 || points.is_empty() || points.len() > u32::MAX as usize {
            return fresh();
        }
        finite_points("target scan", points)?;
        if Fan::new(points).is_some() {
            return fresh();
        }
        // The new points, in a tree of their own: is one of them within r2 of p?
        let added: Vec<[f64; 2]> = (0..points.len())
            .filter(|&i| old_index(i).is_none())
            .map(|i| points[i])
            .collect();
        let added_tree = KdTree2::new(&added);
        let any_added_within = |p: &[f64; 2], r2: f64| {
            !added.is_empty() && added_tree.nearest_n::<1>(*p, r2, usize::MAX)[0].is_some()
        };
        let index = Index::tree(points);
        let Index::Tree(tree, _) = &index else {
            unreachable!("just built a tree")
        };
        let reuse = |slot: usize| -> Option<(Option<[f64; 2]>, f64)> {
            let i = tree.index[slot] as usize;
            let old = old_slot_of[old_index(i)?] as usize;
            let r2 = self.kth_d2[old];
            (!any_added_within(&points[i], r2)).then(|| (self.normals[old], r2))
        };
        let (normals, kth_d2) = lines(tree, k, reuse);
        Ok(IcpTarget {
            points: points.to_vec(),
            index,
            normals,
            k,
            kth_d2,
        })
    }

    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }

    /// The unit normal of target point `i`'s line, if it has one.
    pub fn normal(&self, i: usize) -> Option<[f64; 2]> {
        let slot = match &self.index {
            Index::Fan(_) => i,
            Index::Tree(_, slot_of) => *slot_of.get(i)? as usize,
        };
        self.normals.get(slot).copied().flatten()
    }

    /// Are the points in angular order about the origin, as a scan is in its sensor frame
    /// (strictly monotone, less than a full turn)? Then nearest points are searched along
    /// the scan instead of in a k-d tree, which is faster; the lines and matches are the
    /// same either way.
    pub fn scan_ordered(&self) -> bool {
        matches!(self.index, Index::Fan(_))
    }
}

/// The line normal of each slot of `nn` from its `k` nearest points (`k` at most their
/// number), and the squared distance of the farthest of them; `reuse(slot)` may give
/// both instead (see [`IcpTarget::extended`]). Two passes (neighbours and scatter, then
/// the normals): the second's chains of square roots and divisions then overlap from
/// one point to the next.
fn lines<T: Nearest>(
    nn: &T,
    k: usize,
    reuse: impl FnMut(usize) -> Option<(Option<[f64; 2]>, f64)>,
) -> (Vec<Option<[f64; 2]>>, Vec<f64>) {
    let fits = match k {
        2 => fits::<T, 2>(nn, reuse),
        3 => fits::<T, 3>(nn, reuse),
        4 => fits::<T, 4>(nn, reuse),
        5 => fits::<T, 5>(nn, reuse),
        6 => fits::<T, 6>(nn, reuse),
        7 => fits::<T, 7>(nn, reuse),
        8 => fits::<T, 8>(nn, reuse),
        _ => {
            let (mut found, mut near) = (Vec::with_capacity(k), Vec::with_capacity(k));
            fits_with(nn, reuse, |slot| {
                nn.nearest_k(nn.points()[slot], k, slot, &mut found);
                near.clear();
                near.extend(found.iter().map(|f| nn.points()[f.slot as usize]));
                (scatter(&near), found.last().map_or(f64::INFINITY, |f| f.d2))
            })
        }
    };
    fits.into_iter()
        .map(|(fit, d2)| match fit {
            Fit::Scatter(s) => (normal_of_scatter(s), d2),
            Fit::Reused(normal) => (normal, d2),
        })
        .unzip()
}

/// A slot's line: the scatter of its neighbours (its normal to be computed), or a normal reused.
enum Fit {
    Scatter([f64; 3]),
    Reused(Option<[f64; 2]>),
}

/// The scatter matrix of the `K` nearest points of each slot (`K` at most their number).
fn fits<T: Nearest, const K: usize>(
    nn: &T,
    reuse: impl FnMut(usize) -> Option<(Option<[f64; 2]>, f64)>,
) -> Vec<(Fit, f64)> {
    let points = nn.points();
    fits_with(nn, reuse, |slot| {
        let found = nn.nearest_n::<K>(points[slot], f64::INFINITY, slot);
        (
            scatter(&found.map(|f| points[f.slot as usize])),
            found[K - 1].d2,
        )
    })
}

fn fits_with<T: Nearest>(
    nn: &T,
    mut reuse: impl FnMut(usize) -> Option<(Option<[f64; 2]>, f64)>,
    mut fit: impl FnMut(usize) -> ([f64; 3], f64),
) -> Vec<(Fit, f64)> {
    (0..nn.points().len())
        .map(|slot| match reuse(slot) {
            Some((normal, d2)) => (Fit::Reused(normal), d2),
            None => {
                let (s, d2) = fit(slot);
                (Fit::Scatter(s), d2)
            }
        })
        .collect()
}

/// Target points kept per scan point by [`Correspondence`].
const CANDIDATES: usize = 2;

/// The nearest target point of one scan point, found again at each linearisation (step 2)
/// without searching the tree most of the time.
///
/// A search from `q` found the [`CANDIDATES`] nearest target points, the nearest at
/// distance `near`, and the distance `beyond` of the next one, all within `radius`
/// (`beyond` is the radius if there is no next one). After the scan point has moved to
/// `q'`, `ε = |q' - q|` away, every point but the candidates is at least `beyond - ε`
/// away and the nearest candidate at most `near + ε`: while `ε < (beyond - near) / 2`,
/// the nearest point to `q'` is one of the candidates, and comparing their distances from
/// `q'` finds it. If the search found nothing, there is still nothing within the
/// correspondence distance `d` while `ε < radius - d`. That bound on `ε` is kept as
/// `reach2` (squared). Only a scan point that moved farther is searched again. The
/// bounds have a relative margin far above rounding and the candidates are compared
/// exactly as the search compares points (distance, then index), so the answer is the
/// one a fresh search would give. Once the steps are small, most scan points need no
/// search.
#[derive(Clone, Copy)]
struct Correspondence {
    q: [f64; 2],
    candidates: [Found; CANDIDATES],
    reach2: f64,
}

impl Correspondence {
    /// No search yet: nothing is known (`reach2` < 0).
    const UNKNOWN: Correspondence = Correspondence {
        q: [0.0; 2],
        candidates: [none_within(0.0); CANDIDATES],
        reach2: -1.0,
    };

    /// Relative margin of the bounds.
    const MARGIN: f64 = 1.0 + 1e-9;

    /// The slot of the nearest target point to `q` if it is within `max_d` (squared:
    /// `max_d2`); searches within `radius` (> `max_d`) when `q` moved too far, from the
    /// last nearest slot or else from `hint`.
    fn nearest<T: Nearest>(
        &mut self,
        nn: &T,
        q: [f64; 2],
        max_d: f64,
        max_d2: f64,
        radius: f64,
        hint: usize,
    ) -> Option<usize> {
        let eps2 =
            (q[0] - self.q[0]) * (q[0] - self.q[0]) + (q[1] - self.q[1]) * (q[1] - self.q[1]);
        if eps2 >= self.reach2 {
            let hint = if self.candidates[0].is_some() {
                self.candidates[0].slot as usize
            } else {
                hint
            };
            let found = nn.nearest_n::<{ CANDIDATES + 1 }>(q, radius * radius, hint);
            self.q = q;
            self.candidates.copy_from_slice(&found[..CANDIDATES]);
            let reach = if !found[0].is_some() {
                radius / Self::MARGIN - max_d
            } else {
                0.5 * (found[CANDIDATES].d2.sqrt() / Self::MARGIN - found[0].d2.sqrt())
            };
            self.reach2 = if reach > 0.0 { reach * reach } else { -1.0 };
        }
        // The nearest candidate from q, if within max_d: as a search bounded by max_d2 decides.
        let mut best = none_within(max_d2);
        for c in self.candidates.iter().filter(|c| c.is_some()) {
            let e = Found {
                d2: nn.d2(c.slot as usize, q),
                ..*c
            };
            if before(&e, &best) {
                best = e;
            }
        }
        best.is_some().then_some(best.slot as usize)
    }
}

/// ICP matcher.
#[derive(Clone, Copy, Debug, Default)]
pub struct Icp {
    pub options: IcpOptions,
}

/// The normal equations of one linearisation (step 5).
struct Normal {
    h: [[f64; 3]; 3],
    g: [f64; 3],
    /// Σ w e².
    chi2: f64,
    rows: usize,
    inliers: usize,
}

impl Normal {
    fn add(&mut self, j: [f64; 3], e: f64, w: f64) {
        for r in 0..3 {
            for c in 0..3 {
                self.h[r][c] += w * j[r] * j[c];
            }
            self.g[r] += w * j[r] * e;
        }
        self.chi2 += w * e * e;
        self.rows += 1;
    }
}

/// Cholesky factor `L` of a symmetric 3x3 matrix, or `None` if it is not positive definite.
fn cholesky(a: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let mut l = [[0.0; 3]; 3];
    let scale = a[0][0].abs().max(a[1][1].abs()).max(a[2][2].abs());
    for i in 0..3 {
        for j in 0..=i {
            let s = a[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
            if i == j {
                if !s.is_finite() || s <= 1e-14 * scale {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    Some(l)
}

/// Solves `L L^T x = b`.
fn solve(l: &[[f64; 3]; 3], b: [f64; 3]) -> [f64; 3] {
    let mut y = [0.0; 3];
    for i in 0..3 {
        y[i] = (b[i] - (0..i).map(|k| l[i][k] * y[k]).sum::<f64>()) / l[i][i];
    }
    let mut x = [0.0; 3];
    for i in (0..3).rev() {
        x[i] = (y[i] - (i + 1..3).map(|k| l[k][i] * x[k]).sum::<f64>()) / l[i][i];
    }
    x
}

/// Cholesky of `h`, adding a tiny ridge (relative 1e-9 of its trace) if `h` is singular.
fn factor(h: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    cholesky(h).or_else(|| {
        let ridge = 1e-9 * (h[0][0] + h[1][1] + h[2][2]).max(1e-12);
        let mut r = *h;
        (0..3).for_each(|i| r[i][i] += ridge);
        cholesky(&r)
    })
}

impl Icp {
    /// The robust weight of a residual of norm `e` (step 4).
    fn weight(&self, e: f64) -> f64 {
        let k = self.options.kernel_scale_m;
        match self.options.kernel {
            RobustKernel::None => 1.0,
            RobustKernel::Huber => {
                if e <= k {
                    1.0
                } else {
                    k / e
                }
            }
            RobustKernel::Cauchy => 1.0 / (1.0 + (e / k) * (e / k)),
        }
    }

    /// Steps 2-4 at `pose` against the points of `nn` and their `normals`; `found` holds
    /// each scan point's last correspondence search.
    fn linearise<T: Nearest>(
        &self,
        nn: &T,
        normals: &[Option<[f64; 2]>],
        scan: &[[f64; 2]],
        pose: &Pose2,
        found: &mut [Correspondence],
    ) -> Normal {
        let max_d = self.options.max_correspondence_m;
        let max_d2 = max_d.powi(2);
        let radius = 2.0 * max_d;
        let (s, c) = pose.theta.sin_cos();
        let mut ne = Normal {
            h: [[0.0; 3]; 3],
            g: [0.0; 3],
            chi2: 0.0,
            rows: 0,
            inliers: 0,
        };
        // Where to search from for a scan point with no correspondence yet: the last
        // scan point's nearest (neighbours in a scan are near each other).
        let mut hint = 0;
        for (p, found) in scan.iter().zip(found.iter_mut()) {
            let r = [c * p[0] - s * p[1], s * p[0] + c * p[1]];
            let q = [r[0] + pose.x, r[1] + pose.y];
            let Some(j) = found.nearest(nn, q, max_d, max_d2, radius, hint) else {
                continue;
            };
            hint = j;
            ne.inliers += 1;
            let m = nn.points()[j];
            let d = [q[0] - m[0], q[1] - m[1]];
            let normal = match self.options.metric {
                IcpMetric::PointToLine => normals[j],
                IcpMetric::PointToPoint => None,
            };
            match normal {
                // Equation (2).
                Some(n) => {
                    let e = n[0] * d[0] + n[1] * d[1];
                    ne.add(
                        [n[0], n[1], -n[0] * r[1] + n[1] * r[0]],
                        e,
                        self.weight(e.abs()),
                    );
                }
                // Equation (1).
                None => {
                    let w = self.weight(d[0].hypot(d[1]));
                    ne.add([1.0, 0.0, -r[1]], d[0], w);
                    ne.add([0.0, 1.0, r[0]], d[1], w);
                }
            }
        }
        ne
    }

    /// Distance of the farthest scan point from the scan origin (for the trust region).
    fn scan_radius(&self, scan: &[[f64; 2]]) -> f64 {
        scan.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max)
    }

    fn validate(&self) -> Result<()> {
        crate::options::Options::validate(&self.options, "icp")
    }
}

impl ScanMatcher for Icp {
    type Target = IcpTarget;

    /// Score: fraction of scan points with a target point within `max_correspondence_m`
    /// at the final pose.
    fn match_scan(
        &self,
        target: &IcpTarget,
        scan: &[[f64; 2]],
        initial: &Pose2,
    ) -> Result<MatchResult> {
        self.match_with_prior(target, scan, initial, initial)
    }
}

impl Icp {
    /// ICP from `initial` with the prior (`prior_translation`, `prior_rotation`) centred on `prior` instead: a
    /// refinement that starts from a search result but is held toward a prediction.
    pub fn match_with_prior(
        &self,
        target: &IcpTarget,
        scan: &[[f64; 2]],
        initial: &Pose2,
        prior: &Pose2,
    ) -> Result<MatchResult> {
        match &target.index {
            Index::Fan(fan) => self.run(fan, &target.normals, scan, initial, prior),
            Index::Tree(tree, _) => self.run(tree, &target.normals, scan, initial, prior),
        }
    }

    /// [`match_with_prior`](Self::match_with_prior) against the points of `nn` and their
    /// line `normals`.
    fn run<T: Nearest>(
        &self,
        nn: &T,
        normals: &[Option<[f64; 2]>],
        scan: &[[f64; 2]],
        initial: &Pose2,
        prior: &Pose2,
    ) -> Result<MatchResult> {
        self.validate()?;
        finite_points("scan", scan)?;
        if scan.is_empty() {
            return Err(Error::EmptyScan { what: "scan" });
        }
        if !initial.is_finite() || !prior.is_finite() {
            return Err(Error::NonFinite {
                what: "initial pose",
            });
        }
        let o = &self.options;
        let centre = *prior;
        let mut pose = *initial;
        let radius = self.scan_radius(scan);
        let mut found = vec![Correspondence::UNKNOWN; scan.len()];
        let (mut iterations, mut converged) = (0, false);
        while iterations < o.max_iterations {
            let mut ne = self.linearise(nn, normals, scan, &pose, &mut found);
            if ne.rows < 3 {
                break;
            }
            let (wt, wr) = (o.prior_translation, o.prior_rotation);
            let prior = [
                pose.x - centre.x,
                pose.y - centre.y,
                wrap_angle(pose.theta - centre.theta),
            ];
            let pt = translation_prior(&ne.h, wt, o.prior_fade);
            for i in 0..2 {
                for j in 0..2 {
                    ne.h[i][j] += pt[i][j];
                    ne.g[i] += pt[i][j] * prior[j];
                }
            }
            ne.h[2][2] += wr;
            ne.g[2] += wr * prior[2];
            let Some(l) = factor(&ne.h) else { break };
            let mut d = solve(&l, [-ne.g[0], -ne.g[1], -ne.g[2]]);
            if !d.iter().all(|v| v.is_finite()) {
                return Err(Error::NonFinite {
                    what: "ICP update (coordinates too large?)",
                });
            }
            // A step may not carry points farther than half the correspondence distance
            // (a trust region: the linearisation only holds that far).
            let reach = 0.5 * o.max_correspondence_m;
            let moved = d[0].hypot(d[1]) + d[2].abs() * radius;
            if moved > reach {
                d.iter_mut().for_each(|v| *v *= reach / moved);
            }
            pose = Pose2::new(pose.x + d[0], pose.y + d[1], wrap_angle(pose.theta + d[2]));
            iterations += 1;
            if d[0].hypot(d[1]) < o.translation_tolerance_m && d[2].abs() < o.rotation_tolerance_rad
            {
                converged = true;
                break;
            }
        }
        // Step 7 at the final pose.
        let ne = self.linearise(nn, normals, scan, &pose, &mut found);
        let covariance = if ne.rows > 3 {
            factor(&ne.h).map(|l| {
                let sigma2 = ne.chi2 / (ne.rows - 3) as f64;
                let cols = [
                    solve(&l, [1.0, 0.0, 0.0]),
                    solve(&l, [0.0, 1.0, 0.0]),
                    solve(&l, [0.0, 0.0, 1.0]),
                ];
                let mut cov = [[0.0; 3]; 3];
                for (r, row) in cov.iter_mut().enumerate() {
                    for (c, v) in row.iter_mut().enumerate() {
                        *v = sigma2 * 0.5 * (cols[c][r] + cols[r][c]);
                    }
                }
                cov
            })
        } else {
            None
        };
        Ok(MatchResult {
            pose,
            score: ne.inliers as f64 / scan.len() as f64,
            iterations,
            converged,
            covariance,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::matching::search::scenes::{room, scan, Rng};
    use crate::scan::voxel_downsample;

    fn icp(metric: IcpMetric) -> Icp {
        Icp {
            options: IcpOptions {
                metric,
                ..Default::default()
            },
        }
    }

    #[test]
    fn the_translation_prior_fades_along_observed_directions() {
        // Without fading: w I.
        let h = [[50.0, 20.0, 0.0], [20.0, 10.0, 0.0], [0.0, 0.0, 1.0]];
        assert_eq!(translation_prior(&h, 10.0, 0.0), [[10.0, 0.0], [0.0, 10.0]]);
        // A corridor along (cos a, sin a): no information along it, 200 per m² across.
        for a in [0.0f64, 0.3, 1.2, -2.0, std::f64::consts::FRAC_PI_2] {
            let (u, n) = ([a.cos(), a.sin()], [-a.sin(), a.cos()]);
            let h = [
                [200.0 * n[0] * n[0], 200.0 * n[0] * n[1], 0.0],
                [200.0 * n[1] * n[0], 200.0 * n[1] * n[1], 0.0],
                [0.0, 0.0, 5.0],
            ];
            let p = translation_prior(&h, 10.0, 3.0);
            let along = |v: [f64; 2]| {
                let pv = [
                    p[0][0] * v[0] + p[0][1] * v[1],
                    p[1][0] * v[0] + p[1][1] * v[1],
                ];
                (pv[0] * v[0] + pv[1] * v[1], pv[0] * v[1] - pv[1] * v[0])
            };
            // Full weight along the axis, 10 * 3 / 203 across; both are eigenvectors.
            let (wa, ca) = along(u);
            let (wn, cn) = along(n);
            assert!(
                (wa - 10.0).abs() < 1e-9 && ca.abs() < 1e-9,
                "a {a}: {wa} {ca}"
            );
            assert!(
                (wn - 30.0 / 203.0).abs() < 1e-9 && cn.abs() < 1e-9,
                "a {a}: {wn} {cn}"
            );
            assert!((p[0][1] - p[1][0]).abs() < 1e-12);
        }
        // Isotropic information: isotropic prior of w * fade / (fade + λ).
        let p = translation_prior(
            &[[7.0, 0.0, 0.0], [0.0, 7.0, 0.0], [0.0, 0.0, 1.0]],
            10.0,
            3.0,
        );
        assert_eq!(p, [[3.0, 0.0], [0.0, 3.0]]);
    }

    #[test]
    fn a_faded_prior_still_pins_a_corridor_s_axis() {
        // A featureless corridor: the scan fixes y and the heading, not x. From a guess
        // 0.2 m off along the axis and 0.1 m across, with the prior on the guess: x stays
        // at the guess (the faded prior keeps its full weight there) and y is the truth's.
        let world = crate::matching::search::scenes::corridor();
        let target = IcpTarget::new(
            &scan(&world, &Pose2::IDENTITY, 720, 15.0),
            DEFAULT_NEIGHBOURS,
        )
        .unwrap();
        let truth = Pose2::new(0.0, 0.3, 0.02);
        let points = scan(&world, &truth, 720, 15.0);
        let initial = Pose2::new(0.2, 0.2, 0.0);
        let icp = Icp {
            options: IcpOptions {
                prior_translation: 10.0,
                prior_rotation: 1.0,
                prior_fade: 3.0,
                ..Default::default()
            },
        };
        let r = icp.match_scan(&target, &points, &initial).unwrap();
        assert!((r.pose.x - initial.x).abs() < 0.01, "{:?}", r.pose);
        assert!(
            (r.pose.y - truth.y).abs() < 0.005 && (r.pose.theta - truth.theta).abs() < 0.002,
            "{:?}",
            r.pose
        );
    }

    #[test]
    fn kept_correspondences_equal_fresh_searches() {
        // Random walks of a scan point over each point set, in steps from 0.1 mm to 20 cm,
        // every 7th step snapped to a 5 cm grid (exact ties on the grid case): at every step
        // the kept correspondence is what a fresh search bounded by max_d finds.
        // Over k-d trees and fans (scans in sensor order).
        fn walks<T: Nearest>(nn: &T, rng: &mut Rng, counts: &mut (usize, usize)) {
            for max_d in [0.05, 0.3, 1.0] {
                for _ in 0..10 {
                    let mut c = Correspondence::UNKNOWN;
                    let mut q = [rng.uniform(-5.0, 5.0), rng.uniform(-3.0, 3.0)];
                    for step in 0..60 {
                        let scale = 10f64.powf(rng.uniform(-4.0, -0.7));
                        q = [q[0] + scale * rng.gaussian(), q[1] + scale * rng.gaussian()];
                        if step % 7 == 6 {
                            q = [(q[0] / 0.05).round() * 0.05, (q[1] / 0.05).round() * 0.05];
                        }
                        let before = c.q;
                        let hint = (rng.next() * nn.points().len() as f64) as usize;
                        let got = c.nearest(nn, q, max_d, max_d * max_d, 2.0 * max_d, hint);
                        if c.q == before {
                            counts.1 += 1
                        } else {
                            counts.0 += 1
                        }
                        let [fresh] = nn.nearest_n::<1>(q, max_d * max_d, 0);
                        assert_eq!(
                            got,
                            fresh.is_some().then_some(fresh.slot as usize),
                            "q = {q:?}, max_d = {max_d}"
                        );
                    }
                }
            }
        }
        let mut rng = Rng(80);
        let (mut trees, mut fans) = ((0, 0), (0, 0));
        for points in nearest::tests::point_sets()
            .into_iter()
            .chain(nearest::tests::fans())
        {
            walks(&KdTree2::new(&points), &mut rng, &mut trees);
            if let Some(fan) = Fan::new(&points) {
                walks(&fan, &mut rng, &mut fans);
            }
        }
        for (searched, kept) in [trees, fans] {
            assert!(
                kept > 1000 && searched > 1000,
                "kept {kept}, searched {searched}: both paths tested"
            );
        }
    }

    /// A target extended by new points (some among the old ones' order, some after) has
    /// the lines, to the bit, of one built afresh: random points, points on a 5 cm
    /// lattice (many exactly equal distances), and far sparse ones, several rounds.
    #[test]
    fn extended_targets_equal_fresh_ones() {
        let mut rng = Rng(12);
        for case in 0..6 {
            let point = |rng: &mut Rng| {
                let p = [rng.uniform(-4.0, 4.0), rng.uniform(-3.0, 3.0)];
                match case % 3 {
                    0 => p,
                    1 => [(p[0] / 0.05).round() * 0.05, (p[1] / 0.05).round() * 0.05],
                    _ => [p[0] * 8.0, p[1] * 8.0],
                }
            };
            let neighbours = [5, 3, 9][case % 3];
            let (mut near, mut far): (Vec<[f64; 2]>, Vec<[f64; 2]>) = (
                (0..300).map(|_| point(&mut rng)).collect(),
                (0..40).map(|_| point(&mut rng)).collect(),
            );
            let all = |near: &[[f64; 2]], far: &[[f64; 2]]| [near, far].concat();
            let mut target = IcpTarget::new(&all(&near, &far), neighbours).unwrap();
            for _ in 0..5 {
                let (on, of) = (near.len(), far.len());
                near.extend((0..25).map(|_| point(&mut rng)));
                far.extend((0..3).map(|_| point(&mut rng)));
                let points = all(&near, &far);
                let n = near.len();
                let extended = target
                    .extended(&points, neighbours, |i| match i {
                        _ if i < on => Some(i),
                        _ if i >= n && i < n + of => Some(on + i - n),
                        _ => None,
                    })
                    .unwrap();
                let fresh = IcpTarget::new(&points, neighbours).unwrap();
                assert_eq!(extended.points(), fresh.points());
                for i in 0..points.len() {
                    let (a, b) = (extended.normal(i), fresh.normal(i));
                    assert_eq!(
                        a.map(|v| v.map(f64::to_bits)),
                        b.map(|v| v.map(f64::to_bits)),
                        "case {case}, point {i}"
                    );
                }
                assert_eq!(extended.kth_d2, fresh.kth_d2);
                target = extended;
            }
        }
    }

    /// The target of `points` on a k-d tree, even if they are a scan in sensor order.
    fn tree_target(points: &[[f64; 2]], neighbours: usize) -> IcpTarget {
        IcpTarget::with_index(points, neighbours, Index::tree(points))
    }

    #[test]
    fn scan_ordered_targets_have_the_tree_s_lines() {
        // Every scan of the fan cases, each neighbour count, both ways of searching: the
        // same line at every point, bit for bit (same neighbours in the same order).
        for points in nearest::tests::fans() {
            for k in [2, 3, 5, 8, 12] {
                let fan = IcpTarget::new(&points, k).unwrap();
                assert!(fan.scan_ordered());
                let tree = tree_target(&points, k);
                assert!(!tree.scan_ordered());
                for i in 0..points.len() {
                    assert_eq!(fan.normal(i), tree.normal(i), "k = {k}, point {i}");
                }
            }
        }
        // Not in order: the tree.
        let scan = &nearest::tests::fans()[0];
        let shuffled: Vec<[f64; 2]> = scan
            .iter()
            .step_by(7)
            .chain(scan.iter().skip(3).step_by(7))
            .copied()
            .collect();
        assert!(!IcpTarget::new(&shuffled, DEFAULT_NEIGHBOURS)
            .unwrap()
            .scan_ordered());
    }

    #[test]
    fn scan_ordered_targets_match_as_the_tree_does() {
        // Noisy scans of the room with whole-centimetre ranges, matched from the identity
        // against a scan-ordered target and the same points on a tree: identical results.
        let world = room();
        let mut rng = Rng(81);
        let cm = |p: &[[f64; 2]]| -> Vec<[f64; 2]> {
            p.iter()
                .map(|p| {
                    let (r, a) = ((p[0].hypot(p[1]) * 100.0).round() / 100.0, p[1].atan2(p[0]));
                    [r * a.cos(), r * a.sin()]
                })
                .collect()
        };
        let points = cm(&jitter(
            &mut rng,
            &scan(&world, &Pose2::IDENTITY, 360, 20.0),
            0.01,
        ));
        let (fan, tree) = (
            IcpTarget::new(&points, DEFAULT_NEIGHBOURS).unwrap(),
            tree_target(&points, DEFAULT_NEIGHBOURS),
        );
        assert!(fan.scan_ordered());
        for metric in [IcpMetric::PointToLine, IcpMetric::PointToPoint] {
            for truth in random_cases(5) {
                let s = cm(&jitter(&mut rng, &scan(&world, &truth, 360, 20.0), 0.01));
                let m = icp(metric);
                assert_eq!(
                    m.match_scan(&fan, &s, &Pose2::IDENTITY).unwrap(),
                    m.match_scan(&tree, &s, &Pose2::IDENTITY).unwrap()
                );
            }
        }
    }

    #[test]
    fn pca_normals_of_lines() {
        let t = IcpTarget::new(
            &[
                [0.0, 1.0],
                [1.0, 1.0],
                [2.0, 1.0],
                [3.0, 1.0],
                [4.0, 1.0],
                [5.0, 1.0],
            ],
            3,
        )
        .unwrap();
        for i in 0..6 {
            let n = t.normal(i).unwrap();
            assert!(
                n[0].abs() < 1e-12 && (n[1].abs() - 1.0).abs() < 1e-12,
                "{n:?}"
            );
        }
        let diag: Vec<[f64; 2]> = (0..10).map(|i| [i as f64, 2.0 * i as f64]).collect();
        let t = IcpTarget::new(&diag, 5).unwrap();
        let n = t.normal(4).unwrap();
        assert!((n[0] * 1.0 + n[1] * 2.0).abs() < 1e-12 && (n[0].hypot(n[1]) - 1.0).abs() < 1e-12);
        let t = IcpTarget::new(&[[1.0, 1.0], [1.0, 1.0]], 5).unwrap();
        assert_eq!(t.normal(0), None);
        assert_eq!(t.normal(5), None);
    }

    #[test]
    fn cholesky_solves_and_inverts() {
        let a = [[4.0, 2.0, 0.6], [2.0, 5.0, 1.0], [0.6, 1.0, 3.0]];
        let l = cholesky(&a).unwrap();
        let x = solve(&l, [1.0, 2.0, 3.0]);
        for r in 0..3 {
            let ax: f64 = (0..3).map(|c| a[r][c] * x[c]).sum();
            assert!((ax - [1.0, 2.0, 3.0][r]).abs() < 1e-12);
        }
        assert!(cholesky(&[[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]).is_none());
        assert!(factor(&[[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]).is_some());
    }

    #[test]
    fn point_to_point_one_step_on_exact_pairs() {
        // Three points moved by a pure translation: one Gauss-Newton step is exact.
        let target = IcpTarget::new(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], 2).unwrap();
        let scan = [[-0.1, -0.05], [0.9, -0.05], [-0.1, 0.95]];
        let m = Icp {
            options: IcpOptions {
                metric: IcpMetric::PointToPoint,
                kernel: RobustKernel::None,
                ..Default::default()
            },
        };
        let r = m.match_scan(&target, &scan, &Pose2::IDENTITY).unwrap();
        assert!(
            (r.pose.x - 0.1).abs() < 1e-12
                && (r.pose.y - 0.05).abs() < 1e-12
                && r.pose.theta.abs() < 1e-12,
            "{:?}",
            r.pose
        );
        assert!(r.converged && r.score == 1.0);
        assert!(r.iterations <= 3);
    }

    /// 50 random poses within ±0.3 m and ±8 degrees of the initial guess (identity).
    fn random_cases(seed: u64) -> Vec<Pose2> {
        let mut rng = Rng(seed);
        (0..50)
            .map(|_| {
                Pose2::new(
                    rng.uniform(-0.3, 0.3),
                    rng.uniform(-0.3, 0.3),
                    rng.uniform(-8f64.to_radians(), 8f64.to_radians()),
                )
            })
            .collect()
    }

    #[test]
    fn point_to_line_recovers_fifty_poses_noise_free() {
        // Target: a scan from the origin; scan: a new scan from the true pose (different
        // samples of the same walls). Tolerance: 1 mm and 0.05 degrees.
        let world = room();
        let target = IcpTarget::new(
            &scan(&world, &Pose2::IDENTITY, 720, 20.0),
            DEFAULT_NEIGHBOURS,
        )
        .unwrap();
        let m = icp(IcpMetric::PointToLine);
        for (case, truth) in random_cases(1).into_iter().enumerate() {
            let s = scan(&world, &truth, 720, 20.0);
            let r = m.match_scan(&target, &s, &Pose2::IDENTITY).unwrap();
            let (ex, ey, et) = (
                r.pose.x - truth.x,
                r.pose.y - truth.y,
                wrap_angle(r.pose.theta - truth.theta),
            );
            assert!(
                ex.hypot(ey) < 1e-3 && et.abs() < 0.05f64.to_radians(),
                "case {case}: {:?} vs {truth:?}",
                r.pose
            );
            assert!(r.converged, "case {case}");
            assert!(r.score > 0.9, "case {case}: {}", r.score);
            let cov = r.covariance.unwrap();
            assert!(cov[0][0] > 0.0 && cov[1][1] > 0.0 && cov[2][2] > 0.0);
        }
    }

    #[test]
    fn point_to_point_recovers_fifty_poses_noise_free() {
        // Point-to-point is exact when the scan holds the target's own points (moved): the
        // target scan, voxel-filtered at 10 cm, seen from the true pose. (Unfiltered, the
        // 1 cm spacing of near returns lets nearest neighbours lock onto the wrong
        // neighbour: up to 9 mm / 0.44 deg off here; point-to-line has no such problem.)
        // Tolerance: 1 mm, 0.05 degrees.
        let world = room();
        let points = voxel_downsample(&scan(&world, &Pose2::IDENTITY, 720, 20.0), 0.1).unwrap();
        let target = IcpTarget::new(&points, DEFAULT_NEIGHBOURS).unwrap();
        let m = icp(IcpMetric::PointToPoint);
        for (case, truth) in random_cases(2).into_iter().enumerate() {
            let s = truth.inverse().transform_points(&points);
            let r = m.match_scan(&target, &s, &Pose2::IDENTITY).unwrap();
            let (ex, ey, et) = (
                r.pose.x - truth.x,
                r.pose.y - truth.y,
                wrap_angle(r.pose.theta - truth.theta),
            );
            assert!(
                ex.hypot(ey) < 1e-3 && et.abs() < 0.05f64.to_radians(),
                "case {case}: {:?} vs {truth:?}",
                r.pose
            );
            assert!(r.converged && r.score == 1.0, "case {case}");
        }
    }

    /// Adds Gaussian noise of `sd` metres along each point's range.
    fn jitter(rng: &mut Rng, points: &[[f64; 2]], sd: f64) -> Vec<[f64; 2]> {
        points
            .iter()
            .map(|p| {
                let r = p[0].hypot(p[1]);
                let k = (r + sd * rng.gaussian()) / r;
                [p[0] * k, p[1] * k]
            })
            .collect()
    }

    #[test]
    fn point_to_line_within_millimetres_with_one_centimetre_noise() {
        // 1 cm range noise on both scans, new samples from each pose. Tolerance: 3 mm, 0.1 degrees.
        let world = room();
        let mut rng = Rng(9);
        let target = IcpTarget::new(
            &jitter(&mut rng, &scan(&world, &Pose2::IDENTITY, 720, 20.0), 0.01),
            DEFAULT_NEIGHBOURS,
        )
        .unwrap();
        let m = icp(IcpMetric::PointToLine);
        for (case, truth) in random_cases(3).into_iter().enumerate() {
            let s = jitter(&mut rng, &scan(&world, &truth, 720, 20.0), 0.01);
            let r = m.match_scan(&target, &s, &Pose2::IDENTITY).unwrap();
            let (ex, ey, et) = (
                r.pose.x - truth.x,
                r.pose.y - truth.y,
                wrap_angle(r.pose.theta - truth.theta),
            );
            assert!(
                ex.hypot(ey) < 3e-3 && et.abs() < 0.1f64.to_radians(),
                "case {case}: {:?} vs {truth:?}",
                r.pose
            );
        }
    }

    #[test]
    fn point_to_point_within_millimetres_with_one_centimetre_noise() {
        // The voxel-filtered target and scan of the same points, each with its own 1 cm range
        // noise; Huber kernel (the redescending Cauchy can stall in a local minimum from
        // 0.3 m away). Tolerance: 3 mm, 0.05 degrees.
        let world = room();
        let mut rng = Rng(10);
        let points = voxel_downsample(&scan(&world, &Pose2::IDENTITY, 720, 20.0), 0.1).unwrap();
        let target = IcpTarget::new(&jitter(&mut rng, &points, 0.01), DEFAULT_NEIGHBOURS).unwrap();
        let m = Icp {
            options: IcpOptions {
                metric: IcpMetric::PointToPoint,
                kernel: RobustKernel::Huber,
                ..Default::default()
            },
        };
        for (case, truth) in random_cases(4).into_iter().enumerate() {
            let s = truth
                .inverse()
                .transform_points(&jitter(&mut rng, &points, 0.01));
            let r = m.match_scan(&target, &s, &Pose2::IDENTITY).unwrap();
            let (ex, ey, et) = (
                r.pose.x - truth.x,
                r.pose.y - truth.y,
                wrap_angle(r.pose.theta - truth.theta),
            );
            assert!(
                ex.hypot(ey) < 3e-3 && et.abs() < 0.05f64.to_radians(),
                "case {case}: {:?} vs {truth:?}",
                r.pose
            );
        }
    }

    #[test]
    fn corridor_is_degenerate_but_does_not_fail() {
        // Two parallel walls: point-to-line cannot see motion along them. No error, no
        // NaN, the across-corridor offset is found, and the covariance says x is unknown.
        let walls: Vec<[f64; 2]> = (0..200)
            .flat_map(|i| {
                [
                    [-5.0 + i as f64 * 0.05, -1.0],
                    [-5.0 + i as f64 * 0.05, 1.0],
                ]
            })
            .collect();
        let target = IcpTarget::new(&walls, DEFAULT_NEIGHBOURS).unwrap();
        // Moved by 0.1 m across, with ±1 mm alternating so the residual variance is not zero.
        let s: Vec<[f64; 2]> = walls
            .iter()
            .filter(|p| p[0].abs() < 3.0)
            .enumerate()
            .map(|(i, p)| [p[0], p[1] - 0.1 + if i % 4 < 2 { 1e-3 } else { -1e-3 }])
            .collect();
        let r = icp(IcpMetric::PointToLine)
            .match_scan(&target, &s, &Pose2::IDENTITY)
            .unwrap();
        assert!(r.pose.is_finite());
        assert!(
            (r.pose.y - 0.1).abs() < 1e-4 && r.pose.x == 0.0,
            "{:?}",
            r.pose
        );
        let cov = r.covariance.unwrap();
        assert!(cov[1][1] > 0.0 && cov[0][0] > 1e3 * cov[1][1], "{cov:?}");
    }

    #[test]
    fn duplicate_target_points_are_fine() {
        // Many copies of a few points: no panic; lines where neighbours differ, none where they coincide.
        let mut pts = vec![[0.0, 0.0]; 500];
        pts.extend(vec![[1.0, 0.0]; 500]);
        let target = IcpTarget::new(&pts, DEFAULT_NEIGHBOURS).unwrap();
        assert_eq!(target.normal(0), None);
        let r = Icp::default()
            .match_scan(&target, &[[0.05, 0.02], [1.05, 0.02]], &Pose2::IDENTITY)
            .unwrap();
        assert!(
            r.pose.is_finite() && (r.pose.x + 0.05).abs() < 1e-6 && (r.pose.y + 0.02).abs() < 1e-6,
            "{:?}",
            r.pose
        );
    }

    #[test]
    fn far_scan_has_no_correspondences() {
        let target = IcpTarget::new(&[[0.0, 0.0], [1.0, 0.0]], 2).unwrap();
        let r = Icp::default()
            .match_scan(&target, &[[100.0, 100.0]], &Pose2::IDENTITY)
            .unwrap();
        assert_eq!(
            (r.score, r.iterations, r.converged, r.covariance),
            (0.0, 0, false, None)
        );
        assert_eq!(r.pose, Pose2::IDENTITY);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let p = [[0.0, 0.0], [1.0, 0.0]];
        assert!(matches!(
            IcpTarget::new(&[], 5),
            Err(Error::EmptyScan { .. })
        ));
        assert!(matches!(
            IcpTarget::new(&[[f64::NAN, 0.0]], 5),
            Err(Error::NonFinite { .. })
        ));
        assert!(matches!(
            IcpTarget::new(&p, 1),
            Err(Error::InvalidParameter { .. })
        ));
        let target = IcpTarget::new(&p, 2).unwrap();
        let m = Icp::default();
        assert!(matches!(
            m.match_scan(&target, &[], &Pose2::IDENTITY),
            Err(Error::EmptyScan { .. })
        ));
        assert!(matches!(
            m.match_scan(&target, &[[0.0, f64::NAN]], &Pose2::IDENTITY),
            Err(Error::NonFinite { .. })
        ));
        assert!(m
            .match_scan(&target, &p, &Pose2::new(f64::NAN, 0.0, 0.0))
            .is_err());
        for o in [
            IcpOptions {
                kernel_scale_m: 0.0,
                ..Default::default()
            },
            IcpOptions {
                max_correspondence_m: -1.0,
                ..Default::default()
            },
            IcpOptions {
                translation_tolerance_m: f64::NAN,
                ..Default::default()
            },
            IcpOptions {
                rotation_tolerance_rad: 0.0,
                ..Default::default()
            },
        ] {
            assert!(matches!(
                Icp { options: o }.match_scan(&target, &p, &Pose2::IDENTITY),
                Err(Error::InvalidOption { .. })
            ));
        }
        let r = Icp {
            options: IcpOptions {
                max_iterations: 0,
                ..Default::default()
            },
        }
        .match_scan(&target, &p, &Pose2::IDENTITY)
        .unwrap();
        assert_eq!((r.iterations, r.converged), (0, false));
    }
}
