//! The logger's file format: MCAP with one channel per topic, JSON messages
//! and each message type's JSON Schema, so Foxglove opens and plots the
//! log as it is. Chunks are closed on [`McapLog::flush`]: a logger killed
//! afterwards leaves a file readable up to that point ([`read`] reads it).

use mcap::records::MessageHeader;
use mcap::{McapError, WriteOptions, Writer};
use std::collections::BTreeMap;
use std::io::{Seek, Write};

/// One topic's channel.
#[derive(Debug, Clone)]
pub struct Channel {
    pub topic: String,
    /// The versioned message type name; the schema's name.
    pub type_name: String,
    pub schema_json: Vec<u8>,
}

/// An MCAP file being written.
pub struct McapLog<W: Write + Seek> {
    writer: Writer<W>,
    channel_ids: Vec<u16>,
}

impl<W: Write + Seek> McapLog<W> {
    /// Starts the file and declares every channel, in `channels` order.
    pub fn create(w: W, channels: &[Channel]) -> Result<Self, McapError> {
        let mut writer = WriteOptions::new()
            .compression(None)
            .profile("")
            .library(concat!("capstan-logger ", env!("CARGO_PKG_VERSION")))
            .create(w)?;
        let mut channel_ids = Vec::with_capacity(channels.len());
        for c in channels {
            let schema = writer.add_schema(&c.type_name, "jsonschema", &c.schema_json)?;
            channel_ids.push(writer.add_channel(schema, &c.topic, "json", &BTreeMap::new())?);
        }
        Ok(Self {
            writer,
            channel_ids,
        })
    }

    /// Appends one message to channel number `channel`. `log_time_ns` is
    /// the sample's own time in Unix time (what viewers show);
    /// `publish_time_ns` its CLOCK_MONOTONIC stamp.
    pub fn write(
        &mut self,
        channel: usize,
        seq: u64,
        log_time_ns: u64,
        publish_time_ns: u64,
        json: &[u8],
    ) -> Result<(), McapError> {
        let channel_id = *self
            .channel_ids
            .get(channel)
            .ok_or(McapError::UnknownChannel(seq as u32, channel as u16))?;
        let header = MessageHeader {
            channel_id,
            // MCAP's field is 32 bits; the full number is in the JSON.
            sequence: seq as u32,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        self.writer.write_to_known_channel(&header, json)
    }

    /// Closes the current chunk and flushes it to the file.
    pub fn flush(&mut self) -> Result<(), McapError> {
        self.writer.flush()
    }

    /// Writes the summary and the footer; returns the stream.
    pub fn finish(mut self) -> Result<W, McapError> {
        self.writer.finish()?;
        Ok(self.writer.into_inner())
    }
}

/// A message read back from a log.
#[derive(Debug, Clone, PartialEq)]
pub struct Logged {
    pub topic: String,
    pub schema_name: String,
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    pub json: Vec<u8>,
}

/// What a log holds, in file order, and whether it ended cleanly (a killed
/// logger leaves no footer: its messages up to the last chunk still count).
#[derive(Debug, Clone, Default)]
pub struct LogContents {
    pub messages: Vec<Logged>,
    pub complete: bool,
}

/// A message as read, borrowed from the file's bytes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoggedRef<'a> {
    pub topic: &'a str,
    pub schema_name: &'a str,
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    pub json: &'a [u8],
}

impl LoggedRef<'_> {
    fn to_owned(self) -> Logged {
        Logged {
            topic: self.topic.to_owned(),
            schema_name: self.schema_name.to_owned(),
            log_time_ns: self.log_time_ns,
            publish_time_ns: self.publish_time_ns,
            json: self.json.to_vec(),
        }
    }
}

/// Reads every message of an MCAP file, also one cut short.
pub fn read(bytes: &[u8]) -> Result<LogContents, McapError> {
    let mut messages = Vec::new();
    let complete = visit(bytes, |m| messages.push(m.to_owned()))?;
    Ok(LogContents { messages, complete })
}

