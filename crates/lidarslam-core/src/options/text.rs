//! Options from TOML, and back to the commented TOML that `lidarslam config` prints.

use super::keys::check_keys;
use super::{join, Entry, Node, Options};
use crate::error::{Error, Result};

/// Options of type `O` from the TOML table at key path `section` (e.g. `slam`): missing
/// keys take their defaults; an unknown or internal key, a value of the wrong type or
/// one that fails its check is an error naming its key path.
pub fn from_toml_table<O: Options>(table: &toml::Table, section: &str) -> Result<O> {
    check_keys(table, &O::default().entries(), section, false)?;
    let options: O = toml::Value::Table(table.clone())
        .try_into()
        .map_err(|e: toml::de::Error| config_error(section, &e.to_string()))?;
    options.validate(section)?;
    Ok(options)
}

/// As [`from_toml_table`], from TOML text holding the table's keys.
pub fn from_toml_str<O: Options>(text: &str, section: &str) -> Result<O> {
    let table: toml::Table = toml::from_str(text).map_err(|e| Error::Config {
        message: format!("not valid TOML: {}", e.message()),
    })?;
    from_toml_table(&table, section)
}

/// A serde error of the table at `section` as one line: `[section.path] key: what`.
/// (toml's messages end in "in `path`", the path from the table to the value. Unknown
/// keys never reach serde: `check_keys` refuses them first.)
fn config_error(section: &str, message: &str) -> Error {
    let mut lines = message.lines().filter(|l| !l.trim().is_empty());
    let what = lines.next().unwrap_or("invalid configuration").to_string();
    let path = lines
        .find_map(|l| l.strip_prefix("in `").and_then(|l| l.strip_suffix('`')))
        .unwrap_or("");
    let full = join(section, path);
    let message = match full.rsplit_once('.') {
        Some((table, key)) => format!("[{table}] {key}: {what}"),
        None => format!("[{full}]: {what}"),
    };
    Error::Config { message }
}

/// `options` as TOML: the table at key path `section` with `doc` above its header, every
/// public key with its doc comment above it, nested tables after the keys (internal
/// fields are not written: they are no keys).
pub fn to_toml<O: Options>(options: &O, section: &str, doc: &str) -> String {
    let mut out = String::new();
    write_table(&mut out, section, doc, &options.entries());
    out
}

/// `options`' public keys as a TOML table (what [`to_toml`] writes, without the docs):
/// it reads back as `options` when their internal fields are at their defaults.
pub fn to_toml_table<O: Options>(options: &O) -> toml::Table {
    fn table(entries: &[Entry]) -> toml::Table {
        let public = entries.iter().filter(|e| !e.internal);
        public
            .map(|e| {
                let value = match &e.node {
                    Node::Value(v) => v.clone(),
                    Node::Table(children) => toml::Value::Table(table(children)),
                };
                (e.key.to_string(), value)
            })
            .collect()
    }
    table(&options.entries())
}

fn comment(out: &mut String, doc: &str) {
    for line in doc.lines() {
        let line = line.strip_prefix(' ').unwrap_or(line);
        if line.is_empty() {
            out.push_str("#\n");
        } else {
            out.push_str("# ");
            out.push_str(line);
            out.push('\n');
        }
    }
}

fn write_table(out: &mut String, section: &str, doc: &str, entries: &[Entry]) {
    comment(out, doc);
    out.push_str(&format!("[{section}]\n"));
    let public: Vec<&Entry> = entries.iter().filter(|e| !e.internal).collect();
    for e in &public {
        if let Node::Value(v) = &e.node {
            comment(out, e.doc);
            out.push_str(&format!("{} = {v}\n", e.key));
        }
    }
    for e in &public {
        if let Node::Table(children) = &e.node {
            out.push('\n');
            write_table(out, &join(section, e.key), e.doc, children);
        }
    }
}
