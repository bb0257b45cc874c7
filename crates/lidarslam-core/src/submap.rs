//! Submaps: a fixed number of consecutive scans fused in the frame of their first
//! node (Hess et al. 2016, Sec. IV): a probability grid to match against, and the
//! fused points (one per voxel) for point-to-line refinement.
//!
//! A submap is rigid: its contents are stored in the frame of its anchor node, so
//! when the pose graph moves the anchor, the submap moves with it. Once finished
//! (it has all its scans) it is frozen: it keeps only its fused points, in their ICP
//! target (tens of kilobytes), and drops its grid. Loop closure rebuilds a grid and
//! its branch-and-bound pyramid from the fused points on demand
//! ([`Submap::bnb_target`]); the pipeline caches the few it is using. Keeping a
//! full-resolution grid and a 7-level pyramid for every finished submap cost
//! gigabytes on an hour-long log.

use std::collections::HashSet;

use crate::error::Result;
use crate::geometry::Pose2;
use crate::grid::probability::{ProbabilityGrid, ProbabilityOptions};
use crate::grid::GridGeometry;
use crate::matching::branch_and_bound::BranchAndBoundTarget;
use crate::matching::icp::IcpTarget;

/// Options of a submap.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SubmapOptions {
    /// Grid cell size, metres.
    pub resolution: f64,
    /// Probability grid kernel and values.
    pub grid: ProbabilityOptions,
    /// Fused points keep one point per voxel of this size, metres.
    pub voxel: f64,
    /// Neighbours fitted per line for point-to-line ICP.
    pub neighbours: usize,
    /// Depth of the branch-and-bound pyramid.
    pub pyramid_depth: usize,
}

impl Default for SubmapOptions {
    fn default() -> Self {
        SubmapOptions {
            resolution: 0.05,
            grid: ProbabilityOptions { sigma: 0.05, unknown: 0.1, hit: 1.0, margin: 1.0 },
            voxel: 0.05,
            neighbours: 5,
            pyramid_depth: 7,
        }
    }
}

/// A submap in the frame of its anchor node.
pub struct Submap {
    /// The pose-graph node whose frame the submap is in.
    pub anchor: usize,
    /// The anchor's pose in the frontend's local frame.
    pub anchor_local: Pose2,
    /// Scans inserted so far.
    pub scans: usize,
    /// The grid while the submap is active; `None` once finished.
    grid: Option<ProbabilityGrid>,
    grid_options: crate::grid::probability::ProbabilityOptions,
    resolution: f64,
    points: Vec<[f64; 2]>,
    voxels: HashSet<(i64, i64)>,
    voxel: f64,
    neighbours: usize,
    icp: Option<IcpTarget>,
    finished: bool,
    depth: usize,
}

impl Submap {
    pub fn new(anchor: usize, anchor_local: Pose2, options: &SubmapOptions) -> Result<Submap> {
        let res = crate::error::positive("submap resolution", options.resolution)?;
        crate::error::positive("submap voxel", options.voxel)?;
        let half = 2.0;
        let n = (2.0 * half / res).ceil() as usize;
        let geometry = GridGeometry::new([-half, -half], 1.0 / res, n, n)?;
        Ok(Submap {
            anchor,
            anchor_local,
            scans: 0,
            grid: Some(ProbabilityGrid::new(geometry, options.grid)?),
            grid_options: options.grid,
            resolution: res,
            points: Vec::new(),
            voxels: HashSet::new(),
            voxel: options.voxel,
            neighbours: options.neighbours,
            icp: None,
            finished: false,
            depth: options.pyramid_depth,
        })
    }

    /// Inserts a scan (`points` in the robot frame) taken at `pose` in the submap frame.
    pub fn insert(&mut self, pose: &Pose2, points: &[[f64; 2]]) -> Result<()> {
        let Some(grid) = self.grid.as_mut() else {
            return Ok(()); // finished: frozen
        };
        grid.insert_points(pose, points)?;
        for p in pose.transform_points(points) {
            if self.voxels.insert(((p[0] / self.voxel).floor() as i64, (p[1] / self.voxel).floor() as i64)) {
                self.points.push(p);
            }
        }
        self.scans += 1;
        self.icp = None;
        Ok(())
    }

    /// The grid of an active submap (`None` once finished).
    pub fn grid(&self) -> Option<&ProbabilityGrid> {
        self.grid.as_ref()
    }

    /// The fused points, in the order they were added (a finished submap's are kept by
    /// its ICP target only).
    pub fn points(&self) -> &[[f64; 2]] {
        match (&self.icp, self.finished) {
            (Some(icp), true) => icp.points(),
            _ => &self.points,
        }
    }

    /// The ICP target of the fused points (rebuilt after an insert).
    pub fn icp_target(&mut self) -> Result<&IcpTarget> {
        if self.icp.is_none() {
            self.icp = Some(IcpTarget::new(&self.points, self.neighbours)?);
        }
        Ok(self.icp.as_ref().expect("just built"))
    }

    /// Freezes the submap: builds its ICP target and drops its grid.
    pub fn finish(&mut self) -> Result<()> {
        if !self.finished {
            self.icp_target()?;
            self.grid = None;
            self.voxels = HashSet::new();
            self.points = Vec::new(); // the ICP target holds a copy, in the same order
            self.finished = true;
        }
        Ok(())
    }

    pub fn is_finished(&self) -> bool {
        self.finished
    }

    /// A branch-and-bound target (grid from the fused points, and its pyramid).
    pub fn bnb_target(&self) -> Result<BranchAndBoundTarget> {
        let grid = ProbabilityGrid::from_points(self.points(), 1.0 / self.resolution, self.grid_options)?;
        BranchAndBoundTarget::new(grid, self.depth)
    }

    /// The ICP target if it is built (finished submaps always have one).
    pub fn built_icp_target(&self) -> Option<&IcpTarget> {
        self.icp.as_ref()
    }
}
