//! Which finished submaps a node is searched against, and how: the local candidates in
//! windows that grow with the unclosed path, the submaps where waiting global closures
//! put the node, and the global candidates taken in turns (see [`LoopCloser::plan`]).

use std::time::Instant;

use rayon::prelude::*;

use super::place::{self, places_of, QuerySignature};
use super::{
    global_query, global_search, place_search, search, Found, LoopCloser, Planned, State, Tentative,
};
use crate::error::Result;
use crate::geometry::Pose2;
use crate::matching::branch_and_bound::BranchAndBoundTarget;
use crate::matching::search::SearchWindow;
use crate::submap::LoopTarget;

/// One search of a node against a finished submap.
enum LoopJob {
    /// In a window around the initial pose (the current estimate, or where a waiting
    /// global closure puts the node: [`LoopCloser::hypotheses`]), on the submap's
    /// (cached) target.
    Local {
        bnb: super::BnbCell,
        window: SearchWindow,
    },
    /// Over the submap near its own path: its nodes' positions in its frame
    /// ([`global_search`]).
    Global { path: Vec<[f64; 2]> },
    /// Around a place of the submap that looks like the node's surroundings: `centre` is
    /// the node's pose in the submap's frame that the place's signature gives
    /// ([`place_search`]).
    Place { bnb: super::BnbCell, centre: Pose2 },
}

/// The scans of nodes `first..=node` fused in the frame of `node` (their tracked poses),
/// returns within `grid_range` of their own scan, one per cell of `resolution`
/// ([`global_query`]).
fn fused_query(
    map: &crate::map_store::MapStore,
    first: usize,
    node: usize,
    grid_range: f64,
    resolution: f64,
) -> Vec<[f64; 2]> {
    let nodes: Vec<(Pose2, &[[f64; 2]])> = (first..=node)
        .map(|k| (map.nodes_local()[k], map.node_points(k)))
        .collect();
    global_query(&nodes, grid_range, resolution)
}

/// A submap's branch-and-bound target from its cache cell, built by the first search
/// that needs it.
fn built<'a>(bnb: &'a super::BnbCell, target: &LoopTarget) -> Result<&'a BranchAndBoundTarget> {
    bnb.get_or_init(|| target.build_bnb())
        .as_ref()
        .map_err(Clone::clone)
}

/// The centroid of a scan's returns within `range` (robot frame); the origin if none.
fn view_centroid(points: &[[f64; 2]], range: f64) -> [f64; 2] {
    let r2 = range * range;
    crate::geometry::centroid(
        points
            .iter()
            .copied()
            .filter(|p| crate::geometry::within(p, r2)),
    )
    .unwrap_or([0.0, 0.0])
}

