//! Reading and writing 2D pose graphs as g2o or TORO text.
//!
//! Lines understood (whitespace separated, `#` starts a comment):
//!
//! ```text
//! VERTEX_SE2 id x y theta
//! EDGE_SE2   i j dx dy dtheta I11 I12 I13 I22 I23 I33      (g2o: upper triangle row by row)
//! VERTEX2    id x y theta                                  (TORO)
//! EDGE2      i j dx dy dtheta I11 I12 I22 I33 I13 I23      (TORO's ordering)
//! FIX        id [id ...]
//! ```
//!
//! Any other line type is skipped and counted ([`G2oGraph::skipped_lines`], the first in
//! [`G2oGraph::first_skipped`]), or is an error with [`parse_strict`]. A file with no
//! `VERTEX_SE2`/`EDGE_SE2` (or TORO) line at all is an error, not an empty graph (a 3D
//! file's `VERTEX_SE3:QUAT` lines are named as such), and so is an edge from a vertex to
//! itself (it constrains nothing: a typo for another id). Ids are arbitrary non-negative integers:
//! nodes get dense indices in the order of their vertex lines, and [`G2oGraph::ids`] keeps
//! the original ids for writing back. A file with edges but no vertex lines (such as
//! `manhattan.g2o`) gets one node per id seen in the edges, in increasing id order, placed
//! by [`PoseGraph::initialize_from_edges`] (odometry chain, then a spanning tree). Without
//! `FIX` lines node 0 (the first vertex) is fixed; with them, exactly the listed nodes are.
//!
//! Writing uses g2o lines and the shortest decimal form of each number that reads back to
//! the same `f64`, so a graph survives a round trip bit for bit. Robust kernels have no g2o
//! representation and are not written.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use super::{check_information, Edge, PoseGraph};
use crate::error::{Error, Result};
use crate::geometry::Pose2;

/// A parsed file: the graph and the original id of every node.
#[derive(Clone, Debug, PartialEq)]
pub struct G2oGraph {
    pub graph: PoseGraph,
    /// `ids[i]` is the file's id of node `i`.
    pub ids: Vec<u64>,
    /// True when the file had no vertex lines and the poses were composed from the edges.
    pub initialized_from_edges: bool,
    /// Lines of unknown types that were skipped.
    pub skipped_lines: usize,
    /// The first of them: its 1-based line number and its tag.
    pub first_skipped: Option<(usize, String)>,
}

impl G2oGraph {
    /// The node index of a file id.
    pub fn index_of(&self, id: u64) -> Option<usize> {
        self.ids.iter().position(|&i| i == id)
    }
}

enum Record {
    Vertex {
        line: usize,
        id: u64,
        pose: Pose2,
    },
    Edge {
        line: usize,
        from: u64,
        to: u64,
        measurement: Pose2,
        info: [[f64; 3]; 3],
    },
    Fix {
        line: usize,
        ids: Vec<u64>,
    },
}

fn parse_error(line: usize, reason: impl Into<String>) -> Error {
    Error::Parse {
        line,
        reason: reason.into(),
    }
}

fn number(line: usize, token: &str, what: &str) -> Result<f64> {
    let v: f64 = token
        .parse()
        .map_err(|_| parse_error(line, format!("{what}: `{token}` is not a number")))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(parse_error(
            line,
            format!("{what}: `{token}` is not finite"),
        ))
    }
}

fn id(line: usize, token: &str) -> Result<u64> {
    token
        .parse()
        .map_err(|_| parse_error(line, format!("id `{token}` is not a non-negative integer")))
}

fn expect_fields(line: usize, tag: &str, fields: &[&str], count: usize) -> Result<()> {
    if fields.len() == count {
        Ok(())
    } else {
        Err(parse_error(
            line,
            format!(
                "{tag} needs {count} fields after the tag, got {}",
                fields.len()
            ),
        ))
    }
}

