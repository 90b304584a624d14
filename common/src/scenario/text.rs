//! Settings written in TOML as the same text the command line takes (`builtin:ispace`,
//! `uplink`, `2d`, ...): `#[serde(with = "text")]` on a field whose type has `FromStr` and
//! `Display`, so a scenario file and a flag parse through one function.

use serde::{de::Error as _, Deserialize, Deserializer, Serializer};
use std::fmt::Display;
use std::str::FromStr;

pub fn serialize<T: Display, S: Serializer>(v: &T, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(v)
}

pub fn deserialize<'de, T, D>(d: D) -> Result<T, D::Error>
where
    T: FromStr,
    T::Err: Display,
    D: Deserializer<'de>,
{
    let s = String::deserialize(d)?;
    s.parse().map_err(D::Error::custom)
}

impl FromStr for crate::gsm::GainTable {
    type Err = crate::gsm::GsmError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s)
    }
}

impl crate::gsm::FpSource {
    /// The name used on the command line and in scenario files.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Reference => "reference",
            Self::Measured => "measured",
            Self::Model => "model",
        }
    }
}

impl std::fmt::Display for crate::gsm::FpSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for crate::gsm::FpSource {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        [Self::Reference, Self::Measured, Self::Model]
            .into_iter()
            .find(|v| v.as_str() == s)
            .ok_or_else(|| format!("`{s}` (expected reference, measured or model)"))
    }
}

impl super::TrackerName {
    /// The name used on the command line and in scenario files.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Qc => "qc",
            Self::Pp => "pp",
            Self::Vp => "vp",
        }
    }
}

impl FromStr for super::TrackerName {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        [Self::Qc, Self::Pp, Self::Vp]
            .into_iter()
            .find(|v| v.as_str() == s)
            .ok_or_else(|| format!("`{s}` (expected qc, pp or vp)"))
    }
}
