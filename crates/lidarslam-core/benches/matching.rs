//! The study's pattern match: the fast implementation against the naive transcription
//! of the study's loops (same answer, checked here before timing), at several
//! resolutions; and the study's ICP.
//!
//! Scene (`lidarslam_core::testing::pattern_scans`): a 10 m x 8 m room with two boxes and a pillar, seen
//! by a 3600-beam lidar from two poses 4 cm apart; search distance ±0.1 m. The naive
//! reference visits every cell of the matrices for every displacement, so it is timed
//! with few samples and only up to 200 cells/m; the fast one is timed up to 500.
//! `cargo run --release -p lidarslam-core --example pattern_speed` times both, once
//! each, up to 500 cells/m.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use lidarslam_core::matching::pattern::{naive_match, pattern_match, PatternOptions};
use lidarslam_core::matching::study_icp::{study_icp, StudyIcpOptions};
use lidarslam_core::testing;
use lidarslam_core::Pose2;

fn pattern(c: &mut Criterion) {
    let (prev, cur) = testing::pattern_scans();
    let mut g = c.benchmark_group("pattern");
    g.sample_size(10);
    for res in [50.0, 100.0, 200.0, 300.0, 500.0] {
        let opts = PatternOptions {
            resolution: res,
            search_distance: testing::PATTERN_SEARCH_DISTANCE,
        };
        g.bench_function(format!("fast/{res}"), |b| {
            b.iter(|| pattern_match(&opts, black_box(&prev), black_box(&cur), &Pose2::IDENTITY))
        });
        if res <= 200.0 {
            let fast = pattern_match(&opts, &prev, &cur, &Pose2::IDENTITY).expect("fast");
            let naive = naive_match(&opts, &prev, &cur, &Pose2::IDENTITY).expect("naive");
            assert_eq!(fast, naive, "fast and naive differ at {res} cells/m");
            g.bench_function(format!("naive/{res}"), |b| {
                b.iter(|| naive_match(&opts, black_box(&prev), black_box(&cur), &Pose2::IDENTITY))
            });
        }
    }
    g.finish();
    let opts = StudyIcpOptions {
        bin_size: 0.01,
        top_bins: 5,
    };
    c.bench_function("study_icp/3600", |b| {
        b.iter(|| study_icp(&opts, black_box(&prev), black_box(&cur), &Pose2::IDENTITY))
    });
}

criterion_group!(benches, pattern);
criterion_main!(benches);
