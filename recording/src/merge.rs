//! One run's file from the files of its processes (`ispace run`: the plant's and the
//! controller's): every message in log-time order, and each datagram's two ends (the
//! sender's and the receiver's [`Kind::PacketEvents`], on one host's `CLOCK_REALTIME`)
//! joined into one [`Kind::Packets`] message, publish time = send, log time = arrival.

use crate::msgs::PacketEvent;
use crate::read::{read, Message};
use crate::topics::Kind;
use crate::{cdr, RecordError, RecordSummary, Recorder, TimeBase};
use common::proxy_core::DelayRecord;
use std::collections::HashMap;
use std::path::Path;

/// What a merge wrote.
#[derive(Debug, Clone, Default)]
pub struct Merged {
    pub summary: RecordSummary,
    /// Datagrams with both ends recorded (one [`Kind::Packets`] message each).
    pub joined: u64,
    /// Datagrams sent and never received (lost), or received from outside the files.
    pub sent_only: u64,
    pub received_only: u64,
    /// The network's applied delays written.
    pub delays: u64,
}

/// Merge `inputs` into `out`, with the network's applied `delays` (its own clock: the
/// proxy's `--record` lines, [`DelayRecord::t`] on the proxy's clock) when there are any.
///
/// The proxy's clock is put on the files' time line by the uplink: each uplink datagram
/// reaches the proxy a loopback hop after the plant sent it, in the order sent, so the
/// median over the first datagrams of (plant's send - proxy's arrival) is the offset.
/// Delays are put on the plant's channel when the files hold one plant (the proxy's flows
/// carry no plant id), and left out otherwise.
pub fn merge_with_delays(
    inputs: &[&Path],
    out: &Path,
    delays: &[DelayRecord],
) -> Result<Merged, RecordError> {
    merge_impl(inputs, out, delays)
}

/// Merge `inputs` into `out`.
pub fn merge(inputs: &[&Path], out: &Path) -> Result<Merged, RecordError> {
    merge_impl(inputs, out, &[])
}

/// Offset (ns) from the network's clock (s) to the files' time line, from the first
/// uplink sends and the first uplink delay records, in order.
fn delay_clock_offset(up_sends: &[u64], delays: &[DelayRecord]) -> Option<i128> {
    let up = delays.iter().filter(|d| d.dir == common::rtt::Dir::Up);
    let mut diffs: Vec<i128> = up_sends
        .iter()
        .zip(up)
        .take(20)
        .map(|(&s, d)| s as i128 - (d.t * 1e9).round() as i128)
        .collect();
    diffs.sort_unstable();
    diffs.get(diffs.len() / 2).copied()
}

/// A message of the merged file: log time, publish time, kind, plant id, bytes.
type OutMsg = (u64, u64, Kind, u32, Vec<u8>);

/// Datagram ends keyed by direction, plant and header sequence number.
type PacketKey = (u8, u32, u64);

fn merge_impl(inputs: &[&Path], out: &Path, delays: &[DelayRecord]) -> Result<Merged, RecordError> {
    let (messages, scenario) = read_all(inputs)?;
    let (sent, received) = packet_ends(&messages)?;
    let mut merged = Merged::default();
    let mut out_msgs: Vec<OutMsg> = messages
        .into_iter()
        .filter_map(|m| {
            let (kind, id) = m.kind?;
            Some((m.log_time, m.publish_time, kind, id, m.data))
        })
        .collect();
    join_packets(&sent, received, &mut out_msgs, &mut merged)?;
    add_delays(&sent, delays, &mut out_msgs, &mut merged)?;
    // Log-time order; the sort is stable, so equal times keep file order.
    out_msgs.sort_by_key(|m| m.0);
    let mut rec = Recorder::create(out, TimeBase::VIRTUAL, None)?;
    if let Some(s) = scenario {
        rec.scenario(&s)?;
    }
    for (log, publish, kind, id, data) in out_msgs {
        rec.raw(kind, id, log, publish, &data)?;
    }
    merged.summary = rec.finish()?;
    Ok(merged)
}

