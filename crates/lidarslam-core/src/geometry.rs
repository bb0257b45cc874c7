//! SE(2): planar rigid transforms.
//!
//! A [`Pose2`] `(x, y, theta)` maps a point `p` of its own frame to
//! `R(theta) p + (x, y)` in the parent frame. `a.compose(&b)` is `a * b`
//! (first `b`, then `a`), so the pose of frame `c` in the world is
//! `world_T_b.compose(&b_T_c)`.

use std::f64::consts::PI;

/// A planar rigid transform / robot pose: translation in metres, heading in radians.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

/// Is `p` (a return in its robot's frame) within `range2` (a squared range) of the
/// origin? The grids' test of what enters them: at the range itself a return is in.
#[inline]
pub fn within(p: &[f64; 2], range2: f64) -> bool {
    p[0] * p[0] + p[1] * p[1] <= range2
}

/// The mean of `points`, `None` if there are none.
pub fn centroid(points: impl IntoIterator<Item = [f64; 2]>) -> Option<[f64; 2]> {
    let (mut sum, mut n) = ([0.0, 0.0], 0usize);
    for p in points {
        sum = [sum[0] + p[0], sum[1] + p[1]];
        n += 1;
    }
    (n > 0).then(|| [sum[0] / n as f64, sum[1] / n as f64])
}

/// Wraps an angle to `[-pi, pi)`.
pub fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    // rem_euclid can return 2*pi for tiny negative inputs through rounding.
    if w >= PI {
        w - 2.0 * PI
    } else {
        w
    }
}

impl Pose2 {
    pub const IDENTITY: Pose2 = Pose2 {
        x: 0.0,
        y: 0.0,
        theta: 0.0,
    };

    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Pose2 { x, y, theta }
    }

    /// `self * other`: the pose `other`, given in the frame of `self`, expressed in `self`'s parent.
    pub fn compose(&self, other: &Pose2) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        Pose2 {
            x: self.x + c * other.x - s * other.y,
            y: self.y + s * other.x + c * other.y,
            theta: wrap_angle(self.theta + other.theta),
        }
    }

    /// The inverse transform: `p.compose(&p.inverse())` is the identity.
    pub fn inverse(&self) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        Pose2 {
            x: -c * self.x - s * self.y,
            y: s * self.x - c * self.y,
            theta: wrap_angle(-self.theta),
        }
    }

    /// `self^-1 * other`: the pose of `other` seen from `self`.
    pub fn between(&self, other: &Pose2) -> Pose2 {
        self.inverse().compose(other)
    }

    /// Maps a point of this frame into the parent frame.
    pub fn transform_point(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.theta.sin_cos();
        [self.x + c * p[0] - s * p[1], self.y + s * p[0] + c * p[1]]
    }

    /// Maps all points of this frame into the parent frame.
    pub fn transform_points(&self, points: &[[f64; 2]]) -> Vec<[f64; 2]> {
        let (s, c) = self.theta.sin_cos();
        points
            .iter()
            .map(|p| [self.x + c * p[0] - s * p[1], self.y + s * p[0] + c * p[1]])
            .collect()
    }

    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.theta.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: &Pose2, b: &Pose2, tol: f64) -> bool {
        (a.x - b.x).abs() < tol
            && (a.y - b.y).abs() < tol
            && wrap_angle(a.theta - b.theta).abs() < tol
    }

    fn pose() -> impl Strategy<Value = Pose2> {
        (-50.0..50.0f64, -50.0..50.0f64, -PI..PI).prop_map(|(x, y, t)| Pose2::new(x, y, t))
    }

    #[test]
    fn wrap_angle_range() {
        assert_eq!(wrap_angle(PI), -PI);
        assert_eq!(wrap_angle(-PI), -PI);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-15);
        assert_eq!(wrap_angle(0.25), 0.25);
        assert!(wrap_angle(-1e-18) < PI);
    }

    #[test]
    fn quarter_turn_moves_x_to_y() {
        let p = Pose2::new(1.0, 2.0, PI / 2.0);
        let q = p.transform_point([1.0, 0.0]);
        assert!((q[0] - 1.0).abs() < 1e-15 && (q[1] - 3.0).abs() < 1e-15);
    }

    proptest! {
        // A fixed seed: every run tries the same poses (tests are exact and seeded).
        #![proptest_config(ProptestConfig {
            rng_seed: proptest::test_runner::RngSeed::Fixed(7),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        #[test]
        fn inverse_is_identity(a in pose()) {
            prop_assert!(close(&a.compose(&a.inverse()), &Pose2::IDENTITY, 1e-9));
            prop_assert!(close(&a.inverse().compose(&a), &Pose2::IDENTITY, 1e-9));
        }

        #[test]
        fn compose_is_associative(a in pose(), b in pose(), c in pose()) {
            prop_assert!(close(&a.compose(&b).compose(&c), &a.compose(&b.compose(&c)), 1e-8));
        }

        #[test]
        fn between_recovers_relative(a in pose(), b in pose()) {
            prop_assert!(close(&a.compose(&a.between(&b)), &b, 1e-8));
        }

        #[test]
        fn transform_matches_compose(a in pose(), x in -10.0..10.0f64, y in -10.0..10.0f64) {
            let p = a.transform_point([x, y]);
            let q = a.compose(&Pose2::new(x, y, 0.0));
            prop_assert!((p[0] - q.x).abs() < 1e-9 && (p[1] - q.y).abs() < 1e-9);
        }
    }
}
