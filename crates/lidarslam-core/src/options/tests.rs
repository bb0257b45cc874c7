use super::*;
use crate::pipeline::SlamOptions;

fn slam(text: &str) -> Result<SlamOptions> {
    from_toml_str(text, "slam")
}

fn message(text: &str) -> String {
    slam(text).expect_err(text).to_string()
}

/// A change of the options in code (how an internal value is set).
type Change = fn(&mut SlamOptions);

/// The error of the defaults changed by `change`, checked as `Slam::new` checks them.
fn invalid(change: Change) -> String {
    let mut o = SlamOptions::default();
    change(&mut o);
    o.validate("slam").expect_err("invalid").to_string()
}

#[test]
fn the_written_defaults_read_back_as_the_defaults() {
    let text = to_toml(&SlamOptions::default(), "slam", " doc");
    let table: toml::Table = toml::from_str(&text).unwrap();
    let section = table["slam"].as_table().unwrap();
    assert_eq!(
        from_toml_table::<SlamOptions>(section, "slam").unwrap(),
        SlamOptions::default()
    );
    // Changed values too.
    let text = "[frontend]\nwindow_deg = 12.5\n[loop_closure.global]\nevery = 7\n";
    let o = slam(text).unwrap();
    let back = to_toml(&o, "slam", "");
    let table: toml::Table = toml::from_str(&back).unwrap();
    assert_eq!(
        from_toml_table::<SlamOptions>(table["slam"].as_table().unwrap(), "slam").unwrap(),
        o
    );
}

#[test]
fn missing_keys_take_their_defaults_and_angles_are_degrees() {
    let o = slam("[frontend]\nwindow_deg = 12\n").unwrap();
    assert_eq!(o.frontend.window_deg.rad(), 12f64.to_radians());
    assert_eq!(o.frontend.window_deg.deg(), 12.0);
    assert_eq!(o.loop_closure, SlamOptions::default().loop_closure);
    assert_eq!(Angle::radians(0.25).rad(), 0.25);
}

#[test]
fn an_unknown_key_names_its_table() {
    let m = message("[loop_closure]\nmin_scor = 0.5\n");
    assert!(
        m.starts_with("[slam.loop_closure] min_scor: unknown key, did you mean `min_score`?"),
        "{m}"
    );
    assert!(message("nope = 1\n").starts_with("[slam] nope: unknown key ("));
    assert!(message("[frontend.icp]\nkernel_scale = 1\n")
        .starts_with("[slam.frontend.icp] kernel_scale: unknown key"));
}

#[test]
fn a_wrong_type_names_its_key() {
    let m = message("[frontend]\nwindow_m = \"wide\"\n");
    assert!(
        m.starts_with("[slam.frontend] window_m: invalid type"),
        "{m}"
    );
    let m = message("[frontend]\nprediction = \"sometimes\"\n");
    assert!(
        m.starts_with("[slam.frontend] prediction: unknown variant `sometimes`"),
        "{m}"
    );
    let m = message("[loop_closure]\nevery = -3\n");
    assert!(
        m.starts_with("[slam.loop_closure] every: invalid value"),
        "{m}"
    );
}

#[test]
fn a_value_out_of_range_is_rejected_with_its_key_path() {
    assert_eq!(
        message("[loop_closure]\nmin_score = 1.5\n"),
        "[slam.loop_closure] min_score = 1.5: must be within [0, 1]"
    );
    assert_eq!(
        message("[frontend.submap]\ncell_m = 0.0\n"),
        "[slam.frontend.submap] cell_m = 0.0: must be within [0.01, 10]"
    );
    assert_eq!(
        invalid(|o| o.frontend.icp.prior_fade = -1.0),
        "[slam.frontend.icp] prior_fade = -1.0: must be a finite number >= 0"
    );
    assert_eq!(
        message("[frontend]\nscans_per_submap = 1\n"),
        "[slam.frontend] scans_per_submap = 1: must be within [2, 1000]"
    );
    // Checked by the system itself, too, for options built in code.
    let mut o = SlamOptions::default();
    o.loop_closure.global.min_score = 2.0;
    assert_eq!(
        crate::pipeline::Slam::new(o).err().map(|e| e.to_string()),
        Some("[slam.loop_closure.global] min_score = 2.0: must be within [0, 1]".into())
    );
}

#[test]
fn every_key_is_documented() {
    fn walk(entries: &[Entry], path: &str) {
        for e in entries {
            assert!(!e.doc.trim().is_empty(), "{path}.{} has no doc", e.key);
            if let Node::Table(children) = &e.node {
                walk(children, &join(path, e.key));
            }
        }
    }
    walk(&SlamOptions::default().entries(), "slam");
    let text = to_toml(&SlamOptions::default(), "slam", " doc");
    let lines: Vec<&str> = text.lines().collect();
    for (k, line) in lines.iter().enumerate() {
        if line.contains(" = ") && !line.starts_with('#') {
            assert!(k > 0 && lines[k - 1].starts_with('#'), "{line}");
        }
    }
}

