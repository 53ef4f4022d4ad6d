//! Frames on the wire and the streaming decoder. Decoding never panics and
//! never allocates: any byte stream yields messages or counted errors, and
//! the decoder resynchronises at the next 0x00 delimiter.

use crate::cobs;
use crate::crc::crc16;
use crate::message::{parse, Message, PayloadError, STATE_PAYLOAD};

/// Largest raw frame: kind, seq, the largest payload, CRC.
pub const MAX_RAW: usize = 1 + 2 + STATE_PAYLOAD + 2;
/// Largest frame on the wire: COBS overhead plus the two delimiters.
pub const MAX_WIRE: usize = MAX_RAW + MAX_RAW / 254 + 3;

/// Encodes `msg` as one frame into `out`, delimited on both sides so that a
/// receiver resynchronises at the frame's start even after garbage without
/// a delimiter; returns its length.
pub fn encode(msg: &Message, out: &mut [u8; MAX_WIRE]) -> usize {
    let mut raw = [0u8; MAX_RAW];
    raw[0] = msg.kind();
    raw[1..3].copy_from_slice(&msg.seq().to_le_bytes());
    let n = 3 + msg.write_payload(&mut raw[3..]);
    let crc = crc16(&raw[..n]);
    raw[n..n + 2].copy_from_slice(&crc.to_le_bytes());
    out[0] = 0;
    // MAX_WIRE is sized for the largest raw frame, so encoding cannot fail.
    let len = cobs::encode(&raw[..n + 2], &mut out[1..MAX_WIRE - 1]).unwrap_or(0);
    out[len + 1] = 0;
    len + 2
}

/// Why bytes between two delimiters were not a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// More bytes than any valid frame before a delimiter.
    Oversize,
    /// Not valid COBS.
    Malformed,
    /// Shorter than kind + seq + CRC.
    TooShort(usize),
    Crc {
        expected: u16,
        got: u16,
    },
    Payload(PayloadError),
}

impl std::fmt::Display for FrameError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Oversize => write!(f, "frame longer than {MAX_WIRE} bytes before a delimiter"),
            Self::Malformed => f.write_str("frame is not valid COBS"),
            Self::TooShort(n) => write!(f, "frame of {n} bytes, expected at least 5"),
            Self::Crc { expected, got } => write!(f, "CRC 0x{got:04x}, expected 0x{expected:04x}"),
            Self::Payload(e) => e.fmt(f),
        }
    }
}

/// What the decoder has seen, for logs and status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecodeStats {
    pub frames: u64,
    pub crc_errors: u64,
    pub malformed: u64,
    pub oversize: u64,
    pub payload_errors: u64,
    /// Frames skipped in the sequence (one that arrives late counts as out
    /// of order, and stays counted here).
    pub lost: u64,
    /// Frames whose sequence number went backwards or repeated.
    pub out_of_order: u64,
}

#[derive(Debug, Clone)]
pub struct FrameDecoder {
    buf: [u8; MAX_WIRE],
    len: usize,
    overflowed: bool,
    last_seq: Option<u16>,
    stats: DecodeStats,
}

impl Default for FrameDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameDecoder {
    pub fn new() -> Self {
        Self {
            buf: [0; MAX_WIRE],
            len: 0,
            overflowed: false,
            last_seq: None,
            stats: DecodeStats::default(),
        }
    }

    pub fn stats(&self) -> DecodeStats {
        self.stats
    }

    /// Feeds one byte; at a delimiter returns the frame's message or error.
    pub fn push(&mut self, byte: u8) -> Option<Result<Message, FrameError>> {
        if byte != 0 {
            if self.len < self.buf.len() {
                self.buf[self.len] = byte;
                self.len += 1;
            } else {
                self.overflowed = true;
            }
            return None;
        }
        let (len, overflowed) = (self.len, self.overflowed);
        self.len = 0;
        self.overflowed = false;
        if len == 0 && !overflowed {
            return None; // back-to-back delimiters: idle line
        }
        let result = if overflowed {
            Err(FrameError::Oversize)
        } else {
            self.decode(len)
        };
        self.count(&result);
        Some(result)
    }

    /// Feeds a slice, calling `on_frame` for every completed frame.
    pub fn push_all(
        &mut self,
        bytes: &[u8],
        mut on_frame: impl FnMut(Result<Message, FrameError>),
    ) {
        for &b in bytes {
            if let Some(r) = self.push(b) {
                on_frame(r);
            }
        }
    }

    fn decode(&self, len: usize) -> Result<Message, FrameError> {
        let mut raw = [0u8; MAX_RAW];
        let n = cobs::decode(&self.buf[..len], &mut raw).map_err(|e| match e {
            cobs::CobsError::Malformed => FrameError::Malformed,
            cobs::CobsError::TooLong => FrameError::Oversize,
        })?;
        if n < 5 {
            return Err(FrameError::TooShort(n));
        }
        let body = &raw[..n - 2];
        let got = u16::from_le_bytes([raw[n - 2], raw[n - 1]]);
        let expected = crc16(body);
        if got != expected {
            return Err(FrameError::Crc { expected, got });
        }
        let seq = u16::from_le_bytes([body[1], body[2]]);
        parse(body[0], seq, &body[3..]).map_err(FrameError::Payload)
    }

    fn count(&mut self, result: &Result<Message, FrameError>) {
        let s = &mut self.stats;
        match result {
            Ok(msg) => {
                s.frames += 1;
                let seq = msg.seq();
                match self.last_seq {
                    Some(last) => {
                        let gap = seq.wrapping_sub(last.wrapping_add(1));
                        if gap < 0x8000 {
                            s.lost += u64::from(gap);
                            self.last_seq = Some(seq);
                        } else {
                            s.out_of_order += 1;
                        }
                    }
                    None => self.last_seq = Some(seq),
                }
            }
            Err(FrameError::Crc { .. }) => s.crc_errors += 1,
            Err(FrameError::Malformed | FrameError::TooShort(_)) => s.malformed += 1,
            Err(FrameError::Oversize) => s.oversize += 1,
            Err(FrameError::Payload(_)) => s.payload_errors += 1,
        }
    }
}
