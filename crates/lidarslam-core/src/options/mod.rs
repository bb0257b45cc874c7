//! Options: each one defined once, in Rust, with its doc comment, its default and its
//! check side by side (the [`options!`](crate::options!) macro), read from TOML and
//! written back as the commented configuration that `lidarslam config` prints.
//!
//! An options struct is nested as the system is (`[slam]`, `[slam.frontend]`,
//! `[slam.frontend.icp]`, ...). Every field is a TOML key: its name says its unit
//! (`_m` metres, `_deg` degrees, `_s` seconds), angles are read and written in degrees
//! through [`Angle`]. Reading ([`from_toml_table`]) rejects unknown keys and values of
//! the wrong type, then checks every value (ranges, fractions) before any work starts;
//! an error names the key path, e.g. `[slam.loop_closure] min_score = 1.5: must be
//! within [0, 1]`.

mod angle;
mod bounds;
mod checks;
mod text;

pub use angle::Angle;
pub use bounds::*;
pub use checks::*;
pub use text::{from_toml_str, from_toml_table, to_toml};

use crate::error::{Error, Result};

/// A documented entry of an options struct, for the written configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    pub key: &'static str,
    /// The field's doc comment (one string, lines separated by `\n`).
    pub doc: &'static str,
    pub node: Node,
}

/// A value of the written configuration: a TOML value, or a nested options table.
#[derive(Clone, Debug, PartialEq)]
pub enum Node {
    Value(toml::Value),
    Table(Vec<Entry>),
}

/// An options struct (made by [`options!`](crate::options!)).
pub trait Options: Default + serde::Serialize + serde::de::DeserializeOwned + OptionField {
    /// Checks every value; `section` is the struct's key path (e.g. `slam.frontend`).
    fn validate(&self, section: &str) -> Result<()>;
    /// The documented entries, in definition order.
    fn entries(&self) -> Vec<Entry>;
}

/// A type an options field can have: a TOML value, or a nested options struct.
pub trait OptionField {
    /// Checks a nested struct's values (nothing for a plain value).
    fn check_nested(&self, _section: &str, _key: &'static str) -> Result<()> {
        Ok(())
    }
    fn node(&self) -> Node;
}

impl OptionField for f64 {
    fn node(&self) -> Node {
        Node::Value(toml::Value::Float(*self))
    }
}

impl OptionField for bool {
    fn node(&self) -> Node {
        Node::Value(toml::Value::Boolean(*self))
    }
}

impl OptionField for usize {
    fn node(&self) -> Node {
        Node::Value(match i64::try_from(*self) {
            Ok(v) => toml::Value::Integer(v),
            Err(_) => toml::Value::String(self.to_string()),
        })
    }
}

/// Implements [`OptionField`] for unit enums that serde writes as strings.
#[macro_export]
macro_rules! option_enum {
    ($($t:ty),* $(,)?) => {$(
        impl $crate::options::OptionField for $t {
            fn node(&self) -> $crate::options::Node {
                $crate::options::Node::Value(
                    toml::Value::try_from(self)
                        .unwrap_or_else(|_| toml::Value::String(format!("{self:?}"))),
                )
            }
        }
    )*};
}

/// Applies a field's check: the error names the key path and the value.
pub fn apply_check<T: OptionField>(
    value: &T,
    check: impl Fn(&T) -> std::result::Result<(), String>,
    section: &str,
    key: &'static str,
) -> Result<()> {
    check(value).map_err(|reason| Error::InvalidOption {
        section: section.to_string(),
        key,
        value: match value.node() {
            Node::Value(v) => v.to_string(),
            Node::Table(_) => "{...}".into(),
        },
        reason,
    })
}

/// The key path of field `key` of the struct at `section`.
pub fn join(section: &str, key: &str) -> String {
    if section.is_empty() {
        key.to_string()
    } else if key.is_empty() {
        section.to_string()
    } else {
        format!("{section}.{key}")
    }
}

/// Defines an options struct: each field with its doc comment, its default and,
/// after `=>`, its check (a `Fn(&T) -> Result<(), String>`, see [`checks`]).
///
/// ```ignore
/// options! {
///     /// Options of the thing.
///     pub struct ThingOptions {
///         /// Cell size, metres.
///         pub cell_m: f64 = 0.05 => positive;
///         /// The nested part.
///         pub part: PartOptions = PartOptions::default();
///     }
/// }
/// ```
/// A check of several fields together follows the struct: `check Self::check_values;`
/// (a `fn(&Self, section: &str) -> Result<()>`). The struct derives `Clone, Copy,
/// Debug, PartialEq` and serde (unknown keys are errors; missing keys take their
/// defaults).
#[macro_export]
macro_rules! options {
    (
        $(#[doc = $sdoc:literal])*
        pub struct $name:ident {
            $(
                $(#[doc = $doc:literal])*
                pub $field:ident : $ty:ty = $default:expr $(=> $check:expr)? ;
            )*
        }
        $(check $struct_check:path;)?
    ) => {
        $(#[doc = $sdoc])*
        #[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
        #[serde(deny_unknown_fields, default)]
        pub struct $name {
            $( $(#[doc = $doc])* pub $field: $ty, )*
        }

        impl Default for $name {
            fn default() -> Self {
                $name { $( $field: $default, )* }
            }
        }

        impl $crate::options::OptionField for $name {
            fn check_nested(&self, section: &str, key: &'static str) -> $crate::Result<()> {
                $crate::options::Options::validate(self, &$crate::options::join(section, key))
            }
            fn node(&self) -> $crate::options::Node {
                $crate::options::Node::Table($crate::options::Options::entries(self))
            }
        }

        impl $crate::options::Options for $name {
            #[allow(unused_imports)]
            fn validate(&self, section: &str) -> $crate::Result<()> {
                use $crate::options::*;
                $(
                    OptionField::check_nested(&self.$field, section, stringify!($field))?;
                    $( apply_check(&self.$field, $check, section, stringify!($field))?; )?
                )*
                $( $struct_check(self, section)?; )?
                Ok(())
            }
            fn entries(&self) -> Vec<$crate::options::Entry> {
                vec![$(
                    $crate::options::Entry {
                        key: stringify!($field),
                        doc: concat!($($doc, "\n"),*),
                        node: $crate::options::OptionField::node(&self.$field),
                    },
                )*]
            }
        }
    };
}

#[cfg(test)]
mod tests;