#[test]
fn limits_that_used_to_run_still_do_and_values_that_hang_or_fail_later_do_not() {
    // No limit: an infinite range or interval is a valid choice.
    let o = slam("max_range_m = inf\n[frontend]\nmax_interval_s = inf\n").unwrap();
    assert!(o.max_range_m.is_infinite() && o.frontend.max_interval_s.is_infinite());
    let mut o = SlamOptions::default();
    o.frontend.search_range_m = f64::INFINITY;
    o.validate("slam").unwrap();
    // A zero sector would make the global search's sector count unbounded.
    assert_eq!(
        invalid(|o| o.loop_closure.global.sector_deg = Angle::degrees(0.0)),
        "[slam.loop_closure.global] sector_deg = 0.0: must be within [1, 360] degrees"
    );
    // A zero sigma would give the graph an infinite information.
    assert!(message("[pose_graph]\nclosure_sigma_deg = 0\n")
        .starts_with("[slam.pose_graph] closure_sigma_deg = 0.0: must be within (0, 180]"));
    // Checks of several fields: a hit below an unknown cell.
    assert_eq!(
        invalid(|o| {
            o.frontend.submap.unknown = 0.5;
            o.frontend.submap.hit = 0.4;
        }),
        "[slam.frontend.submap] hit = 0.4: must be >= unknown (0.5)"
    );
}

#[test]
fn the_defaults_and_the_shipped_configuration_validate() {
    SlamOptions::default().validate("slam").unwrap();
    let text = include_str!("../../../../config/default.toml");
    let table: toml::Table = toml::from_str(text).unwrap();
    let o: SlamOptions = from_toml_table(table["slam"].as_table().unwrap(), "slam").unwrap();
    assert_eq!(o, SlamOptions::default());
}

#[test]
fn options_that_imply_unbounded_work_or_memory_are_rejected_with_their_bound() {
    // The report of issue 19: 24 GB allocated, then killed.
    assert_eq!(
        message("[frontend]\nwindow_m = 1000\nwindow_deg = 180\n"),
        "[slam.frontend] window_m = 1000.0: must be within [0, 20]"
    );
    let cases = [
        (
            "[frontend]\nwide_window_m = 21\n",
            "[slam.frontend] wide_window_m = 21.0: must be within [0, 20]",
        ),
        (
            "[frontend.submap]\ncell_m = 0.005\n",
            "[slam.frontend.submap] cell_m = 0.005: must be within [0.01, 10]",
        ),
        (
            "[frontend.submap]\ngrid_range_m = 1e6\n",
            "[slam.frontend.submap] grid_range_m = 1000000.0: must be within [0.01, 200]",
        ),
        (
            "[loop_closure]\nmax_distance_m = 1e9\n",
            "[slam.loop_closure] max_distance_m = 1000000000.0: must be within [0, 1000]",
        ),
        (
            "[loop_closure.global]\nplaces = 65\n",
            "[slam.loop_closure.global] places = 65: must be within [0, 64]",
        ),
    ];
    for (text, want) in cases {
        assert_eq!(message(text), want, "{text}");
    }
    // Internal values are checked as well, set in code.
    let cases: [(Change, &str); 19] = [
        (
            |o| o.frontend.retry_window_m = 25.0,
            "[slam.frontend] retry_window_m = 25.0: must be within [0, 20]",
        ),
        (
            |o| o.frontend.wide_cell_m = 0.001,
            "[slam.frontend] wide_cell_m = 0.001: must be within [0.01, 10]",
        ),
        (
            |o| o.frontend.submap.sigma_m = 5.0,
            "[slam.frontend.submap] sigma_m = 5.0: must be within [0, 1]",
        ),
        (
            |o| o.frontend.submap.margin_m = 50.0,
            "[slam.frontend.submap] margin_m = 50.0: must be within [0, 10]",
        ),
        (
            |o| o.frontend.icp.max_iterations = 5000,
            "[slam.frontend.icp] max_iterations = 5000: must be within [0, 1000]",
        ),
        (
            |o| o.loop_closure.icp.max_iterations = 5000,
            "[slam.loop_closure.icp] max_iterations = 5000: must be within [0, 1000]",
        ),
        (
            |o| o.pose_graph.iterations = 100_000,
            "[slam.pose_graph] iterations = 100000: must be within [0, 1000]",
        ),
        (
            |o| o.pose_graph.final_iterations = 100_000,
            "[slam.pose_graph] final_iterations = 100000: must be within [0, 1000]",
        ),
        (
            |o| o.pose_graph.outlier_rounds = 50,
            "[slam.pose_graph] outlier_rounds = 50: must be within [0, 20]",
        ),
        (
            |o| o.loop_closure.window_m = 100.0,
            "[slam.loop_closure] window_m = 100.0: must be within [0, 20]",
        ),
        (
            |o| o.loop_closure.wide_window_m = 100.0,
            "[slam.loop_closure] wide_window_m = 100.0: must be within [0, 20]",
        ),
        (
            |o| o.loop_closure.max_candidates = 500,
            "[slam.loop_closure] max_candidates = 500: must be within [0, 100]",
        ),
        (
            |o| o.loop_closure.global.cell_m = 0.001,
            "[slam.loop_closure.global] cell_m = 0.001: must be within [0.01, 10]",
        ),
        (
            |o| o.loop_closure.global.sector_deg = Angle::degrees(0.001),
            "[slam.loop_closure.global] sector_deg = 0.001: must be within [1, 360] degrees",
        ),
        (
            |o| o.loop_closure.global.max_candidates = 5000,
            "[slam.loop_closure.global] max_candidates = 5000: must be within [0, 1000]",
        ),
        (
            |o| o.loop_closure.global.path_margin_m = 1000.0,
            "[slam.loop_closure.global] path_margin_m = 1000.0: must be within [0, 100]",
        ),
        (
            |o| o.loop_closure.global.query_nodes = 5000,
            "[slam.loop_closure.global] query_nodes = 5000: must be within [0, 1000]",
        ),
        (
            |o| o.loop_closure.global.query_points = 100_000,
            "[slam.loop_closure.global] query_points = 100000: must be within [1, 10000]",
        ),
        (
            |o| {
                o.frontend.retry_window_m = 5.0;
                o.frontend.retry_window_deg = Angle::degrees(90.0);
            },
            "[slam.frontend] retry_window_m = 5.0: with its angle",
        ),
    ];
    for (change, want) in cases {
        let m = invalid(change);
        assert!(m.starts_with(want), "{m}");
    }
    // Products that each field's bound allows: checked by the struct.
    let m = message("[frontend]\nwindow_m = 20\nwindow_deg = 180\n");
    assert!(
        m.starts_with("[slam.frontend] window_m = 20.0: with its angle, ")
            && m.contains("candidates per point on cells of 0.05 m (at most 1.678e7)"),
        "{m}"
    );
    let m = message("[frontend.submap]\ncell_m = 0.01\ngrid_range_m = 200\n");
    assert!(
        m.starts_with("[slam.frontend.submap] grid_range_m = 200.0: with cell_m = 0.01 and the grid's 1 m margin, a grid of 40200 x 40200 cells"),
        "{m}"
    );
    // The bounds themselves are allowed, where their products are.
    let mut o = slam("[frontend]\nwindow_m = 20\nwindow_deg = 0\nwide_window_m = 20\n").unwrap();
    o.loop_closure.wide_window_m = 20.0;
    o.validate("slam").unwrap();
    slam("[frontend.submap]\ncell_m = 0.01\n").unwrap();
}