impl LoopCloser {
    /// Plans the searches of the finished submaps near `node`: candidates and windows
    /// from the current estimate. Returns them, and the work that runs them (in
    /// parallel; it owns or shares all it reads, so it can run on a background thread)
    /// and returns what they found and its seconds.
    pub fn plan(
        &mut self,
        state: State<'_>,
        node: usize,
    ) -> Result<(Planned, impl FnOnce() -> (Found, f64) + Send + 'static)> {
        let lc = self.options;
        let (estimate, map) = (state.estimate, state.map);
        let submaps = map.submaps();
        let here = estimate[node];
        let weak = map.node_score(node) < lc.weak_tracking_score;
        // The finished submaps within reach, each with its window: the drift between a
        // submap and this node grows with the path since the last closure that ties this
        // stretch to the submap or to anything older.
        let mut candidates: Vec<(f64, usize, SearchWindow)> = (0..submaps.len())
            .filter_map(|s| {
                let submap = &submaps[s];
                if !self.searchable(state, s, node) {
                    return None;
                }
                let anchor = estimate[submap.anchor];
                let d = (anchor.x - here.x).hypot(anchor.y - here.y);
                // Beyond the widest window's reach no path length can bring it in.
                if d > lc.reach() {
                    return None;
                }
                let window = lc.window_for(self.unclosed_path(map, submap.anchor, node), weak);
                (d <= lc.max_distance_m + (window.linear - lc.window_m)).then_some((d, s, window))
            })
            .collect();
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        // The nearest submaps, but at most one per pass through the place: submaps fewer
        // than `candidate_spacing` apart in time are near-duplicates of each other, and
        // the nearest few are usually all from the pass just made, while a revisit after
        // a long tour (and its drift) lies in a much older one.
        // A submap the last stretch of path already tied (`budget.rs`) keeps its slot
        // among the nearest, unsearched.
        let tied = self.tied_anchors(map, node);
        let mut slots: Vec<usize> = Vec::with_capacity(lc.max_candidates);
        let mut jobs: Vec<(usize, Option<SearchWindow>)> = Vec::with_capacity(lc.max_candidates);
        for (_, s, window) in candidates {
            if slots.len() >= lc.max_candidates {
                break;
            }
            if slots.iter().all(|&t| t.abs_diff(s) >= lc.candidate_spacing) {
                slots.push(s);
                if tied.contains(&submaps[s].anchor) {
                    self.stats.loop_searches_spared += 1;
                } else {
                    jobs.push((s, Some(window)));
                }
            }
        }
        let mut heres = vec![here; jobs.len()];
        // Where waiting global closures say the node is: the nearest submaps there are
        // searched in the base window, around that pose, even those searched around the
        // current estimate as well (whose window may not reach that far). If the closure
        // was right, the node matches them, and that closure confirms it.
        let hypotheses = self.hypotheses(state, node);
        let view = if hypotheses.is_empty() {
            [0.0, 0.0]
        } else {
            view_centroid(map.node_points(node), self.grid_range)
        };
        for h in hypotheses {
            // Submaps that saw what the node sees: their points' centroid near the node's
            // (a pass the other way round is anchored tens of metres off).
            let seen = h.transform_point(view);
            let mut near: Vec<(f64, usize)> = (0..submaps.len())
                .filter_map(|s| {
                    let submap = &submaps[s];
                    if !self.searchable(state, s, node) {
                        return None;
                    }
                    let c = estimate[submap.anchor].transform_point(submap.view_centroid()?);
                    let d = (c[0] - seen[0]).hypot(c[1] - seen[1]);
                    (d <= lc.max_distance_m).then_some((d, s))
                })
                .collect();
            near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            for (_, s) in near.into_iter().take(lc.max_candidates) {
                jobs.push((s, Some(lc.window())));
                heres.push(h);
            }
        }
        let locals = jobs.len();
        let global = self.global_candidates(state, node, &jobs);
        if let Some(&last) = global.last() {
            self.global_cursor = submaps[last].anchor;
        }
        jobs.extend(global.iter().map(|&s| (s, None)));
        let places = self.place_candidates(state, node, &jobs);
        let place_jobs = jobs.len();
        jobs.extend(places.iter().map(|&(s, _)| (s, None)));
        heres.resize(jobs.len(), here);
        let mut work = Vec::with_capacity(jobs.len());
        for (k, (&(s, window), here)) in jobs.iter().zip(&heres).enumerate() {
            let submap = &submaps[s];
            let target = submap.loop_target().ok_or(crate::Error::EmptyScan {
                what: "finished submap points",
            })?;
            let initial = estimate[submap.anchor].between(here);
            let kind = match window {
                None if k >= place_jobs => LoopJob::Place {
                    bnb: self.cache_target(s),
                    centre: places[k - place_jobs].1,
                },
                Some(window) => LoopJob::Local {
                    bnb: self.cache_target(s),
                    window,
                },
                None => {
                    // The submap's nodes relative to its anchor, from the graph's estimate
                    // (its points are in the tracking's frame: the two differ by what the
                    // optimization bent within one submap, centimetres against the margin).
                    let a = estimate[submap.anchor];
                    let last = (submap.anchor + self.scans_per_submap).min(estimate.len());
                    LoopJob::Global {
                        path: estimate[submap.anchor..last]
                            .iter()
                            .map(|n| {
                                let q = a.between(n);
                                [q.x, q.y]
                            })
                            .collect(),
                    }
                }
            };
            work.push((target, initial, kind));
        }
        let points = map.node_points(node).to_vec();
        let first = (node + 1).saturating_sub(lc.global.query_nodes.max(1));
        let query = if jobs.len() > locals {
            fused_query(map, first, node, self.grid_range, lc.global.cell_m)
        } else {
            Vec::new()
        };
        // The searches are independent: run them in parallel; what they found is decided
        // on in candidate order (the same graph whatever the thread count and timing).
        let run = move || {
            let t0 = Instant::now();
            // Taken here, on the thread the work starts on: the Slam dropped or a stop
            // requested, the candidates not yet searched are skipped.
            let cancel = crate::pipeline::executor::Cancel::current();
            let found: Found = work
                .par_iter()
                .map(|(target, initial, kind)| {
                    cancel.check()?;
                    match kind {
                        LoopJob::Local { bnb, window } => {
                            let bnb = built(bnb, target)?;
                            search(&lc, target, bnb, &points, initial, *window)
                        }
                        LoopJob::Global { path } => {
                            global_search(&lc, target, &query, &points, initial.theta, path)
                        }
                        LoopJob::Place { bnb, centre } => {
                            let fine = built(bnb, target)?;
                            place_search(
                                &lc,
                                target,
                                fine,
                                &query,
                                &points,
                                centre,
                                place::window(),
                            )
                        }
                    }
                })
                .collect();
            (found, t0.elapsed().as_secs_f64())
        };
        Ok((Planned { node, jobs }, run))
    }

