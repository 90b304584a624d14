//! Recordings of runs as MCAP files (the `mcap` crate's writer), in the ROS 2 message
//! encoding: `ros2msg` schemas ([`schema`]) and CDR ([`cdr`]), standard message types where
//! they exist and `ispace_msgs` of our own for the rest ([`msgs`]), on the channels of
//! [`topics`]. docs/RECORDING.md lists them with their units.
//!
//! The cores stay without I/O: they emit what they already emit (trajectory rows, datagrams,
//! the controller's [`common::controller_core::Decision`], the network's
//! [`common::proxy_core::DelayRecord`]); the edge hands those to a [`Recorder`], which
//! encodes them and queues them to the file's writer thread ([`sink`]). [`observe`] records
//! a virtual-time run ([`deferred`]: on a thread of its own); [`merge`] joins the files of the processes of one `ispace run`;
//! [`read`] reads a file back.

pub mod cdr;
pub mod deferred;
pub mod live;
pub mod live_args;
pub mod live_gate;
pub mod merge;
pub mod msgs;
pub mod observe;
pub mod read;
pub mod recorder;
pub mod recover;
pub mod schema;
pub mod sink;
mod staged;
pub mod topics;

pub use recorder::{CostSoFar, Layout, RecordSummary, Recorder, TimeBase};
pub use sink::Crcs;
pub use topics::Kind;

/// Why a recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{0}: {1}")]
    Io(String, std::io::Error),
    #[error("mcap: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error("cdr: {0}")]
    Encode(String),
    #[error("more than 65535 channels in one recording")]
    TooManyChannels,
    #[error("the recording is closed")]
    Closed,
    #[error("live view on {0}: {1}")]
    Live(std::net::SocketAddr, String),
    #[error("the writer thread of {0} panicked")]
    WriterPanicked(String),
}
