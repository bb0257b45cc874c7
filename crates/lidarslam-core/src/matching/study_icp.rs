//! The study's "ICP" (Section III.B and equation (1) of the seed study), faithful.
//!
//! Steps, as the study gives them:
//! 1. For each point of the current scan, find its nearest neighbour in the previous
//!    scan (a k-d tree here) and keep the vector from the point to that neighbour.
//! 2. Build a histogram of those vectors and keep the five most populated bins
//!    ("the top five sets of plural data": 复数 reads both "plural" and "complex
//!    number", i.e. the vectors were kept as complex numbers and counted by value).
//! 3. Equation (1): CurrPos = PrePos + (Σ_{i=1..n} Vector_i) / n, n = 5, the mean of
//!    those five vectors.
//!
//! Interpretations, also in README: a bin is a square of `bin_size` metres (the
//! resolution's cell: vectors between rasterized points fall on that lattice, so
//! the histogram counts equal vectors as the study's did); a bin's vector is the
//! mean of the vectors in it; the five bins are averaged without weights, as
//! equation (1) reads; ties between equally full bins go to the smaller bin index.
//! One pass, not iterated: the study describes a single nearest-neighbour step.
//! Translation only; the scan is rotated by the initial guess's heading.

use std::collections::HashMap;

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::error::{finite_points, positive, Error, Result};
use crate::geometry::Pose2;
use crate::matching::{MatchResult, ScanMatcher};

/// Options of the study's ICP.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StudyIcpOptions {
    /// Histogram bin width, metres (the inverse of the resolution).
    pub bin_size: f64,
    /// How many of the most populated bins are averaged (the study: 5).
    pub top_bins: usize,
}

impl Default for StudyIcpOptions {
    fn default() -> Self {
        StudyIcpOptions {
            bin_size: 0.01,
            top_bins: 5,
        }
    }
}

/// The previous scan, indexed for nearest-neighbour queries.
pub struct StudyIcpTarget {
    points: Vec<[f64; 2]>,
    tree: ImmutableKdTree<f64, 2>,
}

impl StudyIcpTarget {
    pub fn new(points: &[[f64; 2]]) -> Result<StudyIcpTarget> {
        finite_points("previous scan", points)?;
        if points.is_empty() {
            return Err(Error::EmptyScan {
                what: "previous scan",
            });
        }
        let tree =
            ImmutableKdTree::new_from_slice(points).map_err(|e| Error::InvalidParameter {
                name: "previous scan",
                reason: format!("k-d tree: {e:?}"),
            })?;
        Ok(StudyIcpTarget {
            points: points.to_vec(),
            tree,
        })
    }
}

/// The study's ICP matcher.
#[derive(Clone, Copy, Debug, Default)]
pub struct StudyIcp {
    pub options: StudyIcpOptions,
}

impl ScanMatcher for StudyIcp {
    type Target = StudyIcpTarget;

    /// Score: the fraction of the scan's vectors that fell into the averaged bins.
    fn match_scan(
        &self,
        target: &StudyIcpTarget,
        scan: &[[f64; 2]],
        initial: &Pose2,
    ) -> Result<MatchResult> {
        let bin = positive("bin_size", self.options.bin_size)?;
        if self.options.top_bins == 0 {
            return Err(Error::InvalidParameter {
                name: "top_bins",
                reason: "must be at least 1".into(),
            });
        }
        finite_points("current scan", scan)?;
        if scan.is_empty() {
            return Err(Error::EmptyScan {
                what: "current scan",
            });
        }
        if !initial.is_finite() {
            return Err(Error::NonFinite {
                what: "initial pose",
            });
        }
        // Step 1: vector from each (guess-transformed) current point to its nearest previous point.
        let moved = initial.transform_points(scan);
        // Step 2: histogram of the vectors, keyed by bin; each bin keeps its count and sum.
        let mut bins: HashMap<(i64, i64), (usize, f64, f64)> = HashMap::new();
        for p in &moved {
            let nn = target
                .tree
                .query(p)
                .nearest_one::<SquaredEuclidean<f64>>()
                .execute();
            let q = target.points[nn.item as usize];
            let v = [q[0] - p[0], q[1] - p[1]];
            let key = ((v[0] / bin).floor() as i64, (v[1] / bin).floor() as i64);
            let e = bins.entry(key).or_insert((0, 0.0, 0.0));
            *e = (e.0 + 1, e.1 + v[0], e.2 + v[1]);
        }
        let mut ranked: Vec<((i64, i64), (usize, f64, f64))> = bins.into_iter().collect();
        ranked.sort_unstable_by(|a, b| b.1 .0.cmp(&a.1 .0).then(a.0.cmp(&b.0)));
        ranked.truncate(self.options.top_bins);
        // Step 3, equation (1): the mean of the top bins' vectors.
        let n = ranked.len() as f64;
        let (mut sx, mut sy, mut used) = (0.0, 0.0, 0usize);
        for (_, (count, vx, vy)) in &ranked {
            sx += vx / *count as f64;
            sy += vy / *count as f64;
            used += count;
        }
        Ok(MatchResult {
            pose: Pose2::new(initial.x + sx / n, initial.y + sy / n, initial.theta),
            score: used as f64 / scan.len() as f64,
            iterations: 1,
            converged: true,
            covariance: None,
        })
    }
}