fn parse_record(line: usize, tag: &str, f: &[&str]) -> Result<Option<Record>> {
    match tag {
        "VERTEX_SE2" | "VERTEX2" => {
            expect_fields(line, tag, f, 4)?;
            let pose = Pose2::new(
                number(line, f[1], "x")?,
                number(line, f[2], "y")?,
                number(line, f[3], "theta")?,
            );
            Ok(Some(Record::Vertex {
                line,
                id: id(line, f[0])?,
                pose,
            }))
        }
        "EDGE_SE2" | "EDGE2" => {
            expect_fields(line, tag, f, 11)?;
            let (from, to) = (id(line, f[0])?, id(line, f[1])?);
            if from == to {
                return Err(parse_error(
                    line,
                    format!("{tag} from vertex {from} to itself (a self-loop constrains nothing)"),
                ));
            }
            let measurement = Pose2::new(
                number(line, f[2], "dx")?,
                number(line, f[3], "dy")?,
                number(line, f[4], "dtheta")?,
            );
            let mut v = [0.0; 6];
            for (k, slot) in v.iter_mut().enumerate() {
                *slot = number(line, f[5 + k], "information")?;
            }
            // (i11, i12, i13, i22, i23, i33)
            let [a, b, c, d, e, g] = if tag == "EDGE_SE2" {
                v
            } else {
                [v[0], v[1], v[4], v[2], v[5], v[3]]
            };
            let info = check_information(&[[a, b, c], [b, d, e], [c, e, g]])
                .map_err(|r| parse_error(line, r))?;
            Ok(Some(Record::Edge {
                line,
                from,
                to,
                measurement,
                info,
            }))
        }
        "FIX" => {
            if f.is_empty() {
                return Err(parse_error(line, "FIX needs at least one id"));
            }
            Ok(Some(Record::Fix {
                line,
                ids: f.iter().map(|t| id(line, t)).collect::<Result<_>>()?,
            }))
        }
        _ => Ok(None),
    }
}

/// Parses g2o / TORO text; lines of unknown types are skipped and counted.
pub fn parse(text: &str) -> Result<G2oGraph> {
    parse_with(text, false)
}

/// Parses g2o / TORO text; a line of an unknown type is an error naming it.
pub fn parse_strict(text: &str) -> Result<G2oGraph> {
    parse_with(text, true)
}

/// Is `tag` one of a 3D graph's (g2o's SE3 vertices and edges)?
fn is_3d(tag: &str) -> bool {
    tag.starts_with("VERTEX_SE3")
        || tag.starts_with("EDGE_SE3")
        || tag == "VERTEX3"
        || tag == "EDGE3"
}

fn parse_with(text: &str, strict: bool) -> Result<G2oGraph> {
    let mut records = Vec::new();
    let mut skipped_lines = 0;
    let mut first_skipped: Option<(usize, String)> = None;
    let mut first_3d: Option<(usize, String)> = None;
    for (k, raw) in text.lines().enumerate() {
        let content = raw.split('#').next().unwrap_or("");
        let mut tokens = content.split_whitespace();
        let Some(tag) = tokens.next() else { continue };
        let fields: Vec<&str> = tokens.collect();
        match parse_record(k + 1, tag, &fields)? {
            Some(r) => records.push(r),
            None => {
                if strict {
                    return Err(parse_error(k + 1, format!("unknown line type `{tag}`")));
                }
                if is_3d(tag) && first_3d.is_none() {
                    first_3d = Some((k + 1, tag.to_string()));
                }
                skipped_lines += 1;
                first_skipped.get_or_insert_with(|| (k + 1, tag.to_string()));
            }
        }
    }
    if !records
        .iter()
        .any(|r| matches!(r, Record::Vertex { .. } | Record::Edge { .. }))
    {
        const NONE: &str = "no 2D pose graph: no VERTEX_SE2 or EDGE_SE2 line";
        return Err(match first_3d {
            Some((line, tag)) => {
                parse_error(line, format!("{tag}: {NONE} (3D graphs are not supported)"))
            }
            None => parse_error(text.lines().count().max(1), NONE),
        });
    }

    // Node ids: from vertex lines if there are any, else from the edges.
    let mut index: HashMap<u64, usize> = HashMap::new();
    let mut ids = Vec::new();
    let mut poses = Vec::new();
    for r in &records {
        if let Record::Vertex { line, id, pose } = r {
            if index.insert(*id, ids.len()).is_some() {
                return Err(parse_error(*line, format!("vertex {id} defined twice")));
            }
            ids.push(*id);
            poses.push(*pose);
        }
    }
    let from_edges = ids.is_empty();
    if from_edges {
        let mut seen: Vec<u64> = records
            .iter()
            .filter_map(|r| match r {
                Record::Edge { from, to, .. } => Some([*from, *to]),
                _ => None,
            })
            .flatten()
            .collect();
        seen.sort_unstable();
        seen.dedup();
        for (i, &id) in seen.iter().enumerate() {
            index.insert(id, i);
        }
        poses = vec![Pose2::IDENTITY; seen.len()];
        ids = seen;
    }

    let mut graph = PoseGraph::new();
    for p in poses {
        graph.add_node(p)?;
    }
    let lookup = |line: usize, id: u64| {
        index
            .get(&id)
            .copied()
            .ok_or_else(|| parse_error(line, format!("unknown vertex {id}")))
    };
    let mut fixed = Vec::new();
    for r in &records {
        match r {
            Record::Vertex { .. } => {}
            Record::Edge {
                line,
                from,
                to,
                measurement,
                info,
            } => {
                let (i, j) = (lookup(*line, *from)?, lookup(*line, *to)?);
                graph
                    .add_edge(Edge::new(i, j, *measurement, *info))
                    .map_err(|e| parse_error(*line, e.to_string()))?;
            }
            Record::Fix { line, ids } => {
                for &id in ids {
                    fixed.push(lookup(*line, id)?);
                }
            }
        }
    }
    if !fixed.is_empty() {
        graph.clear_fixed();
        for i in fixed {
            graph.set_fixed(i, true)?;
        }
    }
    if from_edges {
        graph.initialize_from_edges();
    }
    Ok(G2oGraph {
        graph,
        ids,
        initialized_from_edges: from_edges,
        skipped_lines,
        first_skipped,
    })
}

