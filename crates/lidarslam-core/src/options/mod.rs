//! Options: each one defined once, in Rust, with its doc comment, its default and its
//! check side by side (the [`options!`](crate::options!) macro), read from TOML and
//! written back as the commented configuration that `lidarslam config` prints.
//!
//! An options struct is nested as the system is (`[slam]`, `[slam.frontend]`,
//! `[slam.frontend.submap]`, ...). A field is a TOML key (`pub`) or an internal constant
//! (`internal`, see [`options!`](crate::options!)): its name says its unit (`_m`
//! metres, `_deg` degrees, `_s` seconds), angles are read and written in degrees
//! through [`Angle`]. Reading ([`from_toml_table`]) rejects unknown and internal keys
//! and values of the wrong type, then checks every value, internal ones included
//! (ranges, fractions), before any work starts; an error names the key path, e.g.
//! `[slam.loop_closure] min_score = 1.5: must be within [0, 1]`.
//!
//! Internal fields are what a user should not tune (the issue that made them so asked
//! for at most 25 `[slam]` keys): they keep their doc, default and check beside the
//! public ones, Rust code may still set them on the struct, but TOML can neither set
//! nor see them.

mod angle;
mod bounds;
mod checks;
mod keys;
mod text;

pub use angle::Angle;
pub use bounds::*;
pub use checks::*;
pub use text::{from_toml_str, from_toml_table, to_toml, to_toml_table};

use crate::error::{Error, Result};

/// A documented entry of an options struct, for the written configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    pub key: &'static str,
    /// The field's doc comment (one string, lines separated by `\n`).
    pub doc: &'static str,
    /// Declared `internal`: not a TOML key (nor is anything in its table).
    pub internal: bool,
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
///         /// Blur of the grid, metres.
///         internal sigma_m: f64 = 0.05 => within(0.0, 1.0);
///         /// The nested part.
///         pub part: PartOptions = PartOptions::default();
///         /// A nested part no user tunes.
///         internal solver: SolverOptions = SolverOptions::default();
///     }
/// }
/// ```
/// A field starts with `pub` (a TOML key) or `internal`. An internal field is still a
/// `pub` field of the struct, with its default and its check (Rust code and tests set
/// it on the struct), but it is not a TOML key: [`from_toml_table`] refuses it naming
/// the value it is fixed at, [`to_toml`] does not write it. An internal nested struct
/// is internal as a whole; mark it at the field, not inside the struct, when the
/// struct serves elsewhere too (`IcpOptions` is also the ICP binding's keyword
/// arguments, all of them settable there).
///
/// A check of several fields together follows the struct: `check Self::check_values;`
/// (a `fn(&Self, section: &str) -> Result<()>`). The struct derives `Clone, Copy,
/// Debug, PartialEq` and serde (missing keys take their defaults; unknown keys are
/// errors, refused before serde by [`from_toml_table`] with the public keys named).
#[macro_export]
macro_rules! options {
    (
        $(#[doc = $sdoc:literal])*
        pub struct $name:ident {
            $(
                $(#[doc = $doc:literal])*
                $kind:ident $field:ident : $ty:ty = $default:expr $(=> $check:expr)? ;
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
                        internal: $crate::__option_is_internal!($kind),
                        node: $crate::options::OptionField::node(&self.$field),
                    },
                )*]
            }
        }
    };
}

/// `true` for a field declared `internal`, `false` for `pub` (see [`options!`](crate::options!)).
#[doc(hidden)]
#[macro_export]
macro_rules! __option_is_internal {
    (pub) => {
        false
    };
    (internal) => {
        true
    };
    ($other:ident) => {
        compile_error!(concat!(
            "an options field starts with `pub` or `internal`, not `",
            stringify!($other),
            "`"
        ))
    };
}

#[cfg(test)]
mod internal_tests;
#[cfg(test)]
mod tests;