/// The leaves of a written configuration's table, as key paths.
fn leaves(table: &toml::Table, path: &str, out: &mut Vec<String>) {
    for (key, value) in table {
        match value {
            toml::Value::Table(t) => leaves(t, &join(path, key), out),
            _ => out.push(join(path, key)),
        }
    }
}

#[test]
fn at_most_25_slam_keys_are_public() {
    // The limit, on what `lidarslam config` writes: the rest is internal.
    let text = to_toml(&SlamOptions::default(), "slam", " doc");
    let table: toml::Table = toml::from_str(&text).unwrap();
    let mut keys = Vec::new();
    leaves(table["slam"].as_table().unwrap(), "slam", &mut keys);
    assert!(keys.len() <= 25, "{} public keys: {keys:?}", keys.len());
    // What Python's `slam_options` gives is the same set.
    let mut again = Vec::new();
    leaves(&to_toml_table(&SlamOptions::default()), "slam", &mut again);
    assert_eq!(again, keys);
}

#[test]
fn an_internal_key_is_refused_naming_its_fixed_value() {
    assert_eq!(
        message("[frontend]\nicp_min_score = 0.5\n"),
        "[slam.frontend] icp_min_score is not an option: it is fixed at 0.7 (internal)"
    );
    assert_eq!(
        message("[loop_closure]\nwindow_deg = 40\n"),
        "[slam.loop_closure] window_deg is not an option: it is fixed at 30.0 (internal)"
    );
    // A table that is internal as a whole: the frontend's value, not IcpOptions' own.
    assert_eq!(
        message("[frontend.icp]\nmax_correspondence_m = 0.5\n"),
        "[slam.frontend.icp] max_correspondence_m is not an option: it is fixed at 0.3 (internal)"
    );
    assert_eq!(
        message("[loop_closure.icp]\n"),
        "[slam.loop_closure] icp is not an option: its keys are fixed (internal)"
    );
    // Public keys beside them are still read.
    let o = slam("[frontend]\nwindow_m = 0.2\n[frontend.submap]\ncell_m = 0.1\n").unwrap();
    assert_eq!((o.frontend.window_m, o.frontend.submap.cell_m), (0.2, 0.1));
}
