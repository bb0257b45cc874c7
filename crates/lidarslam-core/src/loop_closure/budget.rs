//! A budget of loop-closure searches per stretch of path: a submap the last few metres
//! already tied to the estimate is not searched again.
//!
//! Along a revisit every search node (one in `every`) is searched against the same
//! nearest submaps, and each search finds what the last one found: the same place, where
//! the estimate already puts it. The searches are the costliest work of the system, and
//! these add nothing the last closure did not. So once a closure of a node less than
//! `tied_path_m` of path back agreed with the estimate (within the confirmation
//! tolerance), its submap keeps its slot among the nearest but is not searched. Only
//! agreeing closures tie: one that moved its node says the estimate there is still being
//! corrected (a drifted loop closing), and the closures after it are what confirms and
//! completes the correction. For the same reason nothing is spared while a closure that
//! disagreed with the estimate waits for confirmation (or was contradicted) within
//! `confirm_within` nodes: the place is contested, and what the next nodes find there
//! decides it. Cartographer bounds the same work by sampling the constraint searches at a
//! fixed ratio (Hess et al. 2016, Sec. V); this spends it where the place is not yet tied
//! instead. The budget is per metre, not per node, so a sparse log (a node a metre)
//! searches nearly as before. Measured in BENCHMARKS.md, "A closure budget".

use std::collections::BTreeSet;

use super::LoopCloser;
use crate::map_store::MapStore;

impl LoopCloser {
    /// Records that an accepted closure of `node` to the submap anchored at `anchor`
    /// agreed with the estimate.
    pub(super) fn tie(&mut self, anchor: usize, node: usize) {
        self.agreed.push((anchor, node));
    }

    /// The anchors of the submaps that an agreeing closure tied to a node less than
    /// `tied_path_m` of path before `node` (none with 0).
    pub(super) fn tied_anchors(&self, map: &MapStore, node: usize) -> BTreeSet<usize> {
        // While a closure that disagreed with the estimate waits for confirmation, the
        // place is contested, and every search is evidence for or against it.
        let budget = self.options.tied_path_m;
        if budget <= 0.0 || self.waiting(node).next().is_some() {
            return BTreeSet::new();
        }
        let here = map.path_to(node).unwrap_or(0.0);
        // Closures are decided in node order, so the recent ones are at the end.
        self.agreed
            .iter()
            .rev()
            .take_while(|&&(_, n)| map.path_to(n).is_some_and(|p| here - p < budget))
            .map(|&(anchor, _)| anchor)
            .collect()
    }
}
