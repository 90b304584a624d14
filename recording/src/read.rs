//! Reading a recording back (the `mcap` crate's reader): its messages in file order, its
//! summary's per-topic counts, its metadata. For tests, [`crate::merge`] and tools.

use crate::topics::Kind;
use crate::RecordError;
use std::collections::BTreeMap;
use std::path::Path;

/// One message of a recording.
#[derive(Debug, Clone)]
pub struct Message {
    pub topic: String,
    /// The channel's kind and plant id, for a topic of [`crate::topics`].
    pub kind: Option<(Kind, u32)>,
    pub schema: String,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
}

/// A whole recording in memory.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// In file order.
    pub messages: Vec<Message>,
    /// Messages per topic, from the file's summary section (its statistics record).
    pub summary_counts: BTreeMap<String, u64>,
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attachments by name.
    pub attachments: BTreeMap<String, Vec<u8>>,
    /// The metadata of each channel that has some, by topic.
    pub channel_metadata: BTreeMap<String, BTreeMap<String, String>>,
    pub profile: String,
}

impl Recording {
    /// Messages on topic `topic`.
    pub fn on<'a>(&'a self, topic: &'a str) -> impl Iterator<Item = &'a Message> + 'a {
        self.messages.iter().filter(move |m| m.topic == topic)
    }
}

/// Read the recording at `path`.
pub fn read(path: &Path) -> Result<Recording, RecordError> {
    let bytes = std::fs::read(path).map_err(|e| RecordError::Io(path.display().to_string(), e))?;
    read_bytes(&bytes)
}

/// Read a recording from its bytes.
pub fn read_bytes(bytes: &[u8]) -> Result<Recording, RecordError> {
    let mut rec = Recording::default();
    for m in mcap::MessageStream::new(bytes)? {
        let m = m?;
        if !m.channel.metadata.is_empty() && !rec.channel_metadata.contains_key(&m.channel.topic) {
            rec.channel_metadata
                .insert(m.channel.topic.clone(), m.channel.metadata.clone());
        }
        rec.messages.push(Message {
            topic: m.channel.topic.clone(),
            kind: Kind::parse(&m.channel.topic),
            schema: m
                .channel
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default(),
            log_time: m.log_time,
            publish_time: m.publish_time,
            data: m.data.into_owned(),
        });
    }
    if let Some(summary) = mcap::Summary::read(bytes)? {
        if let Some(stats) = &summary.stats {
            for (id, n) in &stats.channel_message_counts {
                if let Some(c) = summary.channels.get(id) {
                    *rec.summary_counts.entry(c.topic.clone()).or_insert(0) += n;
                }
            }
        }
    }
    for r in mcap::read::LinearReader::new(bytes)? {
        match r? {
            mcap::records::Record::Header(h) => rec.profile = h.profile,
            mcap::records::Record::Metadata(m) => {
                rec.metadata.insert(m.name, m.metadata);
            }
            mcap::records::Record::Attachment { header, data, .. } => {
                rec.attachments.insert(header.name, data.into_owned());
            }
            _ => {}
        }
    }
    Ok(rec)
}
