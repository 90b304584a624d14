//! [`Dir`]: the direction of a datagram through the proxy or the simulated network.

use std::fmt;

use serde::{Deserialize, Serialize};

/// Direction of a datagram through the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Dir {
    /// Plant (client of the proxy) -> controller (upstream).
    Up,
    /// Controller (upstream) -> plant (client).
    Down,
}

impl Dir {
    /// `"up"` or `"down"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Dir::Up => "up",
            Dir::Down => "down",
        }
    }

    /// Index in `[up, down]` arrays: 0 or 1.
    pub fn index(self) -> usize {
        match self {
            Dir::Up => 0,
            Dir::Down => 1,
        }
    }
}

impl fmt::Display for Dir {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}