/// Convenience: matches the current scan against the previous one.
pub fn study_icp(
    opts: &StudyIcpOptions,
    previous: &[[f64; 2]],
    current: &[[f64; 2]],
    initial: &Pose2,
) -> Result<MatchResult> {
    StudyIcp { options: *opts }.match_scan(&StudyIcpTarget::new(previous)?, current, initial)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_histogram() {
        // Previous: three points; current: the same shifted by (-0.1, 0) except an outlier.
        let prev = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [0.0, 5.0]];
        let cur = [[-0.125, 0.0], [0.875, 0.0], [1.875, 0.0], [0.0, 4.0]];
        // Vectors: (0.125, 0) three times and (0, 1) once. Two bins; both averaged (n = 2
        // since only two bins exist): ((0.125, 0) + (0, 1)) / 2 with top_bins = 5.
        let r = study_icp(
            &StudyIcpOptions {
                bin_size: 0.01,
                top_bins: 5,
            },
            &prev,
            &cur,
            &Pose2::IDENTITY,
        )
        .unwrap();
        assert!(
            (r.pose.x - 0.0625).abs() < 1e-12 && (r.pose.y - 0.5).abs() < 1e-12,
            "{:?}",
            r.pose
        );
        assert!((r.score - 1.0).abs() < 1e-12);
        // With one bin only the most populated vector counts.
        let r = study_icp(
            &StudyIcpOptions {
                bin_size: 0.01,
                top_bins: 1,
            },
            &prev,
            &cur,
            &Pose2::IDENTITY,
        )
        .unwrap();
        assert!((r.pose.x - 0.125).abs() < 1e-12 && r.pose.y.abs() < 1e-12);
        assert!((r.score - 0.75).abs() < 1e-12);
    }

    #[test]
    fn recovers_small_shift_of_a_dense_scan() {
        // Dense wall points: a shift much smaller than the point spacing is recovered exactly.
        let prev: Vec<[f64; 2]> = (0..200)
            .flat_map(|k| {
                let t = k as f64 * 0.05;
                [
                    [t - 5.0, -2.0],
                    [t - 5.0, 3.0],
                    [-5.0, t / 2.0 - 2.0],
                    [5.0, t / 2.0 - 2.0],
                ]
            })
            .collect();
        let d = [0.013, -0.007];
        let cur: Vec<[f64; 2]> = prev.iter().map(|p| [p[0] - d[0], p[1] - d[1]]).collect();
        let r = study_icp(&StudyIcpOptions::default(), &prev, &cur, &Pose2::IDENTITY).unwrap();
        assert!(
            (r.pose.x - d[0]).abs() < 1e-9 && (r.pose.y - d[1]).abs() < 1e-9,
            "{:?}",
            r.pose
        );
    }

    #[test]
    fn bad_inputs_are_errors() {
        let p = [[0.0, 0.0]];
        assert!(StudyIcpTarget::new(&[]).is_err());
        let o = StudyIcpOptions::default();
        assert!(study_icp(&o, &p, &[], &Pose2::IDENTITY).is_err());
        assert!(study_icp(&o, &p, &[[f64::INFINITY, 0.0]], &Pose2::IDENTITY).is_err());
        assert!(study_icp(
            &StudyIcpOptions { top_bins: 0, ..o },
            &p,
            &p,
            &Pose2::IDENTITY
        )
        .is_err());
        assert!(study_icp(
            &StudyIcpOptions { bin_size: 0.0, ..o },
            &p,
            &p,
            &Pose2::IDENTITY
        )
        .is_err());
    }
}
