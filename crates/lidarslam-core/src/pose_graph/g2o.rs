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
//! Any other line type is skipped (and counted). Ids are arbitrary non-negative integers:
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

/// Parses g2o / TORO text.
pub fn parse(text: &str) -> Result<G2oGraph> {
    let mut records = Vec::new();
    let mut skipped_lines = 0;
    for (k, raw) in text.lines().enumerate() {
        let content = raw.split('#').next().unwrap_or("");
        let mut tokens = content.split_whitespace();
        let Some(tag) = tokens.next() else { continue };
        let fields: Vec<&str> = tokens.collect();
        match parse_record(k + 1, tag, &fields)? {
            Some(r) => records.push(r),
            None => skipped_lines += 1,
        }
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
mod tests {
    use super::*;

    const SMALL: &str = "# a comment\n\
        VERTEX_SE2 10 0 0 0\n\
        VERTEX_SE2 20 1 0 0.1   # trailing comment\n\
        VERTEX_XY 99 3 4\n\
        \n\
        VERTEX_SE2 30 2 0.5 0.2\n\
        EDGE_SE2 10 20 1 0 0.1 100 0 0 100 0 1000\n\
        EDGE_SE2 20 30 1 0.4 0.1 100 1 2 100 3 1000\n\
        EDGE_SE2_XY 10 99 3 4 1 0 1\n\
        FIX 20\n";

    #[test]
    fn parses_ids_fix_and_skips() {
        let g = parse(SMALL).unwrap();
        assert_eq!(g.ids, vec![10, 20, 30]);
        assert_eq!(g.index_of(30), Some(2));
        assert_eq!(g.skipped_lines, 2);
        assert!(!g.initialized_from_edges);
        assert_eq!(g.graph.nodes()[2], Pose2::new(2.0, 0.5, 0.2));
        assert_eq!(g.graph.edges().len(), 2);
        let e = &g.graph.edges()[1];
        assert_eq!((e.from, e.to), (1, 2));
        assert_eq!(
            e.information,
            [[100.0, 1.0, 2.0], [1.0, 100.0, 3.0], [2.0, 3.0, 1000.0]]
        );
        assert_eq!(g.graph.fixed().iter().copied().collect::<Vec<_>>(), vec![1]);
    }

    #[test]
    fn toro_information_order() {
        // TORO: I11 I12 I22 I33 I13 I23
        let g =
            parse("VERTEX2 0 0 0 0\nVERTEX2 1 1 0 0\nEDGE2 0 1 1 0 0 10 1 20 30 2 3\n").unwrap();
        assert_eq!(
            g.graph.edges()[0].information,
            [[10.0, 1.0, 2.0], [1.0, 20.0, 3.0], [2.0, 3.0, 30.0]]
        );
    }

    #[test]
    fn round_trip_is_exact() {
        let mut g = parse(SMALL).unwrap();
        // Awkward values: shortest-repr formatting must still round trip.
        g.graph.nodes_mut()[1] = Pose2::new(0.1 + 0.2, -1.0e-300, std::f64::consts::PI / 3.0);
        let text = write(&g.graph, Some(&g.ids)).unwrap();
        let back = parse(&text).unwrap();
        assert_eq!(back.ids, g.ids);
        assert_eq!(back.graph, g.graph);
        assert_eq!(write(&back.graph, Some(&back.ids)).unwrap(), text);
    }

    #[test]
    fn errors_carry_the_line() {
        let cases = [
            (
                "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 0 x 0\n",
                2,
                "not a number",
            ),
            (
                "VERTEX_SE2 0 0 0 0\n\n# c\nVERTEX_SE2 1 0 0\n",
                4,
                "needs 4 fields",
            ),
            (
                "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 7 1 0 0 1 0 0 1 0 1\n",
                3,
                "unknown vertex 7",
            ),
            (
                "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 -1\n",
                3,
                "positive definite",
            ),
            (
                "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 2 0 1 0 1\n",
                3,
                "positive definite",
            ),
            ("VERTEX_SE2 -3 0 0 0\n", 1, "non-negative integer"),
            (
                "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 0 1 0 0\n",
                2,
                "defined twice",
            ),
            ("VERTEX_SE2 0 0 0 nan\n", 1, "not finite"),
            ("VERTEX_SE2 0 0 0 0\nFIX 4\n", 2, "unknown vertex 4"),
            ("EDGE_SE2 0 1 1 0 0 1 0 0 1 0\n", 1, "needs 11 fields"),
        ];
        for (text, line, what) in cases {
            match parse(text) {
                Err(Error::Parse { line: l, reason }) => {
                    assert_eq!(l, line, "{text:?}: {reason}");
                    assert!(reason.contains(what), "{text:?}: {reason}");
                }
                other => panic!("{text:?}: expected a parse error, got {other:?}"),
            }
        }
    }

    #[test]
    fn edges_only_composes_the_chain_then_a_tree() {
        // Ids 5, 6, 7 chained; 9 only reachable through a loop edge from 5; 8 is isolated from
        // the chain (6 -> 8 is absent, 8 -> 9 exists).
        let text = "EDGE_SE2 5 6 1 0 1.5707963267948966 1 0 0 1 0 1\n\
                    EDGE_SE2 6 7 1 0 0 1 0 0 1 0 1\n\
                    EDGE_SE2 9 5 0 2 0 1 0 0 1 0 1\n\
                    EDGE_SE2 8 9 1 0 0 1 0 0 1 0 1\n";
        let g = parse(text).unwrap();
        assert!(g.initialized_from_edges);
        assert_eq!(g.ids, vec![5, 6, 7, 8, 9]);
        let p = g.graph.nodes();
        let close = |a: &Pose2, b: Pose2| (a.x - b.x).abs() < 1e-12 && (a.y - b.y).abs() < 1e-12;
        assert_eq!(p[0], Pose2::IDENTITY);
        assert!(close(&p[1], Pose2::new(1.0, 0.0, 0.0)));
        assert!(close(&p[2], Pose2::new(1.0, 1.0, 0.0)));
        // 9 -> 5 measures (0, 2, 0): node 9 = inverse -> (0, -2); 8 = 9 * inverse(1, 0, 0).
        assert!(close(&p[4], Pose2::new(0.0, -2.0, 0.0)));
        assert!(close(&p[3], Pose2::new(-1.0, -2.0, 0.0)));
        // The composition satisfies every edge exactly.
        assert!(g.graph.chi2() < 1e-20);
    }
}
