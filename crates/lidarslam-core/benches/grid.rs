//! Map building: inserting a scan into the probability grid (the submap grid the
//! frontend matches against) and into the log-odds occupancy grid (the written map);
//! a submap built scan by scan; the max pyramid of branch and bound; and what loop
//! closure rebuilds on demand for a finished submap (grid and pyramid from its points).
//!
//! Scene (`lidarslam_core::testing::room`): a 10 m x 8 m room; 360-beam scans (the Freiburg
//! logs' beam count), 20 m range; 5 cm cells, sigma 5 cm (the SLAM defaults).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use lidarslam_core::grid::occupancy::OccupancyGrid;
use lidarslam_core::grid::probability::{ProbabilityGrid, ProbabilityOptions};
use lidarslam_core::grid::pyramid::MaxPyramid;
use lidarslam_core::grid::GridGeometry;
use lidarslam_core::matching::branch_and_bound::DEFAULT_DEPTH;
use lidarslam_core::submap::{Submap, SubmapOptions};
use lidarslam_core::testing::{self, scan};
use lidarslam_core::Pose2;

/// Poses along an ellipse (3.8 m x 1 m half-axes) clear of the obstacles, `n` of them.
fn path(n: usize) -> Vec<Pose2> {
    (0..n)
        .map(|k| {
            let t = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            Pose2::new(
                3.8 * t.cos(),
                1.0 * t.sin(),
                t + std::f64::consts::FRAC_PI_2,
            )
        })
        .collect()
}

fn grids(c: &mut Criterion) {
    let world = testing::room();
    let poses = path(40);
    let scans: Vec<Vec<[f64; 2]>> = poses.iter().map(|p| scan(&world, p, 360, 20.0)).collect();
    let options = SubmapOptions::default();
    let res = 1.0 / options.cell_m;
    let (pose, points) = (poses[0], &scans[0]);

    let mut g = c.benchmark_group("grid_insert_360_beams");
    // Steady state: the grid already covers the scan (no growth).
    let world_points: Vec<[f64; 2]> = poses
        .iter()
        .zip(&scans)
        .flat_map(|(p, s)| p.transform_points(s))
        .collect();
    let mut covering = ProbabilityGrid::from_points(&world_points, res, options.grid()).unwrap();
    g.bench_function("probability", |b| {
        b.iter(|| covering.insert_points(&pose, black_box(points)).unwrap())
    });
    // A fresh 4 m x 4 m submap grid that has to grow to hold the scan.
    let n = (4.0 * res).ceil() as usize;
    let small = ProbabilityGrid::new(
        GridGeometry::new([-2.0, -2.0], res, n, n).unwrap(),
        options.grid(),
    )
    .unwrap();
    g.bench_function("probability_growing", |b| {
        b.iter_batched(
            || small.clone(),
            |mut grid| grid.insert_points(&pose, black_box(points)).unwrap(),
            BatchSize::LargeInput,
        )
    });
    let mut occupancy = OccupancyGrid::new(
        GridGeometry::covering(world_points.iter().copied(), res, 1.0).unwrap(),
        0.7,
        0.4,
        0.98,
    )
    .unwrap();
    g.bench_function("occupancy_ray_casting", |b| {
        b.iter(|| occupancy.insert(&pose, black_box(points)).unwrap())
    });
    g.finish();

    let mut g = c.benchmark_group("submap");
    g.sample_size(20);
    g.bench_function("insert_40_scans", |b| {
        b.iter(|| {
            let mut s = Submap::new(0, Pose2::IDENTITY, &options).unwrap();
            for (p, pts) in poses.iter().zip(&scans) {
                s.insert(p, pts).unwrap();
            }
            s.finish().unwrap();
            black_box(s.points().len())
        })
    });
    let mut finished = Submap::new(0, Pose2::IDENTITY, &options).unwrap();
    for (p, pts) in poses.iter().zip(&scans) {
        finished.insert(p, pts).unwrap();
    }
    finished.finish().unwrap();
    g.bench_function("bnb_target_rebuild", |b| {
        b.iter(|| black_box(finished.bnb_target().unwrap()))
    });
    g.finish();

    // Pyramids over the room's grid and over a 40 m x 40 m one (a large submap).
    let mut g = c.benchmark_group("pyramid_build_7_levels");
    g.sample_size(20);
    let big_points: Vec<[f64; 2]> = (0..4)
        .flat_map(|k| {
            world_points
                .iter()
                .map(move |p| [p[0] * 4.0 + k as f64 * 0.01, p[1] * 5.0])
        })
        .collect();
    let big =
        ProbabilityGrid::from_points(&big_points, res, ProbabilityOptions::default()).unwrap();
    for (name, grid) in [("room", &covering), ("40m", &big)] {
        g.bench_function(format!("{name}_{}x{}", grid.width(), grid.height()), |b| {
            b.iter(|| black_box(MaxPyramid::new(black_box(grid), DEFAULT_DEPTH).unwrap()))
        });
    }
    g.finish();
}

criterion_group!(benches, grids);
criterion_main!(benches);
