//! A saved system, to go on with later: `Slam::save_state` and `Slam::resume`
//! (slam_toolbox's lifelong mapping, Macenski and Jambrecic 2021, without its
//! serialization of every object).
//!
//! What is saved is what the map is made of, not the machinery's caches: the `[slam]`
//! options, each node's tracked pose, returns and score, the pose graph (optimized
//! poses, every edge with its kernel), which nodes each submap holds and where, and
//! each scan's stamp and pose relative to its node. On resume the submaps are rebuilt
//! by the same inserts, all finished, and the branch-and-bound and ICP targets are
//! built again as the searches need them. The new log's first scan starts a new
//! submap at the saved run's last pose, tied to it only loosely, as when tracking is
//! lost: if the robot starts where the old log ended the local search closes the loop
//! at once, and if not, the global search looks for it over the whole old map.
//!
//! The file's format is versioned ([`FORMAT`]) and checksummed (`codec.rs`): a wrong,
//! old, truncated or corrupt file is an [`crate::Error::State`] that says which.
//! Internal constants are not saved (they are the code's); a state is read by the
//! lidarslam whose format version it has. Loop closure's own bookkeeping is not saved
//! either: its accepted closures are read back from the graph (in graph order), and a
//! saved run that was lost and not yet tied to its older map is, once resumed, tied
//! or not only by the closures the new log finds (the new log's first node is untied
//! itself).

use super::{ScanRecord, Slam, SlamOptions};
use crate::codec::{Reader, Writer};
use crate::error::{Error, Result};
use crate::frontend::Frontend;
use crate::geometry::Pose2;
use crate::map_store::MapStore;
use crate::options::{from_toml_str, to_toml_table};
use crate::pose_graph::{Edge, PoseGraph, Robust};

/// The file's first bytes.
pub const MAGIC: &[u8] = b"lidarslam state\n";
/// The format version this code writes and reads.
pub const FORMAT: u32 = 1;
const WHAT: &str = "lidarslam state file";

fn pose(w: &mut Writer, p: &Pose2) {
    w.f64s(&[p.x, p.y, p.theta]);
}

fn read_pose(r: &mut Reader, what: &'static str) -> Result<Pose2> {
    let [x, y, theta] = r.f64s::<3>()?;
    let p = Pose2::new(x, y, theta);
    if !p.is_finite() {
        return Err(Error::State {
            reason: format!("a non-finite {what} in the {WHAT}"),
        });
    }
    Ok(p)
}

impl Slam {
    /// The system as a state file's bytes, after [`Slam::finish`] or [`Slam::optimize`]
    /// (with searches still running it is an error: waiting for them here would put
    /// their closures in the graph earlier than the run would, so that saving would
    /// change the run).
    pub fn save_state(&self) -> Result<Vec<u8>> {
        if self.loop_search.is_some() || self.optimization.running() {
            return Err(Error::InvalidParameter {
                name: "save_state",
                reason:
                    "loop-closure searches are still running: call optimize() or finish() first \
                         (saving waits for nothing, so that saving never changes the run)"
                        .into(),
            });
        }
        let mut w = Writer::default();
        w.str(env!("CARGO_PKG_VERSION"));
        let options =
            toml::to_string(&to_toml_table(&self.options)).map_err(|e| Error::Internal {
                what: format!("the options as TOML: {e}"),
            })?;
        w.str(&options);
        let map = self.frontend.map();
        let n = map.nodes_local().len();
        if self.graph.nodes().len() != n {
            return Err(Error::Internal {
                what: format!("{} graph nodes for {n} map nodes", self.graph.nodes().len()),
            });
        }
        w.usize(n);
        for k in 0..n {
            pose(&mut w, &map.nodes_local()[k]);
            w.f64(map.node_score(k));
            w.points(map.node_points(k));
        }
        for p in self.graph.nodes() {
            pose(&mut w, p);
        }
        w.usize(self.graph.edges().len());
        for e in self.graph.edges() {
            w.usize(e.from);
            w.usize(e.to);
            pose(&mut w, &e.measurement);
            for row in &e.information {
                w.f64s(row);
            }
            let (tag, parameter) = match e.kernel {
                Robust::None => (0, 0.0),
                Robust::Huber(d) => (1, d),
                Robust::Cauchy(c) => (2, c),
            };
            w.u64(tag);
            w.f64(parameter);
        }
        let fixed = self.graph.fixed();
        w.usize(fixed.len());
        for &k in fixed {
            w.usize(k);
        }
        w.usize(map.submaps().len());
        for (s, sub) in map.submaps().iter().enumerate() {
            w.usize(sub.anchor);
            pose(&mut w, &sub.anchor_local);
            w.usize(map.members(s).len());
            for (node, p) in map.members(s) {
                w.usize(*node);
                pose(&mut w, p);
            }
        }
        w.usize(self.scans.len());
        for s in &self.scans {
            w.f64(s.stamp);
            w.usize(s.node);
            pose(&mut w, &s.relative);
        }
        let (last_stamp, last) = self.frontend.last().unwrap_or((0.0, Pose2::IDENTITY));
        w.f64(last_stamp);
        pose(&mut w, &last);
        w.usize(self.stats.scans);
        Ok(w.finish(MAGIC, FORMAT))
    }

