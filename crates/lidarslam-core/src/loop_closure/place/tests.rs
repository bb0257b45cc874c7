use super::*;
use crate::sim::scan_points;

/// The tests' furnished room (no symmetry to alias).
fn room() -> crate::sim::World {
    crate::testing::furnished_room(vec![[6.0, 4.5, 0.6], [10.0, 2.0, 0.3], [2.5, 7.5, 0.4]])
}

/// The signature of a 360-beam scan taken at `pose` in the room, in the robot's frame.
fn signature_at(pose: &Pose2) -> PlaceSignature {
    let points = scan_points(&room(), pose, 360, 20.0);
    PlaceSignature::new(points, [0.0, 0.0], 20.0)
}

#[test]
fn a_turned_sensor_gives_its_heading_and_a_high_score() {
    let place = signature_at(&Pose2::new(5.0, 3.0, 0.0)).dilated();
    for degrees in [0.0f64, 37.0, 90.0, -120.0, 179.0] {
        let query = signature_at(&Pose2::new(5.0, 3.0, degrees.to_radians()));
        let m = query.compare(&place).unwrap();
        let error = crate::geometry::wrap_angle(m.heading - degrees.to_radians());
        // Both signatures are binned to 6-degree sectors: one sector off at most.
        assert!(error.abs() <= 6.01f64.to_radians(), "{degrees}: {m:?}");
        assert!(m.score > 0.8, "{degrees}: {m:?}");
    }
}

#[test]
fn the_same_place_scores_above_another_place() {
    let place = signature_at(&Pose2::new(5.0, 3.0, 0.0)).dilated();
    // Half a metre off, turned: the same place.
    let same = signature_at(&Pose2::new(5.4, 3.3, 1.0))
        .compare(&place)
        .unwrap();
    // Across the room.
    let other = signature_at(&Pose2::new(10.5, 7.0, 1.0))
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
    let empty = PlaceSignature::new(Vec::new(), [0.0, 0.0], 20.0);
    let place = signature_at(&Pose2::new(5.0, 3.0, 0.0)).dilated();
    assert_eq!(empty.compare(&place), None);
    let full = PlaceSignature {
        rings: [MASK; RINGS],
    };
    assert_eq!(
        signature_at(&Pose2::new(5.0, 3.0, 0.0)).compare(&full),
        None
    );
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
