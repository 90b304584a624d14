//! Recording a virtual-time run off its thread: [`Deferred`] is a [`LoopObserver`] that
//! copies what the loop shows (rows, datagrams, decisions, applied delays) into batches
//! and hands them to a thread that owns the [`Recorder`], which decodes, encodes and
//! queues them to the file's writer thread. The loop's thread then pays for a copy per
//! event instead of the encoding, and the encoding overlaps with the run. The recorder is
//! shown the same events in the same order as [`crate::observe::SimRecorder`] shows them,
//! so the file holds the same messages.

use crate::observe::cost_at;
use crate::{CostSoFar, RecordError, Recorder};
use common::controller_core::Decision;
use common::plant_core::{PlantCore, TrajectoryRow};
use common::proxy_core::DelayRecord;
use common::rtt::Dir;
use common::sim::LoopObserver;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;

/// Events per batch handed to the recording thread.
const BATCH: usize = 256;

/// Batches in flight at most: the loop waits for the recording thread beyond them (no
/// event is dropped), so the copies held stay bounded.
const IN_FLIGHT: usize = 4;

/// What the loop showed; datagram bytes are `len` bytes of the batch's bytes from `start`.
enum Event {
    Row(TrajectoryRow, CostSoFar),
    Sent {
        t: f64,
        start: usize,
        len: usize,
    },
    Delivered {
        t: f64,
        start: usize,
        len: usize,
    },
    Applied {
        t: f64,
        start: usize,
        len: usize,
        rtt: f64,
    },
    Decision(f64, Decision),
    Delay(DelayRecord),
}

#[derive(Default)]
struct Batch {
    events: Vec<Event>,
    bytes: Vec<u8>,
}

impl Batch {
    fn bytes(&mut self, b: &[u8]) -> (usize, usize) {
        let start = self.bytes.len();
        self.bytes.extend_from_slice(b);
        (start, b.len())
    }
}

/// Show `batch` to `rec`; the first error ends it.
fn replay(rec: &mut Recorder, plant_id: u32, batch: &Batch) -> Result<(), RecordError> {
    let b = |start: usize, len: usize| &batch.bytes[start..start + len];
    for e in &batch.events {
        match *e {
            Event::Row(ref row, cost) => rec.row(plant_id, row, cost)?,
            Event::Sent { t, start, len } => rec.sent(t, b(start, len), false)?,
            Event::Delivered { t, start, len } => rec.delivered(t, b(start, len))?,
            Event::Applied { t, start, len, rtt } => rec.applied(t, b(start, len), rtt)?,
            Event::Decision(t, ref d) => rec.decision(t, d)?,
            Event::Delay(ref r) => rec.delay(plant_id, r)?,
        }
    }
    Ok(())
}

/// Records a run into a [`Recorder`] on a thread of its own, and passes every row on to
/// `on_row` on the loop's thread. The first error stops the recording (not the run);
/// [`Deferred::finish`] returns it.
pub struct Deferred<F> {
    on_row: F,
    batch: Batch,
    to: Option<SyncSender<Batch>>,
    /// Batches the recording thread is done with, to be filled again (no allocation once
    /// the buffers have grown).
    spent: Receiver<Batch>,
    failed: Arc<AtomicBool>,
    thread: Option<JoinHandle<(Recorder, Option<RecordError>)>>,
}

impl<F: FnMut(&TrajectoryRow)> Deferred<F> {
    /// Start the recording thread for `rec` (plant `plant_id`'s run).
    pub fn new(rec: Recorder, plant_id: u32, on_row: F) -> Result<Self, RecordError> {
        let (to, from) = mpsc::sync_channel::<Batch>(IN_FLIGHT);
        let (spent_to, spent) = mpsc::sync_channel::<Batch>(IN_FLIGHT + 2);
        let failed = Arc::new(AtomicBool::new(false));
        let fail = failed.clone();
        let thread = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || {
                let mut rec = rec;
                let mut error = None;
                for mut batch in from {
                    if error.is_none() {
                        if let Err(e) = replay(&mut rec, plant_id, &batch) {
                            fail.store(true, Ordering::Relaxed);
                            error = Some(e);
                        }
                    }
                    batch.events.clear();
                    batch.bytes.clear();
                    let _ = spent_to.try_send(batch);
                }
                (rec, error)
            })
            .map_err(|e| RecordError::Io("recorder thread".into(), e))?;
        Ok(Self {
            on_row,
            batch: Batch::default(),
            to: Some(to),
            spent,
            failed,
            thread: Some(thread),
        })
    }

    fn push(&mut self, make: impl FnOnce(&mut Batch) -> Event) {
        if self.failed.load(Ordering::Relaxed) {
            return;
        }
        let e = make(&mut self.batch);
        self.batch.events.push(e);
        if self.batch.events.len() >= BATCH {
            self.hand_over();
        }
    }

    fn hand_over(&mut self) {
        let next = self.spent.try_recv().unwrap_or_else(|_| Batch {
            events: Vec::with_capacity(BATCH),
            bytes: Vec::new(),
        });
        let full = std::mem::replace(&mut self.batch, next);
        if let Some(to) = &self.to {
            // A send fails only when the thread has ended, which `finish` reports.
            let _ = to.send(full);
        }
    }

    /// Hand over what is left, wait for the recording thread, and give its recorder back
    /// (to [`Recorder::finish`]), or the first error it met.
    pub fn finish(mut self) -> Result<Recorder, RecordError> {
        if !self.batch.events.is_empty() {
            self.hand_over();
        }
        self.to = None;
        let (rec, error) = self
            .thread
            .take()
            .ok_or(RecordError::Closed)?
            .join()
            .map_err(|_| RecordError::WriterPanicked("recorder thread".into()))?;
        match error {
            Some(e) => Err(e),
            None => Ok(rec),
        }
    }
}

impl<F: FnMut(&TrajectoryRow)> LoopObserver for Deferred<F> {
    fn row(&mut self, plant: &PlantCore, row: &TrajectoryRow) {
        (self.on_row)(row);
        let cost = cost_at(plant, row);
        self.push(|_| Event::Row(*row, cost));
    }

    fn sent(&mut self, now: f64, dir: Dir, bytes: &[u8]) {
        // The measured pose leaves with each sensor packet; the datagram itself is
        // recorded when it arrives.
        if dir == Dir::Up {
            self.push(|b| {
                let (start, len) = b.bytes(bytes);
                Event::Sent { t: now, start, len }
            });
        }
    }

    fn delivered(&mut self, now: f64, _dir: Dir, bytes: &[u8]) {
        self.push(|b| {
            let (start, len) = b.bytes(bytes);
            Event::Delivered { t: now, start, len }
        });
    }

    fn applied(&mut self, now: f64, plant: &PlantCore, bytes: &[u8]) {
        let rtt = plant.last_rtt().unwrap_or(f64::NAN);
        self.push(|b| {
            let (start, len) = b.bytes(bytes);
            Event::Applied {
                t: now,
                start,
                len,
                rtt,
            }
        });
    }

    fn decision(&mut self, now: f64, d: &Decision) {
        self.push(|_| Event::Decision(now, *d));
    }

    fn delay(&mut self, record: &DelayRecord) {
        self.push(|_| Event::Delay(*record));
    }
}
