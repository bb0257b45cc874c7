//! Place signatures: what a place looks like, whatever the heading, so that a node can be
//! matched to the places already mapped however far the estimate has drifted.
//!
//! A signature is Scan Context (Kim and Kim, IROS 2018) in 2D: the points around a
//! position binned on a polar grid of [`RINGS`] rings and [`SECTORS`] sectors, one bit per
//! bin (occupied or not). A rotation of the sensor shifts the sectors, so two signatures
//! are compared at every shift and the best shift gives the heading. Scan Context counts
//! the columns that agree; here a query (the node's recent scans) is compared with a
//! mapped place (a finished submap's points around a position on its path), which saw the
//! place from more positions and holds more, so the score is the query's bins found
//! occupied in the place's (dilated by one bin each way, for the offset between the
//! positions) beyond what chance gives at the place's density: a cluttered place fits
//! any query by chance, and only what it fits beyond chance says it is the same place.

use crate::geometry::Pose2;
use crate::matching::search::SearchWindow;

/// Radius of a signature, metres.
pub const RADIUS_M: f64 = 20.0;
/// A finished submap has a place every this many metres along its path.
pub const SPACING_M: f64 = 1.0;
/// A node's query is its scan fused with those of the nodes before it over this much
/// path (metres; a path length, not a node count, whatever the scan rate): a query of
/// about one scan's view ranked the true places of the hospital's return 7th to 36th,
/// one of 10 m 1st to 4th (BENCHMARKS.md, "Place signatures").
pub const QUERY_PATH_M: f64 = 10.0;
/// Least score of a place searched.
pub const MIN_SCORE: f64 = 0.3;
/// The search window around the pose a place's signature gives: about the places'
/// spacing and a signature's tolerance of offset (2 m), and a few sectors (15 degrees).
pub fn window() -> SearchWindow {
    SearchWindow {
        linear: 2.0,
        angular: 15f64.to_radians(),
    }
}

/// Rings of a signature, equally wide out to its radius.
pub const RINGS: usize = 20;
/// Sectors of a signature (6 degrees each); at most 64 (one `u64` per ring).
pub const SECTORS: u32 = 60;
const MASK: u64 = (1u64 << SECTORS) - 1;

/// The polar occupancy of the points within a radius of a position (see the module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct PlaceSignature {
    rings: [u64; RINGS],
}

/// A query's signature and the bins it sees through: in each sector holding a point,
/// those more than a ring nearer than its nearest point (nothing there, or the sensor
/// would have returned it).
#[derive(Clone, Debug, PartialEq)]
pub struct QuerySignature {
    pub occupied: PlaceSignature,
    free: [u64; RINGS],
}

impl QuerySignature {
    /// The query signature of `points` around the origin of their frame, out to `radius`.
    pub fn new(points: impl IntoIterator<Item = [f64; 2]>, radius: f64) -> Self {
        let occupied = PlaceSignature::new(points, [0.0, 0.0], radius);
        let mut free = [0u64; RINGS];
        for sector in 0..SECTORS {
            let bit = 1u64 << sector;
            if let Some(nearest) = occupied.rings.iter().position(|r| r & bit != 0) {
                for f in free.iter_mut().take(nearest.saturating_sub(1)) {
                    *f |= bit;
                }
            }
        }
        QuerySignature { occupied, free }
    }

    /// Compares the query with a place at every shift (see the module doc): the
    /// query's bins the place's dilated bins explain beyond chance, less the place's own
    /// bins where the query sees through; the best (the first of equals). `None` if the
    /// query is empty or the place leaves nothing to explain beyond chance.
    pub fn compare(&self, place: &Place) -> Option<PlaceMatch> {
        let q = &self.occupied;
        let (dilated, raw) = (&place.signature, &place.raw);
        let total = q.count() as f64;
        let expected: f64 = q
            .rings
            .iter()
            .zip(&dilated.rings)
            .map(|(q, d)| q.count_ones() as f64 * d.count_ones() as f64 / SECTORS as f64)
            .sum();
        if total <= 0.0 || total - expected <= 0.0 {
            return None;
        }
        let mut best = (0u32, i64::MIN);
        for s in 0..SECTORS {
            let mut value = 0i64;
            for r in 0..RINGS {
                value += (rotate(q.rings[r], s) & dilated.rings[r]).count_ones() as i64;
                value -= (rotate(self.free[r], s) & raw.rings[r]).count_ones() as i64;
            }
            if value > best.1 {
                best = (s, value);
            }
        }
        Some(PlaceMatch {
            score: (best.1 as f64 - expected) / (total - expected),
            heading: crate::geometry::wrap_angle(
                best.0 as f64 * std::f64::consts::TAU / SECTORS as f64,
            ),
        })
    }
}

