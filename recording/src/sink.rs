//! The I/O of a recording: an MCAP file written by the `mcap` crate's [`mcap::Writer`] on
//! a thread of its own, fed through a bounded queue. Callers hand over encoded messages and
//! never wait on the disk (only on a full queue, so no message is ever dropped).
//!
//! A recording survives its process: the writer thread takes what is queued at least every
//! [`TICK`], closes its chunk when it holds [`CHUNK`] bytes or is [`CHUNK_AGE`] old, and
//! commits each closed chunk to the file with a footer after it ([`crate::staged`]). After
//! a crash at any instant the file is a valid MCAP file holding every message handed over
//! more than `TICK + CHUNK_AGE` (0.35 s) before; `ispace recover` adds the summary and
//! index the writer had no time to write.

use crate::staged::Staged;
use crate::RecordError;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Records queued towards the writer thread at most (then the caller waits).
const QUEUE: usize = 1 << 16;

/// Records after which the writer thread is woken at once (else it wakes every [`TICK`]):
/// one wake-up per batch, not per message.
const BATCH: usize = 256;

/// The `profile` of the files: read as a rosbag2 recording.
pub const PROFILE: &str = "ros2";

/// Bytes of messages after which a chunk is closed and committed (a chunk is closed by its
/// age long before this in a process that records as it runs; a virtual-time run writes a
/// few chunks of this size).
pub const CHUNK: u64 = 1 << 17;

/// Age after which a chunk is closed and committed.
pub const CHUNK_AGE: Duration = Duration::from_millis(250);

/// Longest the writer thread leaves queued records unwritten.
pub const TICK: Duration = Duration::from_millis(100);

enum Op {
    Schema {
        id: u16,
        name: String,
        data: String,
    },
    Channel {
        id: u16,
        schema: u16,
        topic: String,
        metadata: BTreeMap<String, String>,
    },
    /// A message whose bytes are `len` bytes of the batch's [`Queue::bytes`] from `start`.
    Message {
        channel: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        start: usize,
        len: usize,
    },
    Metadata {
        name: String,
        map: BTreeMap<String, String>,
    },
    Attachment {
        name: String,
        media_type: String,
        log_time: u64,
        data: Vec<u8>,
    },
}

/// What a finished file holds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Written {
    pub messages: u64,
    pub bytes: u64,
}

/// The queue between the callers and the writer thread.
#[derive(Default)]
struct Queue {
    ops: Vec<Op>,
    /// The bytes of the queued messages, one after the other (one buffer per batch, not
    /// one allocation per message).
    bytes: Vec<u8>,
    /// No more records will come.
    closed: bool,
    /// The writer thread has ended (finished or failed): nothing more is taken.
    gone: bool,
}

#[derive(Default)]
struct Shared {
    queue: Mutex<Queue>,
    /// Signalled when a batch is queued or the queue is closed.
    more: Condvar,
    /// Signalled when the writer thread takes what is queued, or ends.
    room: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Queue> {
        self.queue.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// What is queued, once a batch is there, the queue is closed, or `TICK` has passed,
    /// swapped into `ops` and `bytes` (emptied first: the two pairs of buffers take turns,
    /// so neither is allocated again once grown); whether the queue is closed.
    fn take(&self, ops: &mut Vec<Op>, bytes: &mut Vec<u8>) -> bool {
        let mut q = self.lock();
        if q.ops.len() < BATCH && !q.closed {
            q = self
                .more
                .wait_timeout(q, TICK)
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
        ops.clear();
        bytes.clear();
        std::mem::swap(&mut q.ops, ops);
        std::mem::swap(&mut q.bytes, bytes);
        let closed = q.closed;
        drop(q);
        self.room.notify_all();
        closed
    }
}

/// Marks the writer thread gone when it ends, however it ends.
struct Gone(Arc<Shared>);

impl Drop for Gone {
    fn drop(&mut self) {
        self.0.lock().gone = true;
        self.0.room.notify_all();
    }
}

/// Create (truncate) `path`, never through a symbolic link planted where the recording
/// goes (`O_NOFOLLOW`).
fn open_new(path: &Path) -> std::io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt;
    std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .custom_flags(libc::O_NOFOLLOW)
        .open(path)
}

/// Whether a file's writer computes the CRCs of its chunks and data section.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Crcs {
    /// Computed: a chunk damaged by the disk or a copy is found, also in a file that
    /// `ispace recover` completed. For a process that records as it runs.
    #[default]
    Computed,
    /// Skipped (0, "not computed", in the file): for a file made again from its scenario
    /// in milliseconds, a virtual-time run's. The `mcap` crate computes a chunk's CRC write
    /// by write, and the data section's only from the chunks' (it cannot keep one without
    /// the other): a quarter of its writer thread's instructions (docs/PERFORMANCE.md, "One
    /// `ispace sim` process").
    Skipped,
}