/// The messages of `inputs`, file after file, and the first file's scenario.
fn read_all(inputs: &[&Path]) -> Result<(Vec<Message>, Option<String>), RecordError> {
    let mut messages: Vec<Message> = Vec::new();
    let mut scenario = None;
    for p in inputs {
        let r = read(p)?;
        if scenario.is_none() {
            scenario = r
                .metadata
                .get("scenario")
                .and_then(|m| m.get("toml"))
                .cloned();
        }
        messages.extend(r.messages);
    }
    Ok((messages, scenario))
}

/// Both ends of each datagram: the send instants by key, and the receptions in file order.
fn packet_ends(
    messages: &[Message],
) -> Result<(HashMap<PacketKey, u64>, Vec<PacketEvent>), RecordError> {
    let mut sent: HashMap<PacketKey, u64> = HashMap::new();
    let mut received: Vec<PacketEvent> = Vec::new();
    for m in messages {
        if matches!(m.kind, Some((Kind::PacketEvents, _))) {
            let e: PacketEvent = cdr::decode(&m.data)?;
            if e.event == 0 {
                sent.insert((e.direction, e.plant_id, e.seq), e.stamp_ns);
            } else {
                received.push(e);
            }
        }
    }
    Ok((sent, received))
}

/// One [`Kind::Packets`] message per datagram received whose send is known; the counts of
/// the datagrams with one end only.
fn join_packets(
    sent: &HashMap<PacketKey, u64>,
    received: Vec<PacketEvent>,
    out_msgs: &mut Vec<OutMsg>,
    merged: &mut Merged,
) -> Result<(), RecordError> {
    let mut answered = std::collections::HashSet::new();
    for e in received {
        let key = (e.direction, e.plant_id, e.seq);
        match sent.get(&key) {
            Some(&send_ns) => {
                answered.insert(key);
                let msg = crate::recorder::packet_msg(&e, send_ns, e.stamp_ns);
                out_msgs.push((
                    e.stamp_ns,
                    send_ns,
                    Kind::Packets,
                    e.plant_id,
                    cdr::encode(&msg)?,
                ));
                merged.joined += 1;
            }
            None => merged.received_only += 1,
        }
    }
    merged.sent_only = sent.keys().filter(|k| !answered.contains(*k)).count() as u64;
    Ok(())
}

/// The network's applied delays on the files' time line, on the channel of the files' one
/// plant (none when the offset is unknown or there are several plants).
fn add_delays(
    sent: &HashMap<PacketKey, u64>,
    delays: &[DelayRecord],
    out_msgs: &mut Vec<OutMsg>,
    merged: &mut Merged,
) -> Result<(), RecordError> {
    let plants: std::collections::BTreeSet<u32> = sent.keys().map(|k| k.1).collect();
    let mut up_sends: Vec<u64> = sent
        .iter()
        .filter(|(k, _)| k.0 == 0)
        .map(|(_, &ns)| ns)
        .collect();
    up_sends.sort_unstable();
    let one_plant = (plants.len() == 1)
        .then(|| plants.iter().next().copied())
        .flatten();
    if let (Some(offset), Some(plant)) = (delay_clock_offset(&up_sends, delays), one_plant) {
        for d in delays {
            let ns = ((d.t * 1e9).round() as i128 + offset).max(0) as u64;
            let msg = crate::msgs::AppliedDelay {
                direction: match d.dir {
                    common::rtt::Dir::Up => 0,
                    common::rtt::Dir::Down => 1,
                },
                flow: d.flow,
                delay: d.delay,
                rtt: d.rtt,
            };
            out_msgs.push((ns, ns, Kind::AppliedDelay, plant, cdr::encode(&msg)?));
            merged.delays += 1;
        }
    }
    Ok(())
}
