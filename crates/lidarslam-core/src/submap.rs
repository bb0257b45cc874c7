//! Submaps: a fixed number of consecutive scans fused in the frame of their first
//! node (Hess et al. 2016, Sec. IV): a probability grid to match against, and the
//! fused points (one per voxel) for point-to-line refinement.
//!
//! A submap is rigid: its contents are stored in the frame of its anchor node, so
//! when the pose graph moves the anchor, the submap moves with it. Once finished
//! (it has all its scans) it is frozen: it keeps only its fused points, in their ICP
//! target (tens of kilobytes), and drops its grid. Loop closure rebuilds a grid and
//! its branch-and-bound pyramid from the fused points on demand
//! ([`Submap::bnb_target`]); the loop closer caches the few it is using. Keeping a
//! full-resolution grid and a 7-level pyramid for every finished submap cost
//! gigabytes on an hour-long log.

use std::sync::Arc;

use crate::error::Result;
use crate::geometry::Pose2;
use crate::grid::cell_set::CellSet;
use crate::grid::probability::{ProbabilityGrid, ProbabilityOptions};
use crate::grid::GridGeometry;
use crate::matching::branch_and_bound::BranchAndBoundTarget;
use crate::matching::icp::IcpTarget;

crate::options! {
    /// Submaps: a probability grid to match against and the fused points for ICP.
    pub struct SubmapOptions {
        /// Grid cell size, metres.
        pub cell_m: f64 = 0.05 => within(MIN_CELL_M, MAX_CELL_M);
        /// Blur of the grid's hits (the kernel's standard deviation), metres.
        internal sigma_m: f64 = 0.05 => within(0.0, 1.0);
        /// Grid value of unknown cells (and of everything outside the grid).
        internal unknown: f64 = 0.1 => fraction;
        /// Grid value of a hit (at least `unknown`).
        internal hit: f64 = 1.0 => fraction;
        /// Free border the grid keeps around its hits, metres.
        internal margin_m: f64 = 1.0 => within(0.0, 10.0);
        /// Fused points keep one point per voxel of this size, metres.
        internal voxel_m: f64 = 0.05 => positive;
        /// Neighbours fitted per line for point-to-line ICP.
        internal neighbours: usize = crate::matching::icp::DEFAULT_NEIGHBOURS => count_within(2, 64);
        /// Depth of the branch-and-bound pyramid of a finished submap's grid.
        internal pyramid_depth: usize = 7 => count_within(1, 16);
        /// Returns farther than this from the robot (metres) enter only the fused points
        /// for ICP, not the grid (nor the grids rebuilt for loop closure, nor the map). A
        /// grid covers every return it holds, so long outdoor returns would make each one
        /// hundreds of megabytes, while ICP gains most from exactly those far, sparse walls.
        pub grid_range_m: f64 = 30.0 => within(MIN_CELL_M, 200.0);
    }
    check Self::check_values;
}

impl SubmapOptions {
    /// Checks what one field's check cannot: a hit is worth at least an unknown cell, and
    /// the grid around one scan stays within
    /// [`MAX_SCAN_GRID_CELLS`](crate::options::MAX_SCAN_GRID_CELLS).
    fn check_values(&self, section: &str) -> crate::Result<()> {
        use crate::options::{apply_check, MAX_SCAN_GRID_CELLS};
        apply_check(
            &self.hit,
            |hit: &f64| {
                if *hit >= self.unknown {
                    Ok(())
                } else {
                    Err(format!("must be >= unknown ({})", self.unknown))
                }
            },
            section,
            "hit",
        )?;
        let side = 2.0 * (self.grid_range_m + self.margin_m) / self.cell_m;
        apply_check(
            &self.grid_range_m,
            |_: &f64| {
                if side * side <= MAX_SCAN_GRID_CELLS {
                    Ok(())
                } else {
                    Err(format!(
                        "with cell_m = {} and the grid's {} m margin, a grid of {side:.0} x \
                         {side:.0} cells around one scan (at most {MAX_SCAN_GRID_CELLS:.3e} cells)",
                        self.cell_m, self.margin_m
                    ))
                }
            },
            section,
            "grid_range_m",
        )
    }

