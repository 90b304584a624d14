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
