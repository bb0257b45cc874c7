//! Step 4 of loop closure: which of a node's found closures enter the graph, against the
//! current estimate and each other
//! ([`LoopCloser::decide`]).

use super::{Found, LoopCloser, Planned, State, Tentative};
use crate::error::Result;
use crate::geometry::Pose2;

/// An accepted closure: node `node`'s pose `pose` in the frame of node `anchor`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Accepted {
    pub anchor: usize,
    pub node: usize,
    pub pose: Pose2,
}

impl LoopCloser {
    /// Decides on what the searches `planned` found: returns the closures to add to the
    /// graph, in order (some of them earlier closures that a new one confirms).
    pub fn decide(
        &mut self,
        state: State<'_>,
        planned: Planned,
        found: Found,
    ) -> Result<Vec<Accepted>> {
        let Planned { node, jobs } = planned;
        // A failed search fails the node before anything is decided: no closure enters
        // the log that the caller would not add to the graph.
        if let Some(Err(e)) = found.iter().find(|r| r.is_err()) {
            return Err(e.clone());
        }
        let lc = self.options;
        let (estimate, submaps) = (state.estimate, state.map.submaps());
        let mut accepted = Vec::new();
        // Where each global closure puts the node; if two disagree, the place is ambiguous
        // (a look-alike room or corridor elsewhere) and none is kept.
        let placed: Vec<Pose2> = jobs
            .iter()
            .zip(&found)
            .filter_map(|(&(s, window), result)| match (window, result) {
                (None, Ok(Some(c))) => Some(estimate[submaps[s].anchor].compose(&c.pose)),
                _ => None,
            })
            .collect();
        let ambiguous = placed.iter().any(|a| {
            placed
                .iter()
                .any(|b| !self.within_confirm_tolerance(&a.between(b)))
        });
        for ((s, window), result) in jobs.into_iter().zip(found) {
            let global = window.is_none();
            if global {
                self.stats.global_searches += 1;
            } else {
                self.stats.loop_searches += 1;
            }
            let Some(c) = result? else { continue };
            if global && ambiguous {
                self.stats.global_ambiguous += 1;
                continue;
            }
            let anchor = submaps[s].anchor;
            let checked = window.is_none_or(|w| lc.is_grown(&w)) || lc.confirm_all;
            if !global
                && (!checked
                    || lc.confirm_within == 0
                    || self.agrees_with_estimate(estimate, anchor, node, &c.pose))
            {
                self.accept(&mut accepted, anchor, node, c.pose);
                continue;
            }
            // A closure that moves the node (one found in a grown window, or any with
            // `confirm_all`), and every global one, waits for a second one, from another
            // node, that agrees with it through the tracking between the two nodes. How
            // far it moves the node does not matter: drift is what a closure corrects.
            self.tentative
                .retain(|t| t.node + lc.confirm_within >= node);
            let mut confirmed = false;
            for k in 0..self.tentative.len() {
                let t = self.tentative[k];
                if t.node == node || !self.agrees(state, &t, anchor, node, &c.pose) {
                    continue;
                }
                confirmed = true;
                if !t.accepted {
                    self.tentative[k].accepted = true;
                    self.stats.global_closures += t.global as usize;
                    self.accept(&mut accepted, t.anchor, t.node, t.pose);
                }
            }
            if confirmed {
                self.stats.global_closures += global as usize;
                self.accept(&mut accepted, anchor, node, c.pose);
            }
            self.tentative.push(Tentative {
                node,
                anchor,
                pose: c.pose,
                accepted: confirmed,
                global,
            });
        }
        Ok(accepted)
    }

    /// Records an accepted closure (later decisions measure the unclosed path from it).
    fn accept(&mut self, out: &mut Vec<Accepted>, anchor: usize, node: usize, pose: Pose2) {
        if self
            .untied_from
            .is_some_and(|start| anchor < start && node >= start)
        {
            self.untied_from = None;
        }
        self.closure_log.push((anchor, node));
        out.push(Accepted { anchor, node, pose });
    }

    /// Does a closure (node `node`'s pose `pose` in node `anchor`'s frame) agree with the
    /// current estimate within the confirmation tolerance? Then it moves nothing much and
    /// needs no confirmation.
    fn agrees_with_estimate(
        &self,
        estimate: &[Pose2],
        anchor: usize,
        node: usize,
        pose: &Pose2,
    ) -> bool {
        self.within_confirm_tolerance(&estimate[anchor].between(&estimate[node]).between(pose))
    }

    /// Do tentative closure `t` and a closure of `node` (pose `pose` in the frame of node
    /// `anchor`) agree? Through the closures, `node` in `t.node`'s frame is
    /// `t.pose^-1 * (x_t.anchor^-1 x_anchor) * pose`; through tracking it is the local
    /// poses' relative pose, precise over the short stretch between them.
    fn agrees(
        &self,
        state: State<'_>,
        t: &Tentative,
        anchor: usize,
        node: usize,
        pose: &Pose2,
    ) -> bool {
        let nodes = state.estimate;
        let via_closures = t
            .pose
            .inverse()
            .compose(&nodes[t.anchor].between(&nodes[anchor]))
            .compose(pose);
        let local = state.map.nodes_local();
        let via_tracking = local[t.node].between(&local[node]);
        self.within_confirm_tolerance(&via_tracking.between(&via_closures))
    }

    fn within_confirm_tolerance(&self, d: &Pose2) -> bool {
        let (linear, angular) = (self.options.confirm_m, self.options.confirm_deg.rad());
        d.x.hypot(d.y) <= linear && d.theta.abs() <= angular
    }
}

#[cfg(test)]
mod tests;