/// Reads a g2o / TORO file. Bytes that are not UTF-8 make their line fail to parse.
pub fn read(path: &Path) -> Result<G2oGraph> {
    let bytes = std::fs::read(path).map_err(|e| Error::Io {
        path: path.display().to_string(),
        reason: e.to_string(),
    })?;
    parse(&String::from_utf8_lossy(&bytes))
}

/// Writes `graph` as g2o text: vertices, `FIX` lines, then edges. `ids` gives each node's
/// id (e.g. [`G2oGraph::ids`]); `None` numbers the nodes 0, 1, ...
pub fn write(graph: &PoseGraph, ids: Option<&[u64]>) -> Result<String> {
    let n = graph.nodes().len();
    let default_ids: Vec<u64>;
    let ids = match ids {
        Some(ids) => {
            if ids.len() != n {
                return Err(Error::InvalidParameter {
                    name: "ids",
                    reason: format!("{} ids for {n} nodes", ids.len()),
                });
            }
            let mut sorted = ids.to_vec();
            sorted.sort_unstable();
            if sorted.windows(2).any(|w| w[0] == w[1]) {
                return Err(Error::InvalidParameter {
                    name: "ids",
                    reason: "ids are not unique".into(),
                });
            }
            ids
        }
        None => {
            default_ids = (0..n as u64).collect();
            &default_ids
        }
    };
    let mut out = String::new();
    // `{:?}` prints the shortest decimal that parses back to the same f64.
    for (p, id) in graph.nodes().iter().zip(ids) {
        let _ = writeln!(out, "VERTEX_SE2 {id} {:?} {:?} {:?}", p.x, p.y, p.theta);
    }
    for &i in graph.fixed().iter().filter(|&&i| i < n) {
        let _ = writeln!(out, "FIX {}", ids[i]);
    }
    for e in graph.edges() {
        let (m, z) = (&e.information, &e.measurement);
        let _ = writeln!(
            out,
            "EDGE_SE2 {} {} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?}",
            ids[e.from],
            ids[e.to],
            z.x,
            z.y,
            z.theta,
            m[0][0],
            m[0][1],
            m[0][2],
            m[1][1],
            m[1][2],
            m[2][2]
        );
    }
    Ok(out)
}

/// Writes `graph` to a g2o file (see [`write`]).
pub fn write_file(path: &Path, graph: &PoseGraph, ids: Option<&[u64]>) -> Result<()> {
    let text = write(graph, ids)?;
    std::fs::write(path, text).map_err(|e| Error::Io {
        path: path.display().to_string(),
        reason: e.to_string(),
    })
}

#[cfg(test)]
mod tests;