/// How the files are written.
fn write_options(crcs: Crcs) -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .calculate_chunk_crcs(crcs == Crcs::Computed)
        .calculate_data_section_crc(crcs == Crcs::Computed)
        .profile(PROFILE)
        .library(concat!("ispace recording ", env!("CARGO_PKG_VERSION")))
        .compression(None)
        // Chunks are closed here, by size and by age, not by the writer.
        .chunk_size(None)
        // Each chunk is built in memory and handed over in one write, not record by
        // record (the file's bytes are staged in memory anyway).
        .disable_seeking(true)
}

/// The writer thread: the MCAP writer over the staged file, and its open chunk.
struct WriterLoop {
    w: mcap::Writer<Staged>,
    staged: Staged,
    /// The file's name, for errors.
    shown: String,
    /// Messages written.
    n: u64,
    /// The open chunk: when its first record came, and its bytes.
    open: Option<Instant>,
    bytes: u64,
    /// Records outside any chunk (metadata, attachments) not yet committed.
    loose: bool,
}

impl WriterLoop {
    /// Write what is queued until the queue is closed, then finish the file.
    fn run(mut self, gone: Gone) -> Result<Written, RecordError> {
        let (mut ops, mut data) = (Vec::with_capacity(BATCH), Vec::new());
        loop {
            let closed = gone.0.take(&mut ops, &mut data);
            for op in ops.drain(..) {
                self.write(op, &data)?;
                if self.bytes >= CHUNK {
                    self.commit_chunk()?;
                }
            }
            if closed {
                break;
            }
            if self.loose || self.open.is_some_and(|t| t.elapsed() >= CHUNK_AGE) {
                self.commit_chunk()?;
            }
        }
        self.finish()
    }

    /// Write one record (`data`: the bytes of the batch it came in).
    fn write(&mut self, op: Op, data: &[u8]) -> Result<(), RecordError> {
        let w = &mut self.w;
        match op {
            Op::Schema { id, name, data } => {
                self.open.get_or_insert_with(Instant::now);
                w.add_schema_with_id(id, &name, "ros2msg", data.as_bytes())?;
            }
            Op::Channel {
                id,
                schema,
                topic,
                metadata,
            } => {
                self.open.get_or_insert_with(Instant::now);
                w.add_channel_with_id(id, schema, &topic, "cdr", &metadata)?;
            }
            Op::Message {
                channel,
                sequence,
                log_time,
                publish_time,
                start,
                len,
            } => {
                self.open.get_or_insert_with(Instant::now);
                let data = &data[start..start + len];
                let header = mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence,
                    log_time,
                    publish_time,
                };
                w.write_to_known_channel(&header, data)?;
                self.n += 1;
                self.bytes += len as u64;
            }
            Op::Metadata { name, map } => {
                self.loose = true;
                w.write_metadata(&mcap::records::Metadata {
                    name,
                    metadata: map,
                })?;
            }
            Op::Attachment {
                name,
                media_type,
                log_time,
                data,
            } => {
                self.loose = true;
                w.attach(&mcap::Attachment {
                    log_time,
                    create_time: log_time,
                    name,
                    media_type,
                    data: data.into(),
                })?;
            }
        }
        Ok(())
    }

    /// Close the open chunk and commit it to the file.
    fn commit_chunk(&mut self) -> Result<(), RecordError> {
        self.w.flush()?;
        let shown = &self.shown;
        self.staged
            .lock()
            .commit(true)
            .map_err(|e| RecordError::Io(shown.clone(), e))?;
        (self.open, self.bytes, self.loose) = (None, 0, false);
        Ok(())
    }

    /// Write the summary and commit the rest of the file.
    fn finish(&mut self) -> Result<Written, RecordError> {
        self.w.finish()?;
        let mut stage = self.staged.lock();
        let shown = &self.shown;
        stage
            .commit(false)
            .map_err(|e| RecordError::Io(shown.clone(), e))?;
        Ok(Written {
            messages: self.n,
            bytes: stage.committed(),
        })
    }
}