    /// The probability grid's kernel and values.
    pub fn grid(&self) -> ProbabilityOptions {
        ProbabilityOptions {
            sigma: self.sigma_m,
            unknown: self.unknown as f32,
            hit: self.hit as f32,
            margin: self.margin_m,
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
    /// Fused points within `grid_range` of the robot that inserted them...
    points: Vec<[f64; 2]>,
    /// ...and beyond it (ICP only).
    far_points: Vec<[f64; 2]>,
    voxels: CellSet,
    grid_range: f64,
    neighbours: usize,
    /// Shared with the loop-closure searches running in the background (see `loop_closure::LoopCloser::plan`).
    icp: Option<Arc<IcpTarget>>,
    /// The target an insert made stale: the next one reuses its lines away from the
    /// points added since ([`IcpTarget::extended`]).
    previous: Option<Arc<IcpTarget>>,
    /// How many near and far points the last target built (`icp` or `previous`) holds,
    /// near ones first; once finished, `built.0` of the target's points are near ones.
    built: (usize, usize),
    finished: bool,
    depth: usize,
    /// Each inserted scan's origin and its returns within `grid_range` (submap frame),
    /// kept until the submap is finished to build `seen`.
    rays: Vec<([f64; 2], Vec<[f64; 2]>)>,
    /// Where the submap's scans saw (built when it is finished).
    seen: Option<Arc<SeenMask>>,
}

/// Cell of a submap's [`SeenMask`], metres: about the gap between neighbouring beams one
/// degree apart at the 30 m grid range, so that a fan of rays leaves no holes.
pub const SEEN_CELL: f64 = 0.5;

/// The cells a submap's scans saw: those their rays crossed or ended in, on a coarse
/// grid of [`SEEN_CELL`]. A scan of the place seen from elsewhere (a corridor driven the
/// other way round, with a lidar that looks ahead) shares only part of its view with the
/// submap; its points beyond what the submap saw say nothing about the match.
#[derive(Clone, Debug)]
pub struct SeenMask {
    min: [f64; 2],
    width: usize,
    height: usize,
    bits: Vec<u64>,
}

impl SeenMask {
    /// The cells crossed by the rays from each origin to each of its points.
    pub fn from_rays(rays: &[([f64; 2], Vec<[f64; 2]>)]) -> SeenMask {
        let all = rays
            .iter()
            .flat_map(|(o, pts)| std::iter::once(*o).chain(pts.iter().copied()));
        let Ok(b) = crate::grid::bounding_box(all) else {
            return SeenMask {
                min: [0.0, 0.0],
                width: 0,
                height: 0,
                bits: Vec::new(),
            };
        };
        let min = [b[0] - SEEN_CELL, b[1] - SEEN_CELL];
        let width = ((b[2] - min[0]) / SEEN_CELL).ceil() as usize + 2;
        let height = ((b[3] - min[1]) / SEEN_CELL).ceil() as usize + 2;
        let mut mask = SeenMask {
            min,
            width,
            height,
            bits: vec![0; (width * height).div_ceil(64)],
        };
        for (o, pts) in rays {
            for p in pts {
                // Steps of half a cell cross every cell the ray passes through (up to a
                // corner's clip).
                let (dx, dy) = (p[0] - o[0], p[1] - o[1]);
                let n = (dx.hypot(dy) / (0.5 * SEEN_CELL)).ceil() as usize;
                for k in 0..=n {
                    let t = if n == 0 { 1.0 } else { k as f64 / n as f64 };
                    mask.set([o[0] + t * dx, o[1] + t * dy]);
                }
            }
        }
        mask
    }

    fn index(&self, p: [f64; 2]) -> Option<usize> {
        let x = ((p[0] - self.min[0]) / SEEN_CELL).floor();
        let y = ((p[1] - self.min[1]) / SEEN_CELL).floor();
        (x >= 0.0 && y >= 0.0 && (x as usize) < self.width && (y as usize) < self.height)
            .then(|| y as usize * self.width + x as usize)
    }

    fn set(&mut self, p: [f64; 2]) {
        if let Some(i) = self.index(p) {
            self.bits[i / 64] |= 1 << (i % 64);
        }
    }

    /// Did the submap's scans see the cell of `p` (submap frame)?
    pub fn contains(&self, p: [f64; 2]) -> bool {
        self.index(p)
            .is_some_and(|i| self.bits[i / 64] & (1 << (i % 64)) != 0)
    }
}

impl Submap {
    pub fn new(anchor: usize, anchor_local: Pose2, options: &SubmapOptions) -> Result<Submap> {
        crate::options::Options::validate(options, "slam.frontend.submap")?;
        let res = options.cell_m;
        let half = 2.0;
        let n = (2.0 * half / res).ceil() as usize;
        let geometry = GridGeometry::new([-half, -half], 1.0 / res, n, n)?;
        Ok(Submap {
            anchor,
            anchor_local,
            scans: 0,
            grid: Some(ProbabilityGrid::new(geometry, options.grid())?),
            grid_options: options.grid(),
            resolution: res,
            points: Vec::new(),
            far_points: Vec::new(),
            voxels: CellSet::new(options.voxel_m),
            grid_range: options.grid_range_m,
            neighbours: options.neighbours,
            icp: None,
            previous: None,
            built: (0, 0),
            finished: false,
            depth: options.pyramid_depth,
            rays: Vec::new(),
            seen: None,
        })
    }

    /// A submap that is a given map (the localizer's, `localization.rs`): `points`, its
    /// occupied places in the map's frame, are its fused points and its grid's hits. It
    /// is anchored at node 0 at the origin and is not inserted into by the localizer.
    pub fn fixed(points: Vec<[f64; 2]>, options: &SubmapOptions) -> Result<Submap> {
        let mut submap = Submap::new(0, Pose2::IDENTITY, options)?;
        let grid = ProbabilityGrid::from_points(&points, 1.0 / options.cell_m, options.grid())?;
        submap.grid = Some(grid);
        submap.points = points;
        submap.scans = 1;
        Ok(submap)
    }

    /// Inserts a scan (`points` in the robot frame) taken at `pose` in the submap frame.
    pub fn insert(&mut self, pose: &Pose2, points: &[[f64; 2]]) -> Result<()> {
        let Some(grid) = self.grid.as_mut() else {
            return Ok(()); // finished: frozen
        };
        let r2 = self.grid_range * self.grid_range;
        let near = |p: &[f64; 2]| crate::geometry::within(p, r2);
        if points.iter().all(near) {
            grid.insert_points(pose, points)?;
        } else {
            let near_points: Vec<[f64; 2]> = points.iter().copied().filter(near).collect();
            grid.insert_points(pose, &near_points)?;
        }
        let mut ends = Vec::with_capacity(points.len());
        for (q, p) in points.iter().zip(pose.transform_points(points)) {
            let is_near = near(q);
            if is_near {
                ends.push(p);
            }
            if self.voxels.insert(p) {
                if is_near {
                    self.points.push(p)
                } else {
                    self.far_points.push(p)
                }
            }
        }
        self.rays.push(([pose.x, pose.y], ends));
        self.scans += 1;
        if let Some(icp) = self.icp.take() {
            self.previous = Some(icp);
        }
        Ok(())
    }

    /// The grid of an active submap (`None` once finished).
    pub fn grid(&self) -> Option<&ProbabilityGrid> {
        self.grid.as_ref()
    }

    /// The fused points within `grid_range`, in the order they were added (a finished
    /// submap's are kept by its ICP target only, ahead of the far ones).
    pub fn points(&self) -> &[[f64; 2]] {
        match (&self.icp, self.finished) {
            (Some(icp), true) => &icp.points()[..self.built.0],
            _ => &self.points,
        }
    }

    /// The ICP target of the fused points (rebuilt after an insert).
    pub fn icp_target(&mut self) -> Result<&IcpTarget> {
        if self.icp.is_none() {
            let (near, far) = (self.points.len(), self.far_points.len());
            let all: std::borrow::Cow<[[f64; 2]]> = if far == 0 {
                (&self.points[..]).into()
            } else {
                [&self.points[..], &self.far_points[..]].concat().into()
            };
            let (old_near, old_far) = self.built;
            let target = match &self.previous {
                // Near points, then far ones, each list only ever appended to.
                Some(previous) => previous.extended(&all, self.neighbours, |i| {
                    if i < old_near {
                        Some(i)
                    } else if i >= near && i < near + old_far {
                        Some(old_near + (i - near))
                    } else {
                        None
                    }
                })?,
                None => IcpTarget::new(&all, self.neighbours)?,
            };
            self.icp = Some(Arc::new(target));
            self.previous = None;
            self.built = (near, far);
        }
        Ok(self.icp.as_ref().expect("just built"))
    }

    /// Freezes the submap: builds its ICP target and drops its grid.
    pub fn finish(&mut self) -> Result<()> {
        if !self.finished {
            self.icp_target()?;
            self.grid = None;
            self.voxels.clear();
            self.points = Vec::new(); // the ICP target holds a copy, in the same order
            self.far_points = Vec::new();
            self.seen = Some(Arc::new(SeenMask::from_rays(&self.rays)));
            self.rays = Vec::new();
            self.finished = true;
        }
        Ok(())
    }

    pub fn is_finished(&self) -> bool {
        self.finished
    }

    /// A branch-and-bound target (grid from the fused points, and its pyramid).
    pub fn bnb_target(&self) -> Result<BranchAndBoundTarget> {
        bnb_from_points(
            self.points(),
            self.resolution,
            self.grid_options,
            self.depth,
        )
    }

    /// A coarse branch-and-bound target over the fused points (see
    /// [`LoopTarget::build_coarse_bnb`]): the frontend's wide search.
    pub fn coarse_bnb_target(&self, resolution: f64) -> Result<BranchAndBoundTarget> {
        self.coarse_bnb_target_at_depth(resolution, self.depth)
    }

    /// [`Submap::coarse_bnb_target`] with a pyramid of `depth` levels.
    pub fn coarse_bnb_target_at_depth(
        &self,
        resolution: f64,
        depth: usize,
    ) -> Result<BranchAndBoundTarget> {
        bnb_from_points(
            self.points(),
            resolution,
            coarse_grid_options(self.grid_options, resolution),
            depth,
        )
    }

    /// What a loop-closure search of this finished submap needs, shareable with another
    /// thread (`None` while the submap is active): its ICP target, grid range, and the
    /// recipe of its branch-and-bound target (see [`LoopTarget::build_bnb`]).
    pub fn loop_target(&self) -> Option<LoopTarget> {
        match (&self.icp, self.finished) {
            (Some(icp), true) => Some(LoopTarget {
                icp: Arc::clone(icp),
                seen: Arc::clone(self.seen.as_ref().expect("built when finished")),
                near: self.built.0,
                resolution: self.resolution,
                grid_options: self.grid_options,
                depth: self.depth,
                grid_range: self.grid_range,
            }),
            _ => None,
        }
    }

    /// Returns farther than this from the robot are not in the grid (see [`SubmapOptions`]).
    pub fn grid_range(&self) -> f64 {
        self.grid_range
    }

    /// The centroid of a finished submap's points within its grid range (anchor frame):
    /// the middle of what its scans saw. `None` while active or empty.
    pub fn view_centroid(&self) -> Option<[f64; 2]> {
        crate::geometry::centroid(self.loop_target()?.points().iter().copied())
    }

    /// The ICP target if it is built (finished submaps always have one).
    pub fn built_icp_target(&self) -> Option<&IcpTarget> {
        self.icp.as_deref()
    }
}

/// A finished submap's data for loop closure, owned (cheap to clone: the points are
/// shared), so that searches can run on another thread while tracking goes on.
#[derive(Clone)]
pub struct LoopTarget {
    pub icp: Arc<IcpTarget>,
    /// Where the submap's scans saw.
    pub seen: Arc<SeenMask>,
    near: usize,
    resolution: f64,
    grid_options: ProbabilityOptions,
    depth: usize,
    pub grid_range: f64,
}

impl LoopTarget {
    /// The submap's fused points within its grid range.
    pub fn points(&self) -> &[[f64; 2]] {
        &self.icp.points()[..self.near]
    }

    /// The same branch-and-bound target as [`Submap::bnb_target`].
    pub fn build_bnb(&self) -> Result<BranchAndBoundTarget> {
        bnb_from_points(
            self.points(),
            self.resolution,
            self.grid_options,
            self.depth,
        )
    }

    /// A coarse branch-and-bound target over the same points: cells of `resolution`
    /// metres, the kernel widened to two cells (a candidate lies up to half a cell and half
    /// an angular step from the truth), `depth` levels (the global search).
    pub fn build_coarse_bnb(&self, resolution: f64, depth: usize) -> Result<BranchAndBoundTarget> {
        let options = coarse_grid_options(self.grid_options, resolution);
        bnb_from_points(self.points(), resolution, options, depth)
    }
}

/// A coarse grid's kernel: widened to two cells (a candidate lies up to half a cell and
/// half an angular step from the truth).
fn coarse_grid_options(options: ProbabilityOptions, resolution: f64) -> ProbabilityOptions {
    ProbabilityOptions {
        sigma: options.sigma.max(2.0 * resolution),
        ..options
    }
}

fn bnb_from_points(
    points: &[[f64; 2]],
    resolution: f64,
    options: ProbabilityOptions,
    depth: usize,
) -> Result<BranchAndBoundTarget> {
    BranchAndBoundTarget::new(
        ProbabilityGrid::from_points(points, 1.0 / resolution, options)?,
        depth,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The seen mask holds the cells the rays crossed and ended in, and nothing beside
    /// or beyond them.
    #[test]
    fn the_seen_mask_holds_what_the_rays_crossed() {
        let rays = vec![([0.0, 0.0], vec![[10.0, 0.0], [0.0, 4.0]])];
        let mask = SeenMask::from_rays(&rays);
        for x in [0.1, 2.6, 5.0, 7.4, 9.9] {
            assert!(mask.contains([x, 0.1]), "{x}");
        }
        for y in [0.3, 2.0, 3.9] {
            assert!(mask.contains([0.1, y]), "{y}");
        }
        assert!(!mask.contains([5.0, 1.2]) && !mask.contains([3.0, 3.0]));
        assert!(!mask.contains([11.2, 0.1]) && !mask.contains([0.1, 5.2]));
        assert!(!mask.contains([-40.0, 0.0]));
        let empty = SeenMask::from_rays(&[]);
        assert!(!empty.contains([0.0, 0.0]));
    }

    /// Returns beyond `grid_range` reach ICP's points, never a grid: neither the active
    /// submap's nor the one rebuilt for loop closure, which stay the size of the near
    /// returns.
    #[test]
    fn far_returns_enter_icp_only() {
        let options = SubmapOptions {
            grid_range_m: 10.0,
            ..SubmapOptions::default()
        };
        let mut submap = Submap::new(0, Pose2::IDENTITY, &options).unwrap();
        let near: Vec<[f64; 2]> = (0..40).map(|k| [3.0, -1.0 + 0.05 * k as f64]).collect();
        let far = [[40.0, 0.0], [0.0, -35.0]];
        let scan: Vec<[f64; 2]> = near.iter().chain(far.iter()).copied().collect();
        let pose = Pose2::new(0.5, 0.0, 0.0);
        submap.insert(&pose, &scan).unwrap();
        let extent = |g: &ProbabilityGrid| {
            let g = g.geometry();
            (g.width.max(g.height) as f64) / g.resolution
        };
        assert!(
            extent(submap.grid().unwrap()) < 10.0,
            "{}",
            extent(submap.grid().unwrap())
        );
        assert_eq!(submap.points().len(), near.len());
        submap.finish().unwrap();
        assert_eq!(submap.points().len(), near.len());
        let icp = submap.built_icp_target().unwrap().points();
        let shared = submap.loop_target().unwrap();
        assert_eq!(shared.points(), submap.points());
        assert_eq!(
            format!("{:?}", shared.build_bnb().unwrap().grid().geometry()),
            format!("{:?}", submap.bnb_target().unwrap().grid().geometry())
        );
        assert_eq!(icp.len(), near.len() + far.len());
        assert!(icp.contains(&[40.5, 0.0]) && icp.contains(&[0.5, -35.0]));
        let target = submap.bnb_target().unwrap();
        assert!(extent(target.grid()) < 10.0, "{}", extent(target.grid()));
    }
}
