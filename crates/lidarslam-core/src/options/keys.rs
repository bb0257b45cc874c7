//! Which keys a TOML table may set: the public fields of its options struct.
//!
//! Serde knows every field, internal ones too (Rust code builds the structs), so the
//! keys are checked here, on the struct's entries, before serde reads the values: an
//! internal key is refused naming the value it is fixed at, an unknown one naming the
//! keys there are.

use super::{join, Entry, Node};
use crate::error::{Error, Result};

/// Refuses the first key of `table` (the TOML table at key path `section`, read into
/// the struct whose entries are `entries`) that is not a public option. `internal`:
/// the table is inside an internal field, so none of its keys is an option.
pub(super) fn check_keys(
    table: &toml::Table,
    entries: &[Entry],
    section: &str,
    internal: bool,
) -> Result<()> {
    for (key, value) in table {
        let Some(entry) = entries.iter().find(|e| e.key == key) else {
            return Err(unknown(section, key, entries, internal));
        };
        let inside = internal || entry.internal;
        match (&entry.node, value) {
            // A table that sets keys: the first of them is named (with its value).
            (Node::Table(children), toml::Value::Table(t)) if !t.is_empty() || !inside => {
                check_keys(t, children, &join(section, key), inside)?
            }
            (Node::Table(_), _) if inside => {
                return Err(refused(format!(
                    "[{section}] {key} is not an option: its keys are fixed (internal)"
                )))
            }
            (Node::Value(fixed), _) if inside => {
                return Err(refused(format!(
                    "[{section}] {key} is not an option: it is fixed at {fixed} (internal)"
                )))
            }
            // A value of the wrong type: serde names it.
            _ => {}
        }
    }
    Ok(())
}

fn refused(message: String) -> Error {
    Error::Config { message }
}

fn unknown(section: &str, key: &str, entries: &[Entry], internal: bool) -> Error {
    let public: Vec<&str> = entries
        .iter()
        .filter(|e| !internal && !e.internal)
        .map(|e| e.key)
        .collect();
    let known = if public.is_empty() {
        "the table holds no options".to_string()
    } else {
        let quoted: Vec<String> = public.iter().map(|k| format!("`{k}`")).collect();
        format!("expected one of {}", quoted.join(", "))
    };
    let hint = public
        .iter()
        .map(|&k| (edit_distance(key, k), k))
        .min()
        .filter(|&(d, k)| d <= (k.len() / 3).max(1))
        .map_or(String::new(), |(_, k)| format!(", did you mean `{k}`?"));
    refused(format!("[{section}] {key}: unknown key{hint} ({known})"))
}

/// Levenshtein distance (insertions, deletions and substitutions of characters): how
/// far a misspelt key is from a known one.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let substituted = diagonal + usize::from(ca != cb);
            diagonal = row[j + 1];
            row[j + 1] = substituted.min(row[j] + 1).min(row[j + 1] + 1);
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod tests {
    use super::edit_distance;

    #[test]
    fn edit_distance_counts_edits() {
        assert_eq!(edit_distance("min_scor", "min_score"), 1);
        assert_eq!(edit_distance("min_score", "min_score"), 0);
        assert_eq!(edit_distance("windwo_m", "window_m"), 2);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
    }
}
