//! Fixtures of the unit tests, the benches and the examples: a seeded random number
//! generator, the simulated scenes (one copy of each) and set-up the matcher tests share.
//! Not API: hidden from the documentation, and free to change with the tests. It is an
//! ordinary (not `cfg(test)`) module so that `benches/` and `examples/`, which only see
//! the library as built, can use it.

use crate::geometry::{wrap_angle, Pose2};
use crate::grid::probability::{ProbabilityGrid, ProbabilityOptions};
use crate::grid::GridGeometry;
use crate::matching::branch_and_bound::{BranchAndBoundMatcher, BranchAndBoundOptions};
use crate::matching::correlative::{CorrelativeMatcher, CorrelativeOptions};
use crate::matching::search::{self, SearchWindow};
use crate::matching::MatchResult;
use crate::sim::World;

/// A 360-degree scan of `beams` beams from `pose` (points in the sensor frame).
pub use crate::sim::scan_points as scan;

/// SplitMix64, seeded with its state: the one random number generator of the tests and
/// benches (no RNG crate needed).
pub struct Rng(pub u64);

impl Rng {
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)` (53 bits). Not an `Iterator`: the name is the tests' own.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }

    /// Standard normal (Box-Muller).
    pub fn gaussian(&mut self) -> f64 {
        let u = 1.0 - self.next();
        let v = self.next();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

/// The walls of a 10 m x 8 m room and two boxes in it.
fn walls_and_boxes() -> Vec<[f64; 4]> {
    let mut s = vec![
        [-5.0, -4.0, 5.0, -4.0],
        [5.0, -4.0, 5.0, 4.0],
        [5.0, 4.0, -5.0, 4.0],
        [-5.0, 4.0, -5.0, -4.0],
    ];
    for b in [[1.0, 1.0, 2.0, 1.8], [-3.0, -2.5, -2.2, -1.6]] {
        s.extend([
            [b[0], b[1], b[2], b[1]],
            [b[2], b[1], b[2], b[3]],
            [b[2], b[3], b[0], b[3]],
            [b[0], b[3], b[0], b[1]],
        ]);
    }
    s
}

/// A 10 m x 8 m room with two boxes, a slanted wall and a pillar: no symmetry. The scene
/// of the search, ICP and grid tests and benches.
pub fn room() -> World {
    let mut s = walls_and_boxes();
    s.push([-2.0, 2.0, -0.6, 3.1]);
    World::new(s, vec![[3.0, -2.0, 0.3]]).unwrap()
}

/// [`room`] without the slanted wall: the pattern-match scene.
pub fn pattern_room() -> World {
    World::new(walls_and_boxes(), vec![[3.0, -2.0, 0.3]]).unwrap()
}

/// A long corridor along x (walls at y = ±1 from x = -20 to 20): translation along x is ambiguous.
pub fn corridor() -> World {
    World::new(
        vec![[-20.0, -1.0, 20.0, -1.0], [-20.0, 1.0, 20.0, 1.0]],
        vec![],
    )
    .unwrap()
}

/// Points every `spacing` metres along every surface of `world` (a complete map).
pub fn outline(world: &World, spacing: f64) -> Vec<[f64; 2]> {
    let mut out = Vec::new();
    for s in world.segments() {
        let len = (s[2] - s[0]).hypot(s[3] - s[1]);
        let n = (len / spacing).ceil().max(1.0) as usize;
        out.extend((0..=n).map(|i| {
            let t = i as f64 / n as f64;
            [s[0] + t * (s[2] - s[0]), s[1] + t * (s[3] - s[1])]
        }));
    }
    for c in world.circles() {
        let n = (2.0 * std::f64::consts::PI * c[2] / spacing)
            .ceil()
            .max(8.0) as usize;
        out.extend((0..n).map(|i| {
            let a = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
            [c[0] + c[2] * a.cos(), c[1] + c[2] * a.sin()]
        }));
    }
    out
}

/// `world` seen from five places about the room (1440 beams, 20 m range): the map points
/// (world frame) the search tests and benches build their grid from.
pub fn five_view_map(world: &World) -> Vec<[f64; 2]> {
    let mut map = Vec::new();
    for p in [
        Pose2::new(0.0, 0.0, 0.0),
        Pose2::new(2.5, 2.0, 1.0),
        Pose2::new(-2.5, 2.0, 2.0),
        Pose2::new(-2.5, -2.5, 3.0),
        Pose2::new(2.5, -2.5, 4.0),
    ] {
        map.extend(p.transform_points(&scan(world, &p, 1440, 20.0)));
    }
    map
}

/// The pattern-match pair: 3600-beam scans (12 m range) of [`pattern_room`] from (0, 0)
/// and (0.04, 0.013), heading 0 (the study's matchers estimate translation only).
pub fn pattern_scans() -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let w = pattern_room();
    (
        scan(&w, &Pose2::IDENTITY, 3600, 12.0),
        scan(&w, &Pose2::new(0.04, 0.013, 0.0), 3600, 12.0),
    )
}

/// The pattern match's search distance in the benches and the `pattern_speed` example, metres.
pub const PATTERN_SEARCH_DISTANCE: f64 = 0.1;

/// Probability-grid options with hits of value 1 and no margin.
pub fn grid_options(sigma: f64, unknown: f32) -> ProbabilityOptions {
    ProbabilityOptions {
        sigma,
        unknown,
        hit: 1.0,
        margin: 0.0,
    }
}

/// A 4 x 3 grid of 1 m cells, unknown 0.1, one hit (no kernel) at cell (1, 1).
pub fn one_hit_grid() -> ProbabilityGrid {
    let g = GridGeometry::new([0.0, 0.0], 1.0, 4, 3).unwrap();
    let mut grid = ProbabilityGrid::new(g, grid_options(0.0, 0.1)).unwrap();
    grid.insert_points(&Pose2::IDENTITY, &[[1.5, 1.5]]).unwrap();
    grid
}

/// A grid over `geometry` of random values in `[0, 1)` (drawn row by row from `rng`),
/// `unknown` outside, the other options the defaults.
pub fn random_grid(rng: &mut Rng, geometry: GridGeometry, unknown: f32) -> ProbabilityGrid {
    let values: Vec<f32> = (0..geometry.width * geometry.height)
        .map(|_| rng.next() as f32)
        .collect();
    ProbabilityGrid::from_values(
        geometry,
        values,
        ProbabilityOptions {
            unknown,
            ..Default::default()
        },
    )
    .unwrap()
}

/// The exhaustive search and branch and bound (no pruning below `min_score`) over `window`.
pub fn matchers(
    window: SearchWindow,
    min_score: f64,
) -> (CorrelativeMatcher, BranchAndBoundMatcher) {
    (
        CorrelativeMatcher {
            options: CorrelativeOptions { window, min_score },
        },
        BranchAndBoundMatcher {
            options: BranchAndBoundOptions {
                window,
                min_score,
                prune_below_min_score: false,
                prior: None,
            },
        },
    )
}

/// The searches' recovery test: 50 scans (360 beams, 20 m range) of `world` from random
/// poses (`seed`) within ±1 m and ±3.1 rad of the origin, each matched by `match_scan`
/// from a guess off by up to `offset.0` metres on each axis and `offset.1` radians. Every
/// result must lie within one cell (`1 / resolution`) of the truth on each axis and two
/// angular steps of Equation (7) in heading, and converge with a score above `score_above`.
pub fn assert_recovers_random_poses(
    world: &World,
    resolution: f64,
    seed: u64,
    offset: (f64, f64),
    score_above: f64,
    mut match_scan: impl FnMut(&[[f64; 2]], &Pose2) -> MatchResult,
) {
    let (linear, angular) = offset;
    let mut rng = Rng(seed);
    for case in 0..50 {
        let truth = Pose2::new(
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-3.1, 3.1),
        );
        let initial = Pose2::new(
            truth.x + rng.uniform(-linear, linear),
            truth.y + rng.uniform(-linear, linear),
            truth.theta + rng.uniform(-angular, angular),
        );
        let s = scan(world, &truth, 360, 20.0);
        let r = match_scan(&s, &initial);
        let d_max = s.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max);
        let step = search::angular_step(1.0 / resolution, d_max);
        assert!(
            (r.pose.x - truth.x).abs() <= 1.0 / resolution,
            "case {case}: {:?} vs {truth:?}",
            r.pose
        );
        assert!(
            (r.pose.y - truth.y).abs() <= 1.0 / resolution,
            "case {case}: {:?} vs {truth:?}",
            r.pose
        );
        assert!(
            wrap_angle(r.pose.theta - truth.theta).abs() <= 2.0 * step,
            "case {case}: {:?} vs {truth:?}",
            r.pose
        );
        assert!(
            r.converged && r.score > score_above,
            "case {case}: score {}",
            r.score
        );
    }
}

/// The first point of every `voxel`-sized square cell, in input order (a thinned scan).
pub fn voxel_downsample(points: &[[f64; 2]], voxel: f64) -> Vec<[f64; 2]> {
    let mut cells = crate::grid::cell_set::CellSet::new(voxel);
    points
        .iter()
        .copied()
        .filter(|p| cells.insert(*p))
        .collect()
}

/// A 12 m x 9 m room with three partition walls and the given round pillars (no
/// symmetry to alias).
pub fn furnished_room(pillars: Vec<[f64; 3]>) -> World {
    let walls = vec![
        [0.0, 0.0, 12.0, 0.0],
        [12.0, 0.0, 12.0, 9.0],
        [12.0, 9.0, 0.0, 9.0],
        [0.0, 9.0, 0.0, 0.0],
        [4.0, 0.0, 4.0, 2.5],
        [8.0, 9.0, 8.5, 6.0],
        [0.0, 5.0, 1.5, 5.5],
    ];
    World::new(walls, pillars).unwrap()
}

/// A rayon pool of `n` threads (determinism tests run the same work with 1 and 2).
pub fn thread_pool(n: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .unwrap()
}
