//! Step 2's correspondences: each scan point's nearest target point, kept from one
//! linearisation to the next while it provably cannot have changed.

use super::nearest::{before, none_within, Found, Nearest};

/// Target points kept per scan point by [`Correspondence`].
pub(super) const CANDIDATES: usize = 2;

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
pub(super) struct Correspondence {
    pub(super) q: [f64; 2],
    candidates: [Found; CANDIDATES],
    reach2: f64,
}

impl Correspondence {
    /// No search yet: nothing is known (`reach2` < 0).
    pub(super) const UNKNOWN: Correspondence = Correspondence {
        q: [0.0; 2],
        candidates: [none_within(0.0); CANDIDATES],
        reach2: -1.0,
    };

    /// Relative margin of the bounds.
    const MARGIN: f64 = 1.0 + 1e-9;

    /// The slot of the nearest target point to `q` if it is within `max_d` (squared:
    /// `max_d2`); searches within `radius` (> `max_d`) when `q` moved too far, from the
    /// last nearest slot or else from `hint`.
    pub(super) fn nearest<T: Nearest>(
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