/// An MCAP file being written on its own thread.
pub struct McapSink {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<Result<Written, RecordError>>>,
    path: PathBuf,
}

impl McapSink {
    /// Create (truncate) `path` and start its writer thread, its CRCs computed.
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        Self::create_with(path, Crcs::Computed)
    }

    /// [`McapSink::create`], its CRCs as `crcs` says.
    pub fn create_with(path: &Path, crcs: Crcs) -> Result<Self, RecordError> {
        let shown = path.display().to_string();
        let file = open_new(path).map_err(|e| RecordError::Io(shown.clone(), e))?;
        let staged = Staged::new(file);
        let w = write_options(crcs).create(staged.clone())?;
        staged
            .lock()
            .commit(true)
            .map_err(|e| RecordError::Io(shown.clone(), e))?;
        let shared = Arc::new(Shared::default());
        let gone = Gone(shared.clone());
        let writer = WriterLoop {
            w,
            staged,
            shown,
            n: 0,
            open: None,
            bytes: 0,
            loose: false,
        };
        let thread = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || writer.run(gone))
            .map_err(|e| RecordError::Io("mcap writer thread".into(), e))?;
        Ok(Self {
            shared,
            thread: Some(thread),
            path: path.to_path_buf(),
        })
    }

    fn send(&mut self, op: Op) -> Result<(), RecordError> {
        self.send_with(&[], |_| op)
    }

    /// Queue the op `make` gives for where `data` is put in the batch's bytes.
    fn send_with(
        &mut self,
        data: &[u8],
        make: impl FnOnce(usize) -> Op,
    ) -> Result<(), RecordError> {
        let mut q = self.shared.lock();
        while q.ops.len() >= QUEUE && !q.gone {
            q = self.shared.room.wait(q).unwrap_or_else(|p| p.into_inner());
        }
        if q.gone || q.closed {
            return Err(RecordError::Closed);
        }
        let start = q.bytes.len();
        q.bytes.extend_from_slice(data);
        let op = make(start);
        q.ops.push(op);
        if q.ops.len() == BATCH {
            self.shared.more.notify_one();
        }
        Ok(())
    }

    /// Wake the writer thread for what is queued (it wakes every [`TICK`] anyway).
    pub fn flush(&mut self) -> Result<(), RecordError> {
        if self.shared.lock().gone {
            return Err(RecordError::Closed);
        }
        self.shared.more.notify_one();
        Ok(())
    }

    pub fn schema(&mut self, id: u16, name: &str, data: String) -> Result<(), RecordError> {
        self.send(Op::Schema {
            id,
            name: name.into(),
            data,
        })
    }

    pub fn channel(
        &mut self,
        id: u16,
        schema: u16,
        topic: String,
        metadata: BTreeMap<String, String>,
    ) -> Result<(), RecordError> {
        self.send(Op::Channel {
            id,
            schema,
            topic,
            metadata,
        })
    }

    pub fn message(
        &mut self,
        channel: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        self.send_with(data, |start| Op::Message {
            channel,
            sequence,
            log_time,
            publish_time,
            start,
            len: data.len(),
        })
    }

    pub fn metadata(
        &mut self,
        name: &str,
        map: BTreeMap<String, String>,
    ) -> Result<(), RecordError> {
        self.send(Op::Metadata {
            name: name.into(),
            map,
        })
    }

    pub fn attachment(
        &mut self,
        name: &str,
        media_type: &str,
        log_time: u64,
        data: Vec<u8>,
    ) -> Result<(), RecordError> {
        self.send(Op::Attachment {
            name: name.into(),
            media_type: media_type.into(),
            log_time,
            data,
        })
    }

    /// Close the queue, let the thread write the summary and footer, and wait for it.
    pub fn finish(mut self) -> Result<Written, RecordError> {
        self.close()
    }

    fn close(&mut self) -> Result<Written, RecordError> {
        self.shared.lock().closed = true;
        self.shared.more.notify_one();
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| RecordError::WriterPanicked(self.path.display().to_string()))?,
            None => Err(RecordError::Closed),
        }
    }
}