    /// The finished submaps node `node` is searched against globally, if it is due
    /// (see [`super::GlobalSearchOptions`]): beyond the local searches `jobs` and the
    /// local reach, within it plus the drift the unclosed path allows, and those searched
    /// locally in the widest window; anchors at least `spacing_m` apart; first those near
    /// waiting global closures and those searched in the widest window, then the others
    /// in turns after `global_cursor`, at most `max_candidates`.
    fn global_candidates(
        &self,
        state: State<'_>,
        node: usize,
        jobs: &[(usize, Option<SearchWindow>)],
    ) -> Vec<usize> {
        let lc = &self.options;
        let g = &lc.global;
        let (estimate, submaps) = (state.estimate, state.map.submaps());
        if g.max_candidates == 0 || !self.global_due(node) {
            return Vec::new();
        }
        let here = estimate[node];
        let reach = lc.reach();
        let untied = self.untied(node);
        // Submaps searched locally in the widest window: the drift the unclosed path
        // allows may reach beyond it (a window cannot grow without bound), so they are
        // searched globally too (the hospital's return to its start: BENCHMARKS.md,
        // "The hospital's unstable return").
        let saturated = |s: usize| {
            jobs.iter()
                .any(|&(t, w)| t == s && w.is_some_and(|w| w.linear >= lc.wide_window_m))
        };
        // Submaps are in anchor order.
        let candidates = (0..submaps.len()).filter(|&s| {
            let submap = &submaps[s];
            if !self.searchable(state, s, node) {
                return false;
            }
            if saturated(s) {
                return true;
            }
            if jobs.iter().any(|&(t, _)| t == s) {
                return false;
            }
            // Lost and not tied since: every older submap, wherever the estimate puts it.
            if let Some(start) = untied {
                return submap.anchor < start;
            }
            let anchor = estimate[submap.anchor];
            let d = (anchor.x - here.x).hypot(anchor.y - here.y);
            d > reach
                && d <= reach + g.drift_rate * self.unclosed_path(state.map, submap.anchor, node)
        });
        // One submap per place: in anchor order, each at least `spacing_m` from those kept.
        let anchor_of = |s: usize| estimate[submaps[s].anchor];
        let mut spaced: Vec<usize> = Vec::new();
        for s in candidates {
            let a = anchor_of(s);
            if spaced.iter().all(|&t| {
                let b = anchor_of(t);
                (a.x - b.x).hypot(a.y - b.y) >= g.spacing_m
            }) {
                spaced.push(s);
            }
        }
        // First the places of global closures still waiting for confirmation, then the
        // rest in turns: each search takes the next `max_candidates` (the estimate is
        // too far off to say which are near).
        let waiting: Vec<Pose2> = self
            .waiting_global(node)
            .map(|t| estimate[t.anchor])
            .collect();
        let near_waiting = |s: usize| {
            let a = anchor_of(s);
            waiting
                .iter()
                .any(|b| (a.x - b.x).hypot(a.y - b.y) < 2.0 * g.spacing_m)
        };
        let first = |s: usize| near_waiting(s) || saturated(s);
        let mut chosen: Vec<usize> = spaced.iter().copied().filter(|&s| first(s)).collect();
        chosen.truncate(g.max_candidates);
        let rest: Vec<usize> = spaced.iter().copied().filter(|&s| !first(s)).collect();
        if !rest.is_empty() {
            // `rest` is in anchor order: go on after the last anchor searched.
            let start = rest
                .iter()
                .position(|&s| submaps[s].anchor > self.global_cursor)
                .unwrap_or(0);
            let take = (g.max_candidates - chosen.len()).min(rest.len());
            chosen.extend((0..take).map(|k| rest[(start + k) % rest.len()]));
        }
        chosen
    }

    /// Is node `node` due for a global search (see [`super::GlobalSearchOptions`])? Always
    /// at its rhythm while the frontend is lost and not tied since.
    fn global_due(&self, node: usize) -> bool {
        let g = &self.options.global;
        let last_closed = self.closure_log.iter().map(|&(_, n)| n).max();
        g.every != 0
            && node % g.every == 0
            && (self.untied(node).is_some() || node >= last_closed.unwrap_or(0) + g.after)
    }