/// Hands every message of an MCAP file, also one cut short, to `f` in
/// file order without copying it (a live run's log is tens of MB a
/// minute). Returns whether the file ended cleanly.
pub fn visit(bytes: &[u8], mut f: impl FnMut(LoggedRef<'_>)) -> Result<bool, McapError> {
    // Checked here: a torn tail's errors are ignored below, and a file
    // that is not MCAP at all would read as one torn from the start.
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(McapError::BadMagic);
    }
    let complete = bytes.ends_with(mcap::MAGIC);
    let options = if complete {
        enumset::EnumSet::empty()
    } else {
        enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic)
    };
    for message in mcap::MessageStream::new_with_options(bytes, options)? {
        let message = match message {
            Ok(m) => m,
            // The torn tail of a killed logger's last chunk.
            Err(_) if !complete => break,
            Err(e) => return Err(e),
        };
        let schema_name = message.channel.schema.as_ref().map(|s| s.name.as_str());
        f(LoggedRef {
            topic: &message.channel.topic,
            schema_name: schema_name.unwrap_or_default(),
            log_time_ns: message.log_time,
            publish_time_ns: message.publish_time,
            json: &message.data,
        });
    }
    Ok(complete)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::RefCell;
    use std::io::Cursor;
    use std::rc::Rc;

    fn channels() -> Vec<Channel> {
        ["a", "b"]
            .map(|t| Channel {
                topic: format!("capstan/{t}"),
                type_name: format!("capstan.{t}.v1"),
                schema_json: br#"{"type":"object"}"#.to_vec(),
            })
            .to_vec()
    }

    fn write_numbered(log: &mut McapLog<impl Write + Seek>, seqs: std::ops::RangeInclusive<u64>) {
        for seq in seqs {
            let json = format!(r#"{{"seq":{seq}}}"#);
            log.write((seq % 2) as usize, seq, 1000 + seq, seq, json.as_bytes())
                .unwrap();
        }
    }

    #[test]
    fn messages_come_back_in_order_with_topic_and_schema() {
        let mut log = McapLog::create(Cursor::new(Vec::new()), &channels()).unwrap();
        write_numbered(&mut log, 1..=10);
        let bytes = log.finish().unwrap().into_inner();
        let contents = read(&bytes).unwrap();
        assert!(contents.complete);
        assert_eq!(contents.messages.len(), 10);
        let third = &contents.messages[2];
        assert_eq!(third.topic, "capstan/b");
        assert_eq!(third.schema_name, "capstan.b.v1");
        assert_eq!((third.log_time_ns, third.publish_time_ns), (1003, 3));
        assert_eq!(third.json, br#"{"seq":3}"#);
    }

    #[test]
    fn an_unknown_channel_is_an_error_not_a_panic() {
        let mut log = McapLog::create(Cursor::new(Vec::new()), &channels()).unwrap();
        assert!(log.write(2, 1, 0, 0, b"{}").is_err());
    }

    /// A stream the test can look into while the writer still owns it.
    #[derive(Clone, Default)]
    struct Shared(Rc<RefCell<Cursor<Vec<u8>>>>);

    impl Write for Shared {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.borrow_mut().write(buf)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl Seek for Shared {
        fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
            self.0.borrow_mut().seek(pos)
        }
    }

    #[test]
    fn a_killed_logger_leaves_every_flushed_message_readable() {
        let file = Shared::default();
        let mut log = McapLog::create(file.clone(), &channels()).unwrap();
        write_numbered(&mut log, 1..=20);
        log.flush().unwrap();
        write_numbered(&mut log, 21..=25);
        // Killed here: the file is what reached the disk, torn mid-record.
        let mut on_disk = file.0.borrow().get_ref().clone();
        on_disk.extend_from_slice(&[0x05, 0x42, 0x00]);
        let contents = read(&on_disk).unwrap();
        assert!(!contents.complete);
        assert_eq!(contents.messages.len(), 20);
        assert_eq!(contents.messages[19].json, br#"{"seq":20}"#);
    }

    #[test]
    fn a_file_that_is_not_mcap_is_an_error() {
        for bytes in [&b""[..], b"not a log", b"\x89MCA"] {
            assert!(matches!(read(bytes), Err(McapError::BadMagic)), "{bytes:?}");
        }
    }
}
