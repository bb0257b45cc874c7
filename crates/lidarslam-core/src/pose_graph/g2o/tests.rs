//! Tests of g2o / TORO reading and writing.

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
    let g = parse("VERTEX2 0 0 0 0\nVERTEX2 1 1 0 0\nEDGE2 0 1 1 0 0 10 1 20 30 2 3\n").unwrap();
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

#[test]
fn no_2d_graph_is_an_error_not_an_empty_graph() {
    for text in ["", "\n\n", "# only a comment\n", "FOO 1 2 3\n"] {
        let e = parse(text).unwrap_err().to_string();
        assert!(
            e.ends_with("no 2D pose graph: no VERTEX_SE2 or EDGE_SE2 line"),
            "{text:?}: {e}"
        );
    }
    let e = parse("# 3D\nVERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\nEDGE_SE3:QUAT 0 1 0 0 0 0 0 0 1\n")
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "line 2: VERTEX_SE3:QUAT: no 2D pose graph: no VERTEX_SE2 or EDGE_SE2 line (3D graphs are not supported)"
    );
    // FIX alone is no graph either.
    assert!(parse("FIX 0\n").is_err());
}

#[test]
fn a_self_loop_is_an_error_naming_its_line() {
    let text = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 1 1 0 0 0 1 0 0 1 0 1\n";
    assert_eq!(
        parse(text).unwrap_err(),
        Error::Parse {
            line: 3,
            reason: "EDGE_SE2 from vertex 1 to itself (a self-loop constrains nothing)".into()
        }
    );
    assert!(parse("EDGE2 4 4 0 0 0 1 0 1 1 0 0\n").is_err());
}

#[test]
fn unknown_lines_are_counted_or_with_strict_an_error() {
    let text = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\n\n# c\nFOO 1\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nBAR\nFIX 0\n";
    let g = parse(text).unwrap();
    assert_eq!((g.graph.nodes().len(), g.graph.edges().len()), (2, 1));
    assert_eq!(g.skipped_lines, 2);
    assert_eq!(g.first_skipped, Some((5, "FOO".to_string())));
    assert_eq!(
        parse_strict(text).unwrap_err(),
        Error::Parse {
            line: 5,
            reason: "unknown line type `FOO`".into()
        }
    );
    // FIX is understood, not skipped, strict or not.
    let g = parse_strict("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nFIX 1\n").unwrap();
    assert_eq!((g.skipped_lines, g.first_skipped), (0, None));
    assert!(g.graph.is_fixed(1) && !g.graph.is_fixed(0));
}
