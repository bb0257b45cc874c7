//! Pose-graph optimization on the real benchmark graphs (skipped when the data is absent).
//!
//! `cargo bench -p lidarslam-core --bench pose_graph`; data from `$LIDARSLAM_DATA`, else
//! `<workspace>/../shared/data`. Each sample optimizes a fresh copy of the file's initial
//! poses; the `cached` variants keep one optimizer, so the symbolic factorization is reused;
//! the `lm` variants use Levenberg-Marquardt instead of the default dogleg.

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use lidarslam_core::pose_graph::{g2o, Method, Optimizer, OptimizerOptions};

const GRAPHS: [(&str, &str); 3] = [
    ("intel", "se-sync/intel.g2o"),
    ("m3500", "carlone/input_M3500_g2o.g2o"),
    ("mit", "se-sync/MIT.g2o"),
];

fn data_dir() -> PathBuf {
    std::env::var_os("LIDARSLAM_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"))
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("pose_graph");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    for (name, rel) in GRAPHS {
        let path = data_dir().join("posegraphs").join(rel);
        let file = match g2o::read(&path) {
            Ok(file) => file,
            Err(e) => {
                eprintln!("skipping {name}: {e}");
                continue;
            }
        };
        let options = OptimizerOptions::default();
        let lm_options = OptimizerOptions {
            method: Method::LevenbergMarquardt,
            ..options
        };
        for (variant, opts) in [("optimize", options), ("optimize_lm", lm_options)] {
            group.bench_function(format!("{name}/{variant}"), |b| {
                b.iter_batched(
                    || file.graph.clone(),
                    |mut g| black_box(g.optimize(&opts).map(|r| r.final_chi2)),
                    BatchSize::LargeInput,
                )
            });
        }
        let mut lm = Optimizer::new(options).expect("default options are valid");
        group.bench_function(format!("{name}/optimize_cached"), |b| {
            b.iter_batched(
                || file.graph.clone(),
                |mut g| black_box(lm.optimize(&mut g).map(|r| r.final_chi2)),
                BatchSize::LargeInput,
            )
        });
        group.bench_function(format!("{name}/parse"), |b| {
            let text = std::fs::read_to_string(&path).unwrap_or_default();
            b.iter(|| black_box(g2o::parse(&text).map(|f| f.graph.edges().len())))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
