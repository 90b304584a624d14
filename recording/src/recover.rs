//! `ispace recover FILE`: a recording cut short (its process killed, the disk full, a file
//! copied while written) rewritten whole, with its summary and index. Every complete record
//! is kept, and so is every complete message of a chunk whose writer never closed it; what
//! follows the last complete record is dropped and counted.

use crate::RecordError;
use mcap::records::{op, Record};
use std::borrow::Cow;
use std::collections::BTreeSet;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// What a recovery kept and dropped.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recovered {
    pub messages: u64,
    /// Messages taken from a chunk that was never closed.
    pub from_open_chunk: u64,
    /// Bytes after the last complete record (0 for a complete file).
    pub dropped_bytes: u64,
    /// The file had its own summary already (it was complete).
    pub was_complete: bool,
}

/// Why a file cannot be recovered.
#[derive(Debug, thiserror::Error)]
pub enum RecoverError {
    #[error("{0}: not an MCAP file (no magic at its start)")]
    NotMcap(String),
    #[error("{0}: compressed chunks cannot be recovered (this build reads none)")]
    Compressed(String),
    #[error(transparent)]
    Record(#[from] RecordError),
}

/// One record's opcode and body at `pos`, or `None` when the bytes end before it does.
fn frame(bytes: &[u8], pos: usize) -> Option<(u8, u64, &[u8])> {
    let head = bytes.get(pos..pos + 9)?;
    let len = u64::from_le_bytes(head[1..9].try_into().ok()?);
    let end = (pos + 9).checked_add(usize::try_from(len).ok()?)?;
    Some((head[0], len, bytes.get(pos + 9..end)?))
}

/// The records of an uncompressed chunk's data as far as they are complete, and the bytes
/// they take.
fn chunk_records(data: &[u8]) -> (Vec<Record<'_>>, usize) {
    let mut out = Vec::new();
    let mut pos = 0;
    while let Some((opcode, len, body)) = frame(data, pos) {
        match mcap::read::parse_record(opcode, body) {
            Ok(r) => out.push(r),
            Err(_) => break,
        }
        pos += 9 + len as usize;
    }
    (out, pos)
}

/// The records inside a chunk whose length is a placeholder or runs past the file's end:
/// its header read by hand (message times, sizes, CRC, compression name, compressed size),
/// then its records as far as they go.
/// Also the bytes of `rest` they end at.
fn open_chunk<'a>(shown: &str, rest: &'a [u8]) -> Result<(Vec<Record<'a>>, usize), RecoverError> {
    let Some(name_len) = rest.get(28..32).and_then(|b| <[u8; 4]>::try_from(b).ok()) else {
        return Ok((Vec::new(), 0));
    };
    let name_len = u32::from_le_bytes(name_len) as usize;
    let Some(name) = rest.get(32..32 + name_len) else {
        return Ok((Vec::new(), 0));
    };
    if !name.is_empty() {
        return Err(RecoverError::Compressed(shown.into()));
    }
    let start = 32 + name_len + 8;
    let (records, used) = chunk_records(rest.get(start..).unwrap_or(&[]));
    let used = if records.is_empty() { 0 } else { start + used };
    Ok((records, used))
}

/// Rewrite the recording at `path` with its summary and index (through a file beside it,
/// renamed over it when complete).
pub fn recover(path: &Path) -> Result<Recovered, RecoverError> {
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| RecordError::Io(shown.clone(), e))?;
    if !bytes.starts_with(MAGIC) {
        return Err(RecoverError::NotMcap(shown));
    }
    let mut kept: Vec<Record<'_>> = Vec::new();
    let mut rec = Recovered::default();
    let mut pos = MAGIC.len();
    let mut ended = false;
    while let Some((opcode, len, body)) = frame(&bytes, pos) {
        if opcode == op::FOOTER || opcode == op::DATA_END {
            rec.was_complete = opcode == op::DATA_END;
            ended = true;
            break;
        }
        let Ok(r) = mcap::read::parse_record(opcode, body) else {
            break;
        };
        pos += 9 + len as usize;
        match r {
            Record::Chunk { header, data } => {
                if !header.compression.is_empty() {
                    return Err(RecoverError::Compressed(shown));
                }
                let data: &[u8] = match data {
                    Cow::Borrowed(d) => d,
                    Cow::Owned(_) => unreachable!("an uncompressed chunk borrows the file"),
                };
                kept.extend(chunk_records(data).0);
            }
            r => kept.push(r),
        }
    }
    if !ended {
        // The record at `pos` is cut short; a chunk's complete messages are kept.
        if bytes.get(pos) == Some(&op::CHUNK) {
            let (inner, used) = open_chunk(&shown, bytes.get(pos + 9..).unwrap_or(&[]))?;
            rec.from_open_chunk = inner
                .iter()
                .filter(|r| matches!(r, Record::Message { .. }))
                .count() as u64;
            kept.extend(inner);
            if used > 0 {
                pos += 9 + used;
            }
        }
        rec.dropped_bytes = (bytes.len() - pos) as u64;
    }
    let tmp = PathBuf::from(format!("{shown}.recovering"));
    let out = File::create(&tmp).map_err(|e| RecordError::Io(tmp.display().to_string(), e))?;
    rec.messages = write(&kept, BufWriter::new(out)).map_err(RecordError::from)?;
    std::fs::rename(&tmp, path).map_err(|e| RecordError::Io(shown, e))?;
    Ok(rec)
}

