//! Step 1: the target, its nearest-point index, and each target point's line (PCA of
//! its nearest target points).

use super::nearest::{Fan, KdTree2, Nearest};
use crate::error::{finite_points, Error, Result};

/// Neighbours used for the target's lines by default (Censi uses the 2 closest; we fit 5).
pub const DEFAULT_NEIGHBOURS: usize = 5;

/// The target scan, indexed, with a line normal per point.
pub struct IcpTarget {
    /// The points in the caller's order.
    points: Vec<[f64; 2]>,
    pub(super) index: Index,
    /// The line normal of each slot (the index's order, next to its points).
    pub(super) normals: Vec<Option<[f64; 2]>>,
    /// Points each line is fitted to, and per slot the squared distance of the farthest
    /// of them (see [`IcpTarget::extended`]).
    k: usize,
    pub(super) kth_d2: Vec<f64>,
}

/// Where nearest target points are searched: along the scan if its points are in
/// angular order (their slots are their indices), else in a k-d tree.
pub(super) enum Index {
    Fan(Fan),
    /// The tree, and the slot of each point (caller's order).
    Tree(KdTree2, Vec<u32>),
}

impl Index {
    pub(super) fn tree(points: &[[f64; 2]]) -> Index {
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
    pub(super) fn with_index(points: &[[f64; 2]], neighbours: usize, index: Index) -> IcpTarget {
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