    /// The system saved by [`Slam::save_state`], ready for more scans (see the module's
    /// documentation); its options are the saved ones.
    pub fn resume(file: &[u8]) -> Result<Slam> {
        let mut r = Reader::open(file, MAGIC, FORMAT, WHAT)?;
        let _made_by = r.str()?;
        let options: SlamOptions = from_toml_str(&r.str()?, "slam")?;
        let n = r.count(8 * 5)?;
        let mut nodes = Vec::with_capacity(n);
        for _ in 0..n {
            let local = read_pose(&mut r, "node pose")?;
            let score = r.f64()?;
            let points = r.points()?;
            if !score.is_finite() || points.iter().flatten().any(|v| !v.is_finite()) {
                return Err(Error::State {
                    reason: format!("a non-finite node score or return in the {WHAT}"),
                });
            }
            nodes.push((local, points, score));
        }
        let mut graph = PoseGraph::new();
        for _ in 0..n {
            graph.add_node(read_pose(&mut r, "graph pose")?)?;
        }
        let edges = r.count(8 * 16)?;
        for _ in 0..edges {
            let from = r.index(n, "edge node")?;
            let to = r.index(n, "edge node")?;
            let z = read_pose(&mut r, "edge measurement")?;
            let information = [r.f64s::<3>()?, r.f64s::<3>()?, r.f64s::<3>()?];
            let kernel = match (r.index(3, "kernel")?, r.f64()?) {
                (0, _) => Robust::None,
                (1, d) => Robust::Huber(d),
                (_, c) => Robust::Cauchy(c),
            };
            graph.add_edge(Edge::new(from, to, z, information).with_kernel(kernel))?;
        }
        graph.clear_fixed();
        for _ in 0..r.count(8)? {
            let k = r.index(n.max(1), "fixed node")?;
            if k < n {
                graph.set_fixed(k, true)?;
            }
        }
        let submaps = r.count(8 * 5)?;
        let mut parts = Vec::with_capacity(submaps);
        for _ in 0..submaps {
            let anchor = r.index(n, "submap anchor")?;
            let anchor_local = read_pose(&mut r, "submap pose")?;
            let members = (0..r.count(8 * 4)?)
                .map(|_| {
                    Ok((
                        r.index(n, "submap member")?,
                        read_pose(&mut r, "member pose")?,
                    ))
                })
                .collect::<Result<Vec<_>>>()?;
            parts.push((anchor, anchor_local, members));
        }
        let count = r.count(8 * 5)?;
        let mut scans = Vec::with_capacity(count);
        for _ in 0..count {
            let stamp = r.f64()?;
            if !stamp.is_finite() {
                return Err(Error::State {
                    reason: format!("a non-finite scan stamp in the {WHAT}"),
                });
            }
            let node = r.index(n.max(1), "scan node")?;
            let relative = read_pose(&mut r, "scan pose")?;
            scans.push(ScanRecord {
                stamp,
                node,
                relative,
            });
        }
        let last = (r.f64()?, read_pose(&mut r, "last pose")?);
        if !last.0.is_finite() {
            return Err(Error::State {
                reason: format!("a non-finite last stamp in the {WHAT}"),
            });
        }
        let scan_count = r.u64()? as usize;
        r.end()?;
        // The closures the map holds, in the order they entered the graph (that of
        // their acceptance, less those dropped since).
        let closures = super::closure_pairs(&graph);
        let map = MapStore::restore(nodes, parts, &options.frontend.submap)?;
        let mut slam = Slam::new(options)?;
        slam.frontend = Frontend::resumed(options.frontend, map, last)?;
        slam.graph = graph;
        slam.scans = scans;
        slam.stats.scans = scan_count;
        // Counted from the map's closures on: the schedule and loop closure count
        // accepted closures alike (the saved run's dropped ones are gone).
        slam.stats.loop_closures = closures.len();
        slam.optimization.reflect(closures.len());
        slam.loop_closer.resumed_with(closures);
        Ok(slam)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scan_points;
    use crate::testing::furnished_room;

    /// Scan `k` of two laps of the furnished room (as `pipeline/tests.rs`'s `two_laps`).
    fn lap_scan(k: usize) -> (f64, Vec<[f64; 2]>, Pose2) {
        let world = furnished_room(vec![[6.0, 4.5, 0.6], [10.0, 2.0, 0.3], [2.5, 7.5, 0.4]]);
        let a = k as f64 * std::f64::consts::TAU / 1000.0;
        let pose = Pose2::new(
            6.0 + 3.5 * a.cos(),
            4.5 + 2.5 * a.sin(),
            a + std::f64::consts::FRAC_PI_2,
        );
        (k as f64 * 0.1, scan_points(&world, &pose, 360, 20.0), pose)
    }

    fn worst_error(trajectory: &[(f64, Pose2)]) -> f64 {
        let first = lap_scan(0).2;
        trajectory
            .iter()
            .enumerate()
            .map(|(k, (_, p))| {
                let d = first.between(&lap_scan(k).2).between(p);
                d.x.hypot(d.y)
            })
            .fold(0.0, f64::max)
    }

    /// The first lap mapped and saved, the second tracked by the resumed system: the
    /// map holds both laps, the second closes its loops against the first's submaps
    /// and is as accurate as one run over both; saving the resumed system again before
    /// any scan gives the same bytes.
    #[test]
    fn a_saved_lap_resumed_goes_on_with_the_same_map() {
        let options = SlamOptions::default();
        let mut first = Slam::new(options).unwrap();
        for k in 0..1000 {
            let (t, pts, _) = lap_scan(k);
            first.add_scan(t, &pts).unwrap();
        }
        first.finish().unwrap();
        let saved = first.save_state().unwrap();
        let mut resumed = Slam::resume(&saved).unwrap();
        assert_eq!(resumed.save_state().unwrap(), saved);
        assert_eq!(
            format!("{:?}", resumed.trajectory()),
            format!("{:?}", first.trajectory())
        );
        let closures_before = resumed.stats().loop_closures;
        for k in 1000..2000 {
            let (t, pts, _) = lap_scan(k);
            resumed.add_scan(t, &pts).unwrap();
        }
        resumed.finish().unwrap();
        let trajectory = resumed.trajectory();
        assert_eq!(trajectory.len(), 2000);
        let stats = resumed.stats();
        assert!(stats.loop_closures > closures_before + 5, "{stats:?}");
        // Closures from the second lap's nodes to the first lap's submaps.
        let first_nodes = first.graph().nodes().len();
        let across = resumed
            .graph()
            .edges()
            .iter()
            .filter(|e| e.from < first_nodes && e.to >= first_nodes && e.to > e.from + 1)
            .count();
        assert!(
            across > 5,
            "{across} closures across the two logs, {stats:?}"
        );
        let error = worst_error(&trajectory);
        assert!(error < 0.1, "worst error {error} m, {stats:?}");
    }

    /// The second log starts 0.4 laps on from where the first ended (5 m away, turned
    /// by 144 degrees): the resumed system does not assume it starts where the saved
    /// one ended, and the global search finds it on the old map.
    #[test]
    fn a_log_resumed_elsewhere_is_found_on_the_old_map() {
        let mut first = Slam::new(SlamOptions::default()).unwrap();
        for k in 0..1000 {
            let (t, pts, _) = lap_scan(k);
            first.add_scan(t, &pts).unwrap();
        }
        first.finish().unwrap();
        let mut resumed = Slam::resume(&first.save_state().unwrap()).unwrap();
        let skip = 400;
        for k in 1000 + skip..2000 {
            let (t, pts, _) = lap_scan(k);
            resumed.add_scan(t, &pts).unwrap();
        }
        resumed.finish().unwrap();
        let trajectory = resumed.trajectory();
        let first_pose = lap_scan(0).2;
        let worst = trajectory
            .iter()
            .enumerate()
            .map(|(i, (_, p))| {
                let k = if i < 1000 { i } else { i + skip };
                let d = first_pose.between(&lap_scan(k).2).between(p);
                d.x.hypot(d.y)
            })
            .fold(0.0, f64::max);
        let stats = resumed.stats();
        assert!(stats.global_closures >= 1, "{stats:?}");
        assert!(worst < 0.1, "worst error {worst} m, {stats:?}");
    }

    #[test]
    fn a_damaged_state_is_an_error_never_a_panic() {
        let mut slam = Slam::new(SlamOptions::default()).unwrap();
        for k in 0..120 {
            let (t, pts, _) = lap_scan(k);
            slam.add_scan(t, &pts).unwrap();
        }
        let pending = slam
            .save_state()
            .err()
            .expect("searches are running mid-run");
        assert!(pending.to_string().contains("finish"), "{pending}");
        slam.finish().unwrap();
        let saved = slam.save_state().unwrap();
        for cut in [
            0,
            5,
            MAGIC.len(),
            MAGIC.len() + 19,
            saved.len() / 2,
            saved.len() - 1,
        ] {
            let e = Slam::resume(&saved[..cut])
                .err()
                .expect("a truncated state");
            assert!(matches!(e, Error::State { .. }), "{e}");
        }
        let mut flipped = saved.clone();
        flipped[saved.len() / 3] ^= 0x10;
        let e = Slam::resume(&flipped).err().expect("a corrupt state");
        assert!(e.to_string().contains("checksum"), "{e}");
        let mut newer = saved.clone();
        newer[MAGIC.len()] = FORMAT as u8 + 1;
        let e = Slam::resume(&newer).err().expect("another version");
        assert!(e.to_string().contains("format version"), "{e}");
    }
}