/// `x` with its sectors shifted by `s`: bit `i` moves to `(i + s) mod SECTORS`.
fn rotate(x: u64, s: u32) -> u64 {
    let s = s % SECTORS;
    if s == 0 {
        return x;
    }
    ((x << s) | (x >> (SECTORS - s))) & MASK
}

/// The result of comparing a query with a place.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaceMatch {
    /// The fraction of the query's occupied bins that the place explains beyond chance
    /// (1 = all of them; 0 = no more than chance).
    pub score: f64,
    /// The query's heading in the place's frame (radians, a multiple of the sector width).
    pub heading: f64,
}

impl PlaceSignature {
    /// The signature of `points` around `centre` (both in one frame), out to `radius`
    /// metres, with sector 0 along that frame's x axis.
    pub fn new(points: impl IntoIterator<Item = [f64; 2]>, centre: [f64; 2], radius: f64) -> Self {
        let mut rings = [0u64; RINGS];
        let ring_width = radius / RINGS as f64;
        let sector_width = std::f64::consts::TAU / SECTORS as f64;
        if !ring_width.is_finite() || ring_width <= 0.0 {
            return PlaceSignature { rings };
        }
        for p in points {
            let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
            let r = dx.hypot(dy);
            if r.is_nan() || r >= radius {
                continue;
            }
            let ring = ((r / ring_width) as usize).min(RINGS - 1);
            let angle = dy.atan2(dx).rem_euclid(std::f64::consts::TAU);
            let sector = ((angle / sector_width) as u32).min(SECTORS - 1);
            rings[ring] |= 1u64 << sector;
        }
        PlaceSignature { rings }
    }

    /// Occupied bins.
    pub fn count(&self) -> u32 {
        self.rings.iter().map(|r| r.count_ones()).sum()
    }

    /// Every bin with an occupied neighbour (rings and sectors, one each way): the
    /// tolerance of a comparison for the offset between the query's and the place's positions.
    pub fn dilated(&self) -> PlaceSignature {
        let spread = |x: u64| x | rotate(x, 1) | rotate(x, SECTORS - 1);
        let mut rings = [0u64; RINGS];
        for (k, out) in rings.iter_mut().enumerate() {
            let lo = k.saturating_sub(1);
            let hi = (k + 1).min(RINGS - 1);
            *out = (lo..=hi).fold(0, |acc, j| acc | spread(self.rings[j]));
        }
        PlaceSignature { rings }
    }
}

/// A mapped place: a position on a finished submap's path (submap frame, heading 0)
/// and the dilated signature of the submap's points around it.
#[derive(Clone, Debug)]
pub struct Place {
    pub submap: usize,
    pub centre: Pose2,
    pub signature: PlaceSignature,
    /// The signature before dilation.
    pub raw: PlaceSignature,
}

/// The places of a finished submap: positions on its path (`path`, submap frame, in
/// order) at least `spacing` metres apart along it, each with the signature of the
/// submap's `points` within `radius` of it.
pub fn places_of(
    submap: usize,
    points: &[[f64; 2]],
    path: &[[f64; 2]],
    spacing: f64,
    radius: f64,
) -> Vec<Place> {
    let mut out = Vec::new();
    let mut since = f64::INFINITY;
    let mut last: Option<[f64; 2]> = None;
    let r2 = radius * radius;
    for &p in path {
        if let Some(q) = last {
            since += (p[0] - q[0]).hypot(p[1] - q[1]);
        }
        last = Some(p);
        if since < spacing {
            continue;
        }
        since = 0.0;
        let near = points
            .iter()
            .copied()
            .filter(|q| crate::geometry::within(&[q[0] - p[0], q[1] - p[1]], r2));
        let raw = PlaceSignature::new(near, p, radius);
        out.push(Place {
            submap,
            centre: Pose2::new(p[0], p[1], 0.0),
            signature: raw.dilated(),
            raw,
        });
    }
    out
}

#[cfg(test)]
mod tests;
