//! The `internal` fields of `options!`, on structs made for the tests: not read from
//! TOML, not written, still defaulted and checked.

use super::*;

crate::options! {
    /// A part used both inside `Outer` (internal there) and on its own.
    pub struct Part {
        /// Iterations.
        pub iterations: usize = 10 => count_within(0, 100);
    }
}

crate::options! {
    /// The struct of the tests.
    pub struct Outer {
        /// A public key.
        pub cell_m: f64 = 0.05 => positive;
        /// An internal constant.
        internal score: f64 = 0.7 => fraction;
        /// An internal angle.
        internal turn_deg: Angle = Angle::degrees(2.0) => angle_up_to(180.0);
        /// A public table.
        pub public: Part = Part::default();
        /// An internal table.
        internal solver: Part = Part { iterations: 20 };
    }
}

fn read(text: &str) -> Result<Outer> {
    from_toml_str(text, "outer")
}

fn refused(text: &str) -> String {
    read(text).expect_err(text).to_string()
}

#[test]
fn an_internal_key_is_refused_naming_its_fixed_value() {
    assert_eq!(
        refused("score = 0.5\n"),
        "[outer] score is not an option: it is fixed at 0.7 (internal)"
    );
    assert_eq!(
        refused("turn_deg = 3\n"),
        "[outer] turn_deg is not an option: it is fixed at 2.0 (internal)"
    );
    // Whatever the value's type: the key itself is refused.
    assert_eq!(
        refused("score = \"high\"\n"),
        "[outer] score is not an option: it is fixed at 0.7 (internal)"
    );
}

#[test]
fn an_internal_table_is_refused_as_a_whole() {
    // Its keys, with the values it is fixed at (its parent's default, not the part's).
    assert_eq!(
        refused("[solver]\niterations = 5\n"),
        "[outer.solver] iterations is not an option: it is fixed at 20 (internal)"
    );
    // Its header alone.
    assert_eq!(
        refused("[solver]\n"),
        "[outer] solver is not an option: its keys are fixed (internal)"
    );
    assert_eq!(
        refused("solver = 3\n"),
        "[outer] solver is not an option: its keys are fixed (internal)"
    );
    assert_eq!(
        refused("[solver]\nnope = 1\n"),
        "[outer.solver] nope: unknown key (the table holds no options)"
    );
    // The same struct elsewhere keeps its keys.
    let part: Part = from_toml_str("iterations = 5\n", "part").unwrap();
    assert_eq!(part.iterations, 5);
    assert_eq!(
        read("[public]\niterations = 5\n")
            .unwrap()
            .public
            .iterations,
        5
    );
}

#[test]
fn an_unknown_key_names_the_public_keys_only() {
    assert_eq!(
        refused("nope = 1\n"),
        "[outer] nope: unknown key (expected one of `cell_m`, `public`)"
    );
}

#[test]
fn internal_fields_are_not_written_but_keep_their_defaults_and_checks() {
    let text = to_toml(&Outer::default(), "outer", " doc");
    assert_eq!(
        text,
        "# doc\n[outer]\n# A public key.\ncell_m = 0.05\n\n# A public table.\n\
         [outer.public]\n# Iterations.\niterations = 10\n"
    );
    let table: toml::Table = toml::from_str(&text).unwrap();
    let back: Outer = from_toml_table(table["outer"].as_table().unwrap(), "outer").unwrap();
    assert_eq!(back, Outer::default());
    assert_eq!(back.solver.iterations, 20);
    assert_eq!(
        to_toml_table(&Outer::default()),
        table["outer"].as_table().unwrap().clone()
    );
    // Set in code, an internal value is still checked.
    let o = Outer {
        score: 1.5,
        ..Default::default()
    };
    assert_eq!(
        o.validate("outer").unwrap_err().to_string(),
        "[outer] score = 1.5: must be within [0, 1]"
    );
    let mut o = Outer::default();
    o.solver.iterations = 500;
    assert_eq!(
        o.validate("outer").unwrap_err().to_string(),
        "[outer.solver] iterations = 500: must be within [0, 100]"
    );
}
