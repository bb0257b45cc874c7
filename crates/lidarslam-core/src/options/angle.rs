//! Angles in options: written and read in degrees, used in radians.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::{Node, OptionField};

/// An angle that a configuration gives in degrees and the code uses in radians. Both
/// are kept, so that neither is a rounded round trip of the other: the radians of
/// `Angle::degrees(d)` are `d.to_radians()`, and `Angle::radians(r)` is `r` exactly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Angle {
    deg: f64,
    rad: f64,
}

impl Angle {
    pub fn degrees(deg: f64) -> Angle {
        Angle {
            deg,
            rad: deg.to_radians(),
        }
    }

    pub fn radians(rad: f64) -> Angle {
        Angle {
            deg: rad.to_degrees(),
            rad,
        }
    }

    pub fn rad(&self) -> f64 {
        self.rad
    }

    pub fn deg(&self) -> f64 {
        self.deg
    }
}

impl Serialize for Angle {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_f64(self.deg)
    }
}

impl<'de> Deserialize<'de> for Angle {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Angle, D::Error> {
        f64::deserialize(d).map(Angle::degrees)
    }
}

impl OptionField for Angle {
    fn node(&self) -> Node {
        Node::Value(toml::Value::Float(self.deg))
    }
}
