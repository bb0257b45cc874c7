//! The study's pattern match, fast against naive, at 50 to 500 cells/m.
//!
//! `cargo run --release -p lidarslam-core --example pattern_speed [-- OPTIONS]`
//!
//! The scene of `benches/matching.rs` (`lidarslam_core::testing::pattern_scans`: a 10 m x 8 m room,
//! 3600-beam scans 4 cm apart, search distance ±0.1 m). For each resolution it runs
//! the naive transcription of the study's loops once and the fast implementation
//! several times (the median is reported), checks that both return the identical
//! result (exit status 1 if not), and prints a Markdown table. The naive match at
//! 500 cells/m takes minutes, which is why this is not a criterion bench (criterion
//! wants at least 10 samples).
//!
//! Options: `--resolutions 50,100,200` (default 50,100,200,300,500), `--fast-runs N`
//! (default 15), `--json` (one JSON object on stdout instead of the table).

use std::time::Instant;

use lidarslam_core::matching::pattern::{naive_match, pattern_match, PatternOptions};
use lidarslam_core::testing;
use lidarslam_core::Pose2;

struct Row {
    resolution: f64,
    fast_ms: f64,
    naive_ms: f64,
    identical: bool,
    dx: f64,
    dy: f64,
}

fn parse_args() -> Result<(Vec<f64>, usize, bool), String> {
    let mut resolutions = vec![50.0, 100.0, 200.0, 300.0, 500.0];
    let (mut runs, mut json) = (15usize, false);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--resolutions" => {
                let v = args.next().ok_or("--resolutions needs a value")?;
                resolutions = v
                    .split(',')
                    .map(|s| {
                        s.trim()
                            .parse::<f64>()
                            .map_err(|e| format!("--resolutions: {s:?}: {e}"))
                    })
                    .collect::<Result<_, _>>()?;
            }
            "--fast-runs" => {
                let v = args.next().ok_or("--fast-runs needs a value")?;
                runs = v.parse().map_err(|e| format!("--fast-runs: {v:?}: {e}"))?;
                if runs == 0 {
                    return Err("--fast-runs must be >= 1".into());
                }
            }
            "--json" => json = true,
            "--bench" => {} // passed by `cargo bench`-style runners; ignored
            other => return Err(format!("unknown option {other:?}")),
        }
    }
    Ok((resolutions, runs, json))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn main() {
    let (resolutions, runs, json) = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("pattern_speed: {e}");
            std::process::exit(2);
        }
    };
    let (prev, cur) = testing::pattern_scans();
    let mut rows = Vec::new();
    for &resolution in &resolutions {
        let opts = PatternOptions {
            resolution,
            search_distance: testing::PATTERN_SEARCH_DISTANCE,
        };
        let mut times = Vec::with_capacity(runs);
        let mut fast = None;
        for _ in 0..runs {
            let t0 = Instant::now();
            let r = pattern_match(&opts, &prev, &cur, &Pose2::IDENTITY);
            times.push(t0.elapsed().as_secs_f64() * 1e3);
            fast = Some(r);
        }
        let fast = fast
            .expect("at least one run")
            .unwrap_or_else(|e| panic!("fast match at {resolution}: {e}"));
        eprintln!("{resolution} cells/m: fast done, running the naive loops once ...");
        let t0 = Instant::now();
        let naive = naive_match(&opts, &prev, &cur, &Pose2::IDENTITY)
            .unwrap_or_else(|e| panic!("naive match at {resolution}: {e}"));
        let naive_ms = t0.elapsed().as_secs_f64() * 1e3;
        let identical = fast == naive;
        if !identical {
            eprintln!("{resolution} cells/m: results differ: fast {fast:?}, naive {naive:?}");
        }
        rows.push(Row {
            resolution,
            fast_ms: median(times),
            naive_ms,
            identical,
            dx: fast.pose.x,
            dy: fast.pose.y,
        });
    }
    let threads = rayon::current_num_threads();
    if json {
        let items: Vec<String> = rows
            .iter()
            .map(|r| {
                format!(
                    "{{\"resolution\": {}, \"fast_ms\": {}, \"naive_ms\": {}, \"ratio\": {}, \"identical\": {}, \"dx\": {}, \"dy\": {}}}",
                    r.resolution,
                    r.fast_ms,
                    r.naive_ms,
                    r.naive_ms / r.fast_ms,
                    r.identical,
                    r.dx,
                    r.dy
                )
            })
            .collect();
        println!(
            "{{\"threads\": {threads}, \"fast_runs\": {runs}, \"rows\": [{}]}}",
            items.join(", ")
        );
    } else {
        println!("pattern match, fast (median of {runs}) vs naive (once), {threads} rayon threads; truth (0.04, 0.013)");
        println!();
        println!("| resolution (cells/m) | fast | naive | ratio | identical | dx, dy (m) |");
        println!("|---|---|---|---|---|---|");
        for r in &rows {
            println!(
                "| {} | {:.3} ms | {:.1} ms | {:.0}x | {} | {:.4}, {:.4} |",
                r.resolution,
                r.fast_ms,
                r.naive_ms,
                r.naive_ms / r.fast_ms,
                if r.identical { "yes" } else { "NO" },
                r.dx,
                r.dy
            );
        }
    }
    if rows.iter().any(|r| !r.identical) {
        std::process::exit(1);
    }
}
