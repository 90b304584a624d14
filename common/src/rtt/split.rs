//! [`SplitPolicy`]: how one RTT is shared between the uplink (plant -> controller, `up`)
//! and the downlink (controller -> plant, `down`). Default `uplink`: the whole RTT on the
//! uplink, as in iSpace where camera acquisition and image processing (part of `tau_RC`)
//! dominate (`docs/PROTOCOL.md`, "The loop").

use std::fmt;

use super::RttError;

/// Share of each RTT given to the uplink.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum SplitPolicy {
    /// Everything on the uplink (default).
    #[default]
    Uplink,
    /// Everything on the downlink.
    Downlink,
    /// This fraction in [0, 1] on the uplink, the rest on the downlink.
    Fraction(f64),
}

impl SplitPolicy {
    /// Parse `uplink`, `downlink` or `fraction:F` with `F` in [0, 1].
    pub fn parse(s: &str) -> Result<Self, RttError> {
        let err = |msg: &str| RttError::Spec {
            what: "split policy",
            input: s.to_string(),
            msg: msg.to_string(),
        };
        match s.trim() {
            "uplink" => Ok(Self::Uplink),
            "downlink" => Ok(Self::Downlink),
            t => {
                let Some(f) = t.strip_prefix("fraction:") else {
                    return Err(err("expected uplink, downlink or fraction:F"));
                };
                let f: f64 = f
                    .trim()
                    .parse()
                    .map_err(|_| err("F must be a number in [0, 1]"))?;
                if !(0.0..=1.0).contains(&f) {
                    return Err(err("F must be a number in [0, 1]"));
                }
                Ok(Self::Fraction(f))
            }
        }
    }

    /// Fraction of the RTT on the uplink.
    pub fn uplink_fraction(&self) -> f64 {
        match *self {
            Self::Uplink => 1.0,
            Self::Downlink => 0.0,
            Self::Fraction(f) => f,
        }
    }

    /// `(up, down)` shares of `rtt`; they are >= 0 and sum to `rtt` exactly.
    pub fn split(&self, rtt: f64) -> (f64, f64) {
        match *self {
            Self::Uplink => (rtt, 0.0),
            Self::Downlink => (0.0, rtt),
            Self::Fraction(f) => {
                let up = (rtt * f).clamp(0.0, rtt);
                (up, rtt - up)
            }
        }
    }
}

impl fmt::Display for SplitPolicy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Uplink => write!(f, "uplink"),
            Self::Downlink => write!(f, "downlink"),
            Self::Fraction(x) => write!(f, "fraction:{x}"),
        }
    }
}

impl std::str::FromStr for SplitPolicy {
    type Err = RttError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits() {
        assert_eq!(SplitPolicy::parse("uplink").unwrap().split(0.3), (0.3, 0.0));
        assert_eq!(
            SplitPolicy::parse("downlink").unwrap().split(0.3),
            (0.0, 0.3)
        );
        let (u, d) = SplitPolicy::parse("fraction:0.25").unwrap().split(0.4);
        assert!((u - 0.1).abs() < 1e-15);
        assert_eq!(u + d, 0.4);
        assert_eq!(SplitPolicy::default(), SplitPolicy::Uplink);
        assert_eq!(SplitPolicy::Fraction(0.5).to_string(), "fraction:0.5");
    }

    #[test]
    fn rejects_bad() {
        const KIND: &str = "expected uplink, downlink or fraction:F";
        const F: &str = "F must be a number in [0, 1]";
        for (s, why) in [
            ("", KIND),
            ("up", KIND),
            ("fraction:", F),
            ("fraction:1.5", F),
            ("fraction:-0.1", F),
            ("fraction:nan", F),
            ("fraction:x", F),
        ] {
            let e = SplitPolicy::parse(s).unwrap_err().to_string();
            assert_eq!(e, format!("invalid split policy '{s}': {why}"));
        }
    }
}
