//! Point-to-line ICP on consecutive scan pairs of a real log: build + match time per
//! pair, for profiling (`perf record`) and for checking that a change keeps every result.
//!
//! `cargo run --release -p lidarslam-core --example icp_pairs -- SCANS.bin [--repeat N] [--inner N] [--out POSES.txt] [--loose] [--shuffle]`
//!
//! SCANS.bin: a little-endian `u32` scan count, then per scan a `u32` point count and
//! that many `(x, y)` `f64` pairs. Intel's scans as `benchmarks/icp_peers.py` makes them:
//!
//! ```text
//! python -c "import sys, numpy as np; sys.path.insert(0, 'benchmarks'); import icp_peers
//! from pathlib import Path; _, s = icp_peers.load_scans(Path('../shared/data'))
//! f = open('/tmp/intel_scans.bin', 'wb'); np.uint32(len(s)).tofile(f)
//! [(np.uint32(len(p)).tofile(f), np.ascontiguousarray(p, '<f8').tofile(f)) for p in s]"
//! ```
//!
//! Pair k is (scan k = target, scan k + 1), matched from the identity with
//! the defaults of `IcpOptions` (`--loose`: small_gicp's tolerances, 1e-3 m and 0.1 deg).
//! `--shuffle`: each target's points in a seeded random order, as a submap's are (no scan
//! order: the k-d tree). Prints the median and mean build and match times (with
//! `--inner N`, the fastest of N runs of each pair); `--out` writes one line per pair
//! (`x y theta iterations`, the pose as exact bit patterns) to diff two builds.

use std::io::Write;
use std::time::Instant;

use lidarslam_core::matching::icp::{Icp, IcpOptions, IcpTarget, DEFAULT_NEIGHBOURS};
use lidarslam_core::matching::ScanMatcher;
use lidarslam_core::testing;
use lidarslam_core::Pose2;

fn read_scans(path: &str) -> Vec<Vec<[f64; 2]>> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut at = 0;
    let u32_at = |at: &mut usize| {
        let v = u32::from_le_bytes(bytes[*at..*at + 4].try_into().unwrap());
        *at += 4;
        v as usize
    };
    let n = u32_at(&mut at);
    let mut scans = Vec::with_capacity(n);
    for _ in 0..n {
        let m = u32_at(&mut at);
        let pts = (0..m)
            .map(|i| {
                let o = at + 16 * i;
                [
                    f64::from_le_bytes(bytes[o..o + 8].try_into().unwrap()),
                    f64::from_le_bytes(bytes[o + 8..o + 16].try_into().unwrap()),
                ]
            })
            .collect();
        at += 16 * m;
        scans.push(pts);
    }
    scans
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args
        .first()
        .expect("usage: icp_pairs SCANS.bin [--repeat N] [--inner N] [--out FILE] [--loose]");
    let opt = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .map(|i| args[i + 1].clone())
    };
    let repeat: usize = opt("--repeat").map_or(1, |v| v.parse().unwrap());
    let inner: usize = opt("--inner").map_or(1, |v| v.parse().unwrap());
    let loose = args.iter().any(|a| a == "--loose");
    let shuffle = args.iter().any(|a| a == "--shuffle");
    let scans = read_scans(path);
    let mut options = IcpOptions::default();
    if loose {
        options.translation_tolerance_m = 1e-3;
        options.rotation_tolerance_rad = 0.1f64.to_radians();
    }
    let icp = Icp { options };
    let (mut build, mut matching, mut iters, mut ordered) =
        (Vec::new(), Vec::new(), 0usize, 0usize);
    let mut out = Vec::new();
    for rep in 0..repeat {
        for k in 0..scans.len() - 1 {
            let (mut a, b) = (scans[k].clone(), &scans[k + 1]);
            if a.is_empty() || b.is_empty() {
                continue;
            }
            if shuffle {
                // Fisher-Yates with SplitMix64, seeded by the pair.
                let mut rng = testing::Rng(k as u64);
                for i in (1..a.len()).rev() {
                    a.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
                }
            }
            // The fastest of `inner` runs of each (robust to other jobs on the machine).
            let (mut tb, mut tm) = (f64::INFINITY, f64::INFINITY);
            let mut result = None;
            for _ in 0..inner {
                let t0 = Instant::now();
                let target = IcpTarget::new(&a, DEFAULT_NEIGHBOURS).unwrap();
                let t1 = Instant::now();
                let r = icp.match_scan(&target, b, &Pose2::IDENTITY).unwrap();
                let t2 = Instant::now();
                tb = tb.min((t1 - t0).as_secs_f64() * 1e6);
                tm = tm.min((t2 - t1).as_secs_f64() * 1e6);
                result = Some((r, target.scan_ordered()));
            }
            let (r, scan_ordered) = result.unwrap();
            ordered += usize::from(scan_ordered);
            build.push(tb);
            matching.push(tm);
            iters += r.iterations;
            if rep == 0 {
                let p = r.pose;
                writeln!(
                    out,
                    "{:016x} {:016x} {:016x} {}",
                    p.x.to_bits(),
                    p.y.to_bits(),
                    p.theta.to_bits(),
                    r.iterations
                )
                .unwrap();
            }
        }
    }
    let n = build.len();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let total: Vec<f64> = build.iter().zip(&matching).map(|(a, b)| a + b).collect();
    println!(
        "{n} pair runs: build median {:.1} mean {:.1} µs; match median {:.1} mean {:.1} µs; \
         total median {:.1} mean {:.1} µs; {:.2} iterations per pair; {:.1}% of the targets scan-ordered",
        median(&mut build.clone()),
        mean(&build),
        median(&mut matching.clone()),
        mean(&matching),
        median(&mut total.clone()),
        mean(&total),
        iters as f64 / n as f64,
        100.0 * ordered as f64 / n as f64
    );
    if let Some(f) = opt("--out") {
        std::fs::write(&f, out).unwrap();
    }
}