/// Write `records` as a complete file; the number of messages written.
fn write(records: &[Record<'_>], out: BufWriter<File>) -> Result<u64, mcap::McapError> {
    let mut opts = mcap::WriteOptions::new().compression(None);
    if let Some(Record::Header(h)) = records.first() {
        opts = opts.profile(h.profile.clone()).library(h.library.clone());
    }
    let mut w = opts.create(out)?;
    let mut schemas = BTreeSet::new();
    let mut channels = BTreeSet::new();
    let mut n = 0;
    for r in records {
        match r {
            Record::Schema { header, data } if schemas.insert(header.id) => {
                w.add_schema_with_id(header.id, &header.name, &header.encoding, data)?;
            }
            Record::Channel(c) if channels.insert(c.id) => {
                w.add_channel_with_id(
                    c.id,
                    c.schema_id,
                    &c.topic,
                    &c.message_encoding,
                    &c.metadata,
                )?;
            }
            Record::Message { header, data } if channels.contains(&header.channel_id) => {
                w.write_to_known_channel(header, data)?;
                n += 1;
            }
            Record::Metadata(m) => w.write_metadata(m)?,
            Record::Attachment { header, data, .. } => w.attach(&mcap::Attachment {
                log_time: header.log_time,
                create_time: header.create_time,
                name: header.name.clone(),
                media_type: header.media_type.clone(),
                data: Cow::Borrowed(data),
            })?,
            _ => {}
        }
    }
    w.finish()?;
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sink::McapSink;

    #[test]
    fn a_file_cut_anywhere_is_rewritten_whole_with_every_complete_message() {
        let dir = std::env::temp_dir().join(format!("recover-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("whole.mcap");
        let mut sink = McapSink::create(&path).unwrap();
        sink.schema(1, "std_msgs/String", "string data".into())
            .unwrap();
        sink.channel(1, 1, "/a".into(), Default::default()).unwrap();
        let n = 2000u32;
        for i in 0..n {
            sink.message(1, i, i as u64, i as u64, &[i as u8; 300])
                .unwrap();
        }
        sink.finish().unwrap();
        let whole = std::fs::read(&path).unwrap();
        let cut_path = dir.join("cut.mcap");
        for cut in [
            whole.len() / 3,
            whole.len() / 2,
            whole.len() - 50,
            whole.len(),
        ] {
            std::fs::write(&cut_path, &whole[..cut]).unwrap();
            let r = recover(&cut_path).unwrap();
            let back = crate::read::read(&cut_path).unwrap();
            let k = back.messages.len();
            assert_eq!(r.messages, k as u64);
            assert!(k > 0, "cut at {cut}: nothing kept");
            for (i, m) in back.messages.iter().enumerate() {
                assert_eq!(m.log_time, i as u64, "cut at {cut}: in order, none missing");
                assert_eq!(m.data, vec![i as u8; 300]);
            }
            assert_eq!(back.summary_counts.get("/a"), Some(&(k as u64)), "indexed");
            // A cut loses at most the message it went through (a record is 9 + 22 + 300
            // bytes), or the summary of a complete data section.
            if cut == whole.len() {
                assert!(r.was_complete && k == n as usize, "{r:?}");
            } else if k < n as usize {
                assert!(r.dropped_bytes < 331, "cut at {cut}: {r:?}");
            }
        }
        std::fs::write(&cut_path, b"not a recording").unwrap();
        assert!(matches!(recover(&cut_path), Err(RecoverError::NotMcap(_))));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