impl Drop for McapSink {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.close();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The file while the writer still runs, read by the `mcap` crate's readers.
    /// A read that overlaps the writer's positioned write can see it torn (a crashed
    /// writer writes nothing more, so a reader after a crash never does): such a read is
    /// taken again, at most 1,000 times.
    fn messages_on_disk(path: &Path) -> Vec<u32> {
        let read = || -> Result<Vec<u32>, mcap::McapError> {
            let bytes = std::fs::read(path).unwrap();
            mcap::MessageStream::new(&bytes)?
                .map(|m| m.map(|m| m.sequence))
                .collect()
        };
        let mut last = None;
        for _ in 0..1000 {
            match read() {
                Ok(v) => return v,
                Err(e) => last = Some(e),
            }
            std::thread::yield_now();
        }
        panic!("never a valid file: {last:?}");
    }

    #[test]
    fn an_open_recording_is_a_valid_file_holding_every_committed_message_in_order() {
        let dir = std::env::temp_dir().join(format!("sink-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("open.mcap");
        let mut sink = McapSink::create(&path).unwrap();
        // The writer thread writes the header and a footer first: from then on the file
        // is valid.
        let deadline = Instant::now() + Duration::from_secs(10);
        while std::fs::metadata(&path).map_or(0, |m| m.len()) == 0 && Instant::now() < deadline {
            std::thread::yield_now();
        }
        assert!(messages_on_disk(&path).is_empty(), "a new file is valid");
        sink.schema(1, "std_msgs/String", "string data".into())
            .unwrap();
        sink.channel(1, 1, "/a".into(), BTreeMap::new()).unwrap();
        // More than a chunk's worth: at least one chunk is closed by size.
        let n = (CHUNK / 1000 + 10) as u32;
        for i in 0..n {
            sink.message(1, i, i as u64, i as u64, &[0u8; 1000])
                .unwrap();
        }
        let by_size = (CHUNK / 1000) as usize;
        let deadline = Instant::now() + Duration::from_secs(10);
        let mut seen = messages_on_disk(&path);
        while seen.len() < by_size && Instant::now() < deadline {
            std::thread::yield_now();
            seen = messages_on_disk(&path);
        }
        assert!(seen.len() >= by_size, "{} on disk", seen.len());
        assert_eq!(seen, (0..seen.len() as u32).collect::<Vec<_>>());
        // The rest is committed by age, with no more records coming.
        while seen.len() < n as usize && Instant::now() < deadline {
            std::thread::yield_now();
            seen = messages_on_disk(&path);
        }
        assert_eq!(
            seen.len(),
            n as usize,
            "the last chunk is closed by its age"
        );
        let w = sink.finish().unwrap();
        assert_eq!(w.messages, n as u64);
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(w.bytes, bytes.len() as u64);
        let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
        assert_eq!(summary.stats.unwrap().message_count, n as u64);
        assert!(summary.chunk_indexes.len() >= 2);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
