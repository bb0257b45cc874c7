use super::*;
use crate::geometry::Pose2;

fn clique_of(n: usize, edges: &[(usize, usize)]) -> Vec<usize> {
    largest_clique(n, |i, j| edges.contains(&(i, j)) || edges.contains(&(j, i)))
}

#[test]
fn the_largest_clique_is_found_exactly() {
    assert_eq!(clique_of(0, &[]), Vec::<usize>::new());
    assert_eq!(
        clique_of(3, &[]),
        vec![0],
        "no edge: any one vertex, the first"
    );
    // A triangle 1-2-3 and a square 4-5-6-7 with both diagonals (a 4-clique), joined 3-4.
    let edges = [
        (1, 2),
        (2, 3),
        (1, 3),
        (3, 4),
        (4, 5),
        (5, 6),
        (6, 7),
        (4, 7),
        (4, 6),
        (5, 7),
    ];
    assert_eq!(clique_of(8, &edges), vec![4, 5, 6, 7]);
    // Without one diagonal (the last edge) the square holds only triangles.
    assert_eq!(clique_of(8, &edges[..edges.len() - 1]).len(), 3);
}

#[test]
fn the_largest_clique_matches_brute_force_on_random_graphs() {
    // Seeded LCG: 200 graphs of up to 12 vertices; every subset checked.
    let mut state = 12345u64;
    let mut next = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 33) as u32
    };
    for _ in 0..200 {
        let n = (next() % 13) as usize;
        let p = next() % 100;
        let mut edges = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                if next() % 100 < p {
                    edges.push((i, j));
                }
            }
        }
        let adjacent = |i: usize, j: usize| edges.contains(&(i.min(j), i.max(j)));
        let found = largest_clique(n, adjacent);
        assert!(found
            .iter()
            .all(|&i| found.iter().all(|&j| i == j || adjacent(i, j))));
        let best = (0u32..1 << n)
            .filter(|m| {
                (0..n).all(|i| {
                    (0..n).all(|j| i == j || m >> i & 1 == 0 || m >> j & 1 == 0 || adjacent(i, j))
                })
            })
            .map(|m| m.count_ones() as usize)
            .max()
            .unwrap_or(0);
        assert_eq!(found.len(), best, "n = {n}, edges {edges:?}");
    }
}

/// Nodes 1 m apart along x.
fn line(n: usize) -> MapStore {
    let poses: Vec<Pose2> = (0..n).map(|k| Pose2::new(k as f64, 0.0, 0.0)).collect();
    MapStore::of_poses(&poses)
}

#[test]
fn closures_shorten_the_tied_distance() {
    let map = line(100);
    assert_eq!(tied_distance(&map, &[], 10, 60), 50.0);
    assert_eq!(tied_distance(&map, &[], 60, 10), 50.0);
    assert_eq!(tied_distance(&map, &[(12, 58)], 10, 60), 4.0);
    // Two closures in a row: 10 -> 12 ~ 58 -> 55 ~ 30 -> 31.
    assert_eq!(tied_distance(&map, &[(12, 58), (30, 55)], 10, 31), 6.0);
    assert_eq!(
        tied_distance(&map, &[(12, 58)], 10, 500),
        0.0,
        "unknown node"
    );
}
