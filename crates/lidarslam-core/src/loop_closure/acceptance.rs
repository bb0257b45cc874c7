//! Step 4 of loop closure: which of a node's found closures enter the graph, against the
//! current estimate and each other
//! ([`LoopCloser::decide`]).

use std::collections::BTreeSet;

use super::{consistency, Found, LoopCloser, Planned, State, Tentative};
use crate::error::Result;
use crate::geometry::Pose2;

/// An accepted closure: node `node`'s pose `pose` in the frame of node `anchor`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Accepted {
    pub anchor: usize,
    pub node: usize,
    pub pose: Pose2,
}

/// A closure contradicts another when they miss each other by more than this many times
/// the tolerance within which they agree: in between, the mismatch is neither agreement
/// nor contradiction (the estimate between two anchors moves by about a tolerance from
/// one optimization to the next).
const CONTRADICTION: f64 = 2.0;

/// What [`LoopCloser::consistent_set`] makes of a candidate closure.
#[derive(Debug, PartialEq)]
enum Decision {
    /// It enters the graph with the first entries of `tentative` (they agree with it and
    /// with each other); the second ones, accepted closures it contradicts, leave it.
    Accept(Vec<usize>, Vec<usize>),
    /// No closure agrees with it yet.
    Wait,
    /// A larger consistent set of accepted closures contradicts it.
    Contradicted,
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
            let agreed = self.agrees_with_estimate(estimate, anchor, node, &c.pose);
            if !global && (!checked || lc.confirm_within == 0 || agreed) {
                if agreed {
                    self.accept_agreeing(&mut accepted, anchor, node, c.pose);
                } else {
                    self.accept(&mut accepted, anchor, node, c.pose);
                }
                continue;
            }
            // A closure that moves the node (one found in a grown window, or any with
            // `confirm_all`), and every global one, waits for a second one, from another
            // node, that agrees with it through the tracking between the two nodes. How
            // far it moves the node does not matter: drift is what a closure corrects.
            // Then it and the closures agreeing with it enter the graph together, if no
            // larger consistent set of accepted closures nearby contradicts them
            // (`consistency.rs`).
            self.forget_before(node);
            let candidate = Tentative {
                node,
                anchor,
                pose: c.pose,
                accepted: false,
                global,
                agreed: false,
            };
            let confirmed = match self.consistent_set(state, &candidate) {
                Decision::Accept(members, rivals) => {
                    for k in rivals {
                        let t = &mut self.tentative[k];
                        t.accepted = false;
                        self.retracted.push((t.anchor, t.node));
                        self.retracted_all.insert((t.anchor, t.node));
                        self.stats.retracted += 1;
                    }
                    for k in members {
                        let t = self.tentative[k];
                        if !t.accepted {
                            self.tentative[k].accepted = true;
                            self.stats.global_closures += t.global as usize;
                            self.accept(&mut accepted, t.anchor, t.node, t.pose);
                        }
                    }
                    self.stats.global_closures += global as usize;
                    self.accept(&mut accepted, anchor, node, c.pose);
                    true
                }
                Decision::Contradicted => {
                    self.stats.inconsistent += 1;
                    false
                }
                Decision::Wait => false,
            };
            self.tentative.push(Tentative {
                node,
                anchor,
                pose: c.pose,
                accepted: confirmed,
                global,
                agreed: false,
            });
        }
        Ok(accepted)
    }

    /// Does candidate `c` join a consistent set that enters the graph? Its partners: the
    /// closures of other nodes within `confirm_within` nodes of it that agree with it
    /// ([`Self::agrees`]). Without one it waits. With them, the accepted closures of nodes
    /// within `confirm_within` of any of them that contradict it (beyond the tolerance
    /// grown by drift over the distance between the anchors, [`Self::contradicts`]) are its
    /// rivals; `c` enters with the largest mutually consistent set of its partners only
    /// if that set, `c` included, is larger than every consistent set of partners and
    /// rivals without it, counted in nodes (a tie is not enough: a look-alike place gives
    /// a pair), and then its rivals leave the graph: of two sets that contradict each
    /// other, the larger stays.
    fn consistent_set(&self, state: State<'_>, c: &Tentative) -> Decision {
        let within = self.options.confirm_within;
        let others = |k: &usize| self.tentative[*k].node != c.node;
        let partners: Vec<usize> = (0..self.tentative.len())
            .filter(others)
            .filter(|&k| {
                let t = &self.tentative[k];
                !t.agreed
                    && t.node + within >= c.node
                    && self.agrees(state, t, c.anchor, c.node, &c.pose)
            })
            .collect();
        let Some(earliest) = partners.iter().map(|&k| self.tentative[k].node).min() else {
            return Decision::Wait;
        };
        let ties = self.ties();
        let rivals: Vec<usize> = (0..self.tentative.len())
            .filter(others)
            .filter(|&k| {
                let t = &self.tentative[k];
                t.accepted
                    && t.node + within >= earliest
                    && !partners.contains(&k)
                    && self.contradicts(state, &ties, t, c)
            })
            .collect();
        let agree = |i: usize, j: usize| {
            let (a, b) = (&self.tentative[i], &self.tentative[j]);
            self.agrees(state, a, b.anchor, b.node, &b.pose)
        };
        let with_c: Vec<usize> =
            consistency::largest_clique(partners.len(), |i, j| agree(partners[i], partners[j]))
                .into_iter()
                .map(|i| partners[i])
                .collect();
        if rivals.is_empty() {
            return Decision::Accept(with_c, rivals);
        }
        let all: Vec<usize> = partners.iter().chain(&rivals).copied().collect();
        let without_c = consistency::largest_clique(all.len(), |i, j| agree(all[i], all[j]));
        // Sets are compared by the nodes that made them: two closures of one node to
        // neighbouring submaps are one view of the place, not two.
        let node_of = |k: usize| self.tentative[k].node;
        let with: BTreeSet<usize> = with_c.iter().map(|&k| node_of(k)).chain([c.node]).collect();
        let without: BTreeSet<usize> = without_c.iter().map(|&i| node_of(all[i])).collect();
        if with.len() > without.len() {
            Decision::Accept(with_c, rivals)
        } else {
            Decision::Contradicted
        }
    }

    /// Does accepted closure `t` contradict candidate `c` beyond what drift between their
    /// anchors allows? The tolerance of [`Self::agrees`], grown by `drift_rate` times the
    /// stretch of tracking that closures do not tie between the two anchors
    /// ([`consistency::tied_distance`]): the map between two places tied only by a long
    /// stretch of tracking is as wrong as drift has made it, and the closure correcting
    /// that drift must not be taken for a contradiction. Only the closures the estimate
    /// reflects tie: one accepted since the last optimization has not yet moved it.
    /// `ties`: [`Self::ties`].
    fn contradicts(
        &self,
        state: State<'_>,
        ties: &[(usize, usize)],
        t: &Tentative,
        c: &Tentative,
    ) -> bool {
        let d = self.mismatch(state, t, c.anchor, c.node, &c.pose);
        let tied = if t.anchor == c.anchor {
            0.0
        } else {
            consistency::tied_distance(state.map, ties, t.anchor, c.anchor)
        };
        let grow = CONTRADICTION
            * (1.0 + self.options.global.drift_rate * tied / self.options.confirm_m.max(1e-9));
        !self.within_tolerance(&d, grow)
    }

    /// The accepted closures, as (anchor, node), that a larger consistent set has
    /// contradicted since the last call: they are to leave the graph.
    pub fn take_retracted(&mut self) -> Vec<(usize, usize)> {
        std::mem::take(&mut self.retracted)
    }

    /// The accepted closures that tie places together in the estimate: those an applied
    /// optimization held, less the retracted ones.
    fn ties(&self) -> Vec<(usize, usize)> {
        self.closure_log[..self.reflected.min(self.closure_log.len())]
            .iter()
            .filter(|c| !self.retracted_all.contains(c))
            .copied()
            .collect()
    }

    /// Drops the closures too old to matter to node `node`: a candidate's partners lie
    /// within `confirm_within` nodes of it, and its rivals within `confirm_within` of the
    /// earliest partner.
    fn forget_before(&mut self, node: usize) {
        let keep = 2 * self.options.confirm_within;
        self.tentative.retain(|t| t.node + keep >= node);
    }

    /// A closure that agrees with the estimate enters the graph at once, ties its place
    /// (`budget.rs`) and is kept as evidence: a later set of closures that contradicts it
    /// must be the larger to enter (`consistent_set`), as in pairwise consistency
    /// maximization (Mangelson et al., ICRA 2018), where every accepted measurement
    /// counts. It is a rival only: moving nothing, it confirms no correction.
    fn accept_agreeing(
        &mut self,
        out: &mut Vec<Accepted>,
        anchor: usize,
        node: usize,
        pose: Pose2,
    ) {
        self.tie(anchor, node);
        self.accept(out, anchor, node, pose);
        self.forget_before(node);
        self.tentative.push(Tentative {
            node,
            anchor,
            pose,
            accepted: true,
            global: false,
            agreed: true,
        });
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
        self.within_confirm_tolerance(&self.mismatch(state, t, anchor, node, pose))
    }

    /// How far the two ways to node `node` from `t.node` of [`Self::agrees`] differ.
    fn mismatch(
        &self,
        state: State<'_>,
        t: &Tentative,
        anchor: usize,
        node: usize,
        pose: &Pose2,
    ) -> Pose2 {
        let nodes = state.estimate;
        let via_closures = t
            .pose
            .inverse()
            .compose(&nodes[t.anchor].between(&nodes[anchor]))
            .compose(pose);
        let local = state.map.nodes_local();
        let via_tracking = local[t.node].between(&local[node]);
        via_tracking.between(&via_closures)
    }

    fn within_confirm_tolerance(&self, d: &Pose2) -> bool {
        self.within_tolerance(d, 1.0)
    }

    /// Is `d` within `scale` times the confirmation tolerance?
    fn within_tolerance(&self, d: &Pose2, scale: f64) -> bool {
        let (linear, angular) = (
            self.options.confirm_m * scale,
            self.options.confirm_deg.rad() * scale,
        );
        d.x.hypot(d.y) <= linear && d.theta.abs() <= angular
    }
}

#[cfg(test)]
mod tests;
