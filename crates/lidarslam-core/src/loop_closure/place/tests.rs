use super::*;
use crate::sim::scan_points;

/// The tests' furnished room (no symmetry to alias).
fn room() -> crate::sim::World {
    crate::testing::furnished_room(vec![[6.0, 4.5, 0.6], [10.0, 2.0, 0.3], [2.5, 7.5, 0.4]])
}

/// The query of a 360-beam scan taken at `pose` in the room, in the robot's frame.
fn query_at(pose: &Pose2) -> QuerySignature {
    QuerySignature::new(scan_points(&room(), pose, 360, 20.0), 20.0)
}

/// The place of a 360-beam scan taken at `pose`, in the robot's frame (heading 0).
fn place_at(pose: &Pose2) -> Place {
    let raw = PlaceSignature::new(scan_points(&room(), pose, 360, 20.0), [0.0, 0.0], 20.0);
    Place {
        submap: 0,
        centre: Pose2::IDENTITY,
        signature: raw.dilated(),
        raw,
    }
}

#[test]
fn a_turned_sensor_gives_its_heading_and_a_high_score() {
    let place = place_at(&Pose2::new(5.0, 3.0, 0.0));
    for degrees in [0.0f64, 37.0, 90.0, -120.0, 179.0] {
        let query = query_at(&Pose2::new(5.0, 3.0, degrees.to_radians()));
        let m = query.compare(&place).unwrap();
        let error = crate::geometry::wrap_angle(m.heading - degrees.to_radians());
        // Both signatures are binned to 6-degree sectors: one sector off at most.
        assert!(error.abs() <= 6.01f64.to_radians(), "{degrees}: {m:?}");
        assert!(m.score > 0.8, "{degrees}: {m:?}");
    }
}

#[test]
fn the_same_place_scores_above_another_place() {
    let place = place_at(&Pose2::new(5.0, 3.0, 0.0));
    // Half a metre off, turned: the same place.
    let same = query_at(&Pose2::new(5.4, 3.3, 1.0))
        .compare(&place)
        .unwrap();
    // Across the room.
    let other = query_at(&Pose2::new(10.5, 7.0, 1.0))
        .compare(&place)
        .unwrap();
    assert!(same.score > 0.6, "{same:?}");
    assert!(other.score < 0.5 * same.score, "{same:?} {other:?}");
}

#[test]
fn shifting_by_every_sector_is_a_rotation() {
    let x = 0b1011u64 | (1u64 << (SECTORS - 1));
    for s in 0..SECTORS {
        assert_eq!(rotate(x, s).count_ones(), x.count_ones());
        assert_eq!(rotate(rotate(x, s), SECTORS - s), x);
    }
    assert_eq!(rotate(1u64 << (SECTORS - 1), 1), 1);
}

#[test]
fn an_empty_query_or_a_full_place_compares_to_nothing() {
    let empty = QuerySignature::new(Vec::new(), 20.0);
    let place = place_at(&Pose2::new(5.0, 3.0, 0.0));
    assert_eq!(empty.compare(&place), None);
    let all = PlaceSignature {
        rings: [MASK; RINGS],
    };
    let full = Place {
        signature: all.clone(),
        raw: all,
        ..place
    };
    assert_eq!(query_at(&Pose2::new(5.0, 3.0, 0.0)).compare(&full), None);
}

#[test]
fn places_are_spaced_along_the_path() {
    let path: Vec<[f64; 2]> = (0..40).map(|k| [0.1 * k as f64, 0.0]).collect();
    let points = vec![[1.0, 1.0], [2.0, -1.0]];
    let places = places_of(7, &points, &path, 1.0, 20.0);
    // At 0, 1.0, 2.0 and 3.0 m (within rounding of the 0.1 m steps).
    assert_eq!(places.len(), 4, "{places:?}");
    assert!(places.iter().all(|p| p.submap == 7));
    assert!((places[1].centre.x - 1.0).abs() < 0.11);
}

#[test]
fn a_place_with_walls_where_the_query_sees_through_scores_lower() {
    let pose = Pose2::new(5.0, 3.0, 0.0);
    let query = query_at(&pose);
    let points = scan_points(&room(), &pose, 360, 20.0);
    // The same scan, and a ring of posts 1.2 m around the sensor, where it saw nothing.
    let posts = (0..60).map(|k| {
        let a = k as f64 * std::f64::consts::TAU / 60.0;
        [1.2 * a.cos(), 1.2 * a.sin()]
    });
    let raw = PlaceSignature::new(points.iter().copied().chain(posts), [0.0, 0.0], 20.0);
    let cluttered = Place {
        submap: 0,
        centre: Pose2::IDENTITY,
        signature: raw.dilated(),
        raw,
    };
    let clean = query.compare(&place_at(&pose)).unwrap();
    let worse = query.compare(&cluttered).unwrap();
    assert!(worse.score < clean.score - 0.3, "{clean:?} {worse:?}");
}
