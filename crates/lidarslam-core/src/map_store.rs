//! The map the frontend builds and loop closure reads: the submaps, and each pose-graph
//! node's tracked (local) pose, its scan, its tracking score and the path length up to it.
//!
//! Only the frontend writes it ([`crate::frontend::Frontend::map`] hands out a shared
//! reference); the pipeline and loop closure read it. Node `k` of the pose graph is
//! node `k` here.

use crate::geometry::Pose2;
use crate::submap::Submap;

/// Submaps and nodes, in the order they were made.
#[derive(Default)]
pub struct MapStore {
    submaps: Vec<Submap>,
    /// Local (frontend-frame) pose of each node.
    nodes_local: Vec<Pose2>,
    /// Each node's returns (robot frame), kept for loop closure.
    points: Vec<Vec<[f64; 2]>>,
    /// Each node's tracking score (the frontend's match score).
    scores: Vec<f64>,
    /// Path length (metres, along the nodes) from the first node to each node.
    path: Vec<f64>,
    /// The nodes inserted into each submap and their poses in its frame, in order (what
    /// a saved system rebuilds it from).
    members: Vec<Vec<(usize, Pose2)>>,
}

impl MapStore {
    /// For tests: a map of nodes at `poses` (no returns, tracking score 1, no submaps).
    #[cfg(test)]
    pub(crate) fn of_poses(poses: &[Pose2]) -> MapStore {
        let mut map = MapStore::default();
        for p in poses {
            map.push_node(*p, Vec::new(), 1.0);
        }
        map
    }

    pub fn submaps(&self) -> &[Submap] {
        &self.submaps
    }

    /// Local poses of the nodes (index = node id).
    pub fn nodes_local(&self) -> &[Pose2] {
        &self.nodes_local
    }

    /// Node `k`'s returns in its robot frame.
    pub fn node_points(&self, k: usize) -> &[[f64; 2]] {
        &self.points[k]
    }

    /// Node `k`'s tracking score.
    pub fn node_score(&self, k: usize) -> f64 {
        self.scores[k]
    }

    /// Path length from the first node to node `k`, if there is such a node.
    pub fn path_to(&self, k: usize) -> Option<f64> {
        self.path.get(k).copied()
    }

    /// A new node at tracked pose `local`, with its returns and tracking score; returns its id.
    pub(crate) fn push_node(&mut self, local: Pose2, points: Vec<[f64; 2]>, score: f64) -> usize {
        let path = match self.nodes_local.last() {
            None => 0.0,
            Some(before) => {
                let z = before.between(&local);
                self.path.last().copied().unwrap_or(0.0) + z.x.hypot(z.y)
            }
        };
        self.nodes_local.push(local);
        self.points.push(points);
        self.scores.push(score);
        self.path.push(path);
        self.nodes_local.len() - 1
    }

    pub(crate) fn push_submap(&mut self, submap: Submap) -> usize {
        self.submaps.push(submap);
        self.members.push(Vec::new());
        self.submaps.len() - 1
    }

    pub(crate) fn submap_mut(&mut self, s: usize) -> &mut Submap {
        &mut self.submaps[s]
    }

    /// Inserts node `node`'s returns into submap `s` at `pose`, the node's pose in the
    /// submap's frame.
    pub(crate) fn insert_node(&mut self, s: usize, node: usize, pose: &Pose2) -> crate::Result<()> {
        self.submaps[s].insert(pose, &self.points[node])?;
        self.members[s].push((node, *pose));
        Ok(())
    }

    /// The nodes inserted into submap `s` and their poses in its frame, in order.
    pub fn members(&self, s: usize) -> &[(usize, Pose2)] {
        &self.members[s]
    }

    /// A saved map rebuilt (`pipeline/state.rs`): the nodes (local pose, returns,
    /// tracking score) in order, then each submap (anchor, anchor's local pose, members
    /// and their poses) filled by the same inserts, and finished.
    pub(crate) fn restore(
        nodes: Vec<(Pose2, Vec<[f64; 2]>, f64)>,
        submaps: Vec<(usize, Pose2, Vec<(usize, Pose2)>)>,
        options: &crate::submap::SubmapOptions,
    ) -> crate::Result<MapStore> {
        let mut map = MapStore::default();
        for (local, points, score) in nodes {
            map.push_node(local, points, score);
        }
        for (anchor, anchor_local, members) in submaps {
            let s = map.push_submap(Submap::new(anchor, anchor_local, options)?);
            for (node, pose) in members {
                map.insert_node(s, node, &pose)?;
            }
            map.submap_mut(s).finish()?;
        }
        Ok(map)
    }
}
