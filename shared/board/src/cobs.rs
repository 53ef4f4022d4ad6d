//! Consistent Overhead Byte Stuffing: a frame never contains 0x00, so 0x00
//! delimits frames and a receiver resynchronises at the next delimiter
//! whatever garbage came before.

/// Encodes `data` into `out` (no delimiter); returns the encoded length, or
/// `None` when `out` is too small (it needs `data.len() + data.len()/254 + 1`).
pub fn encode(data: &[u8], out: &mut [u8]) -> Option<usize> {
    let mut code_at = 0;
    let mut write = 1;
    let mut code: u8 = 1;
    for &b in data {
        if b == 0 {
            *out.get_mut(code_at)? = code;
            code_at = write;
            write += 1;
            code = 1;
        } else {
            *out.get_mut(write)? = b;
            write += 1;
            code += 1;
            if code == 0xFF {
                *out.get_mut(code_at)? = code;
                code_at = write;
                write += 1;
                code = 1;
            }
        }
    }
    *out.get_mut(code_at)? = code;
    Some(write)
}

/// Why an encoded frame could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CobsError {
    /// A zero byte inside the frame, or a code pointing past its end.
    Malformed,
    /// The decoded frame does not fit the output buffer.
    TooLong,
}

/// Decodes one frame (without its delimiter) into `out`; returns the length.
pub fn decode(frame: &[u8], out: &mut [u8]) -> Result<usize, CobsError> {
    let (mut read, mut write) = (0, 0);
    while read < frame.len() {
        let code = frame[read];
        if code == 0 || read + usize::from(code) > frame.len() {
            return Err(CobsError::Malformed);
        }
        read += 1;
        for _ in 1..code {
            let b = frame[read];
            if b == 0 {
                return Err(CobsError::Malformed);
            }
            *out.get_mut(write).ok_or(CobsError::TooLong)? = b;
            write += 1;
            read += 1;
        }
        if code != 0xFF && read < frame.len() {
            *out.get_mut(write).ok_or(CobsError::TooLong)? = 0;
            write += 1;
        }
    }
    Ok(write)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip(data: &[u8]) {
        let mut enc = vec![0u8; data.len() + data.len() / 254 + 2];
        let n = encode(data, &mut enc).unwrap();
        assert!(!enc[..n].contains(&0), "no zero inside a frame");
        let mut dec = vec![0u8; data.len() + 1];
        let m = decode(&enc[..n], &mut dec).unwrap();
        assert_eq!(&dec[..m], data);
    }

    #[test]
    fn known_vectors_and_round_trips() {
        let mut out = [0u8; 16];
        let n = encode(&[0x11, 0x22, 0x00, 0x33], &mut out).unwrap();
        assert_eq!(&out[..n], &[0x03, 0x11, 0x22, 0x02, 0x33]);
        let n = encode(&[0x00], &mut out).unwrap();
        assert_eq!(&out[..n], &[0x01, 0x01]);
        round_trip(&[]);
        round_trip(&[0, 0, 0]);
        round_trip(&(1..=255).collect::<Vec<u8>>());
        round_trip(&(0..600).map(|i| (i % 7) as u8).collect::<Vec<u8>>());
    }

    #[test]
    fn rejects_malformed_and_oversize() {
        let mut out = [0u8; 4];
        assert_eq!(decode(&[0x05, 0x01], &mut out), Err(CobsError::Malformed));
        assert_eq!(decode(&[0x02, 0x00], &mut out), Err(CobsError::Malformed));
        assert_eq!(
            decode(&[0x06, 1, 2, 3, 4, 5], &mut out),
            Err(CobsError::TooLong)
        );
        assert_eq!(encode(&[1, 2, 3, 4, 5], &mut out), None);
    }
}