    /// The finished submaps node `node` is searched against at the places that look
    /// most like its surroundings (`global.places` of them; see [`place`]), each with the
    /// node's pose in its frame that the place gives: when a global search is due,
    /// among the submaps beyond the local reach of the current estimate (within it the
    /// local searches look) and beyond the searches `jobs`, one place per submap, those
    /// scoring at least [`place::MIN_SCORE`], best first (ties in submap order).
    fn place_candidates(
        &mut self,
        state: State<'_>,
        node: usize,
        jobs: &[(usize, Option<SearchWindow>)],
    ) -> Vec<(usize, Pose2)> {
        let wanted = self.options.global.places;
        if wanted == 0 || !self.global_due(node) {
            return Vec::new();
        }
        self.add_places(state);
        let map = state.map;
        // The nodes within `QUERY_PATH_M` of path before this one.
        let path_to = |k: usize| map.path_to(k).unwrap_or(0.0);
        let mut first = node;
        while first > 0 && path_to(node) - path_to(first - 1) <= place::QUERY_PATH_M {
            first -= 1;
        }
        let query = fused_query(
            map,
            first,
            node,
            self.grid_range,
            self.options.global.cell_m,
        );
        let signature = QuerySignature::new(query, place::RADIUS_M);
        let (estimate, submaps) = (state.estimate, map.submaps());
        let here = estimate[node];
        let reach = self.options.reach();
        // The best place of each submap (places are in submap order).
        let mut best: Vec<(f64, usize, Pose2)> = Vec::new();
        for p in &self.places {
            let s = p.submap;
            if !self.searchable(state, s, node) || jobs.iter().any(|&(t, _)| t == s) {
                continue;
            }
            let anchor = estimate[submaps[s].anchor];
            if (anchor.x - here.x).hypot(anchor.y - here.y) <= reach {
                continue;
            }
            let Some(m) = signature.compare(p) else {
                continue;
            };
            if m.score < place::MIN_SCORE {
                continue;
            }
            let centre = Pose2::new(p.centre.x, p.centre.y, m.heading);
            match best.last_mut() {
                Some(last) if last.1 == s => {
                    if m.score > last.0 {
                        *last = (m.score, s, centre);
                    }
                }
                _ => best.push((m.score, s, centre)),
            }
        }
        best.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        best.truncate(wanted);
        best.into_iter().map(|(_, s, c)| (s, c)).collect()
    }

    /// Adds the places of the submaps finished since the last call (submaps finish in
    /// the order they were made).
    fn add_places(&mut self, state: State<'_>) {
        let submaps = state.map.submaps();
        let local = state.map.nodes_local();
        while self.places_done < submaps.len() && submaps[self.places_done].is_finished() {
            let s = self.places_done;
            let submap = &submaps[s];
            if let Some(target) = submap.loop_target() {
                let end = (submap.anchor + submap.scans).min(local.len());
                let path: Vec<[f64; 2]> = local[submap.anchor..end]
                    .iter()
                    .map(|n| {
                        let q = submap.anchor_local.between(n);
                        [q.x, q.y]
                    })
                    .collect();
                self.places.extend(places_of(
                    s,
                    target.points(),
                    &path,
                    place::SPACING_M,
                    place::RADIUS_M,
                ));
            }
            self.places_done += 1;
        }
    }

    /// Can node `node` be searched against submap `s`? Finished, and anchored at least
    /// `min_node_gap` nodes before it.
    fn searchable(&self, state: State<'_>, s: usize, node: usize) -> bool {
        let submap = &state.map.submaps()[s];
        submap.is_finished() && submap.anchor + self.options.min_node_gap <= node
    }

    /// The closures from nodes before `node` still waiting for confirmation, or
    /// contradicted (within `confirm_within` nodes of it).
    pub(super) fn waiting(&self, node: usize) -> impl Iterator<Item = &Tentative> {
        let within = self.options.confirm_within;
        self.tentative
            .iter()
            .filter(move |t| !t.accepted && t.node < node && t.node + within >= node)
    }

    /// The global ones among [`Self::waiting`].
    fn waiting_global(&self, node: usize) -> impl Iterator<Item = &Tentative> {
        self.waiting(node).filter(|t| t.global)
    }

    /// The global poses of node `node` that the global closures waiting for confirmation
    /// give it (through the tracking since their nodes).
    fn hypotheses(&self, state: State<'_>, node: usize) -> Vec<Pose2> {
        let local = state.map.nodes_local();
        self.waiting_global(node)
            .map(|t| {
                state.estimate[t.anchor]
                    .compose(&t.pose)
                    .compose(&local[t.node].between(&local[node]))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests;
