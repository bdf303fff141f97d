//! An MCAP file of the set's topics: JSON messages with JSON Schemas, camera
//! frames as `foxglove.RawImage`.

use crate::json_message::JsonMessage;
use crate::raw_image;
use poke_contract::messages::FrameHeader;
use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::marker::PhantomData;
use std::path::{Path, PathBuf};

/// Why an MCAP file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum McapLogError {
    /// The file could not be created or opened.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The mcap library failed.
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
}

/// A channel of an [`McapLog`] that carries messages of type `M`.
#[derive(Debug)]
pub struct Channel<M> {
    id: u16,
    _m: PhantomData<M>,
}

impl<M> Clone for Channel<M> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<M> Copy for Channel<M> {}

/// The channel of camera frames.
#[derive(Debug, Clone, Copy)]
pub struct ImageChannel {
    id: u16,
}

/// One message ready to be written: its channel, times and bytes. The
/// recorder serializes on its receiving thread and writes on another.
#[derive(Debug, Clone)]
pub struct Encoded {
    /// Channel id.
    pub channel: u16,
    /// MCAP `sequence`: the low 32 bits of the message's `stamp.seq`.
    pub sequence: u32,
    /// MCAP `log_time`: robot time, ns.
    pub log_time: u64,
    /// MCAP `publish_time`: the message's own stamp, ns.
    pub publish_time: u64,
    /// The JSON bytes.
    pub data: Vec<u8>,
}

impl<M: JsonMessage> Channel<M> {
    /// `message` as JSON, ready for [`McapLog::write`].
    pub fn encode(&self, message: &M) -> Encoded {
        let stamp = message.stamp();
        Encoded {
            channel: self.id,
            sequence: stamp.seq as u32,
            log_time: message.log_time(),
            publish_time: stamp.t_ns,
            data: serde_json::to_vec(&message.to_json()).unwrap_or_default(),
        }
    }
}

impl ImageChannel {
    /// A frame as JSON `foxglove.RawImage`.
    pub fn encode(&self, header: &FrameHeader, pixels: &[u8]) -> Encoded {
        Encoded {
            channel: self.id,
            sequence: header.stamp.seq as u32,
            log_time: header.stamp.t_ns,
            publish_time: header.stamp.t_ns,
            data: raw_image::to_json(header, pixels),
        }
    }
}

/// An MCAP file being written (zstd-compressed chunks).
pub struct McapLog<W: Write + Seek> {
    writer: mcap::Writer<W>,
    counts: BTreeMap<u16, u64>,
    topics: BTreeMap<u16, String>,
}

impl McapLog<std::io::BufWriter<std::fs::File>> {
    /// Creates (truncates) `path`.
    pub fn create(path: &Path) -> Result<Self, McapLogError> {
        let file = std::fs::File::create(path).map_err(|source| McapLogError::Io { path: path.into(), source })?;
        McapLog::new(std::io::BufWriter::new(file))
    }
}

impl<W: Write + Seek> McapLog<W> {
    /// An MCAP log written to `w`.
    pub fn new(w: W) -> Result<Self, McapLogError> {
        let writer = mcap::WriteOptions::new()
            .profile("")
            .library(concat!("poke_tools ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .create(w)?;
        Ok(McapLog { writer, counts: BTreeMap::new(), topics: BTreeMap::new() })
    }

    fn add(&mut self, topic: &str, schema: &str, schema_json: serde_json::Value) -> Result<u16, McapLogError> {
        let data = serde_json::to_vec(&schema_json).unwrap_or_default();
        let schema_id = self.writer.add_schema(schema, "jsonschema", &data)?;
        let id = self.writer.add_channel(schema_id, topic, "json", &BTreeMap::new())?;
        self.topics.insert(id, topic.to_string());
        self.counts.insert(id, 0);
        Ok(id)
    }

    /// Adds the channel of `topic`, with the JSON Schema of `M`.
    pub fn channel<M: JsonMessage>(&mut self, topic: &str) -> Result<Channel<M>, McapLogError> {
        let id = self.add(topic, M::SCHEMA_NAME, M::json_schema())?;
        Ok(Channel { id, _m: PhantomData })
    }

    /// Adds the channel of camera frames on `topic` (`foxglove.RawImage`).
    pub fn image_channel(&mut self, topic: &str) -> Result<ImageChannel, McapLogError> {
        let id = self.add(topic, raw_image::SCHEMA_NAME, raw_image::json_schema())?;
        Ok(ImageChannel { id })
    }

    /// Writes an encoded message.
    pub fn write(&mut self, m: &Encoded) -> Result<(), McapLogError> {
        let header = mcap::records::MessageHeader {
            channel_id: m.channel,
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        self.writer.write_to_known_channel(&header, &m.data)?;
        *self.counts.entry(m.channel).or_default() += 1;
        Ok(())
    }

    /// Messages written per topic.
    pub fn counts(&self) -> BTreeMap<String, u64> {
        self.counts.iter().map(|(id, n)| (self.topics.get(id).cloned().unwrap_or_default(), *n)).collect()
    }

    /// Writes the summary and the footer; the file is complete.
    pub fn finish(mut self) -> Result<BTreeMap<String, u64>, McapLogError> {
        self.writer.finish()?;
        Ok(self.counts())
    }
}
