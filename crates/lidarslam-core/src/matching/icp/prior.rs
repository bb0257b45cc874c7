//! The prior toward the prediction (see [`IcpOptions::prior_translation`] and
//! [`IcpOptions::prior_fade`]), added to each iteration's normal equations.
//!
//! [`IcpOptions::prior_translation`]: super::IcpOptions::prior_translation
//! [`IcpOptions::prior_fade`]: super::IcpOptions::prior_fade

use crate::geometry::{wrap_angle, Pose2};

/// Adds the prior centred on `centre`, at `pose`, to the normal equations `h`, `g`: the
/// translational part of [`translation_prior`]`(h, w_t, fade)` (from `h` before the
/// prior), the rotational part `w_r` (`[w_t, w_r]` = `weight`).
pub(super) fn add_prior(
    h: &mut [[f64; 3]; 3],
    g: &mut [f64; 3],
    pose: &Pose2,
    centre: &Pose2,
    weight: [f64; 2],
    fade: f64,
) {
    let [wt, wr] = weight;
    let prior = [
        pose.x - centre.x,
        pose.y - centre.y,
        wrap_angle(pose.theta - centre.theta),
    ];
    let pt = translation_prior(h, wt, fade);
    for i in 0..2 {
        for j in 0..2 {
            h[i][j] += pt[i][j];
            g[i] += pt[i][j] * prior[j];
        }
    }
    h[2][2] += wr;
    g[2] += wr * prior[2];
}

/// The translational prior's 2x2 information matrix (see [`IcpOptions::prior_fade`]):
/// `w Σ fade / (fade + λ_i) v_i v_iᵀ` over the eigenpairs `(λ_i, v_i)` of `h`'s
/// translation block, or `w I` when `fade` is 0.
///
/// [`IcpOptions::prior_fade`]: super::IcpOptions::prior_fade
pub(super) fn translation_prior(h: &[[f64; 3]; 3], w: f64, fade: f64) -> [[f64; 2]; 2] {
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
