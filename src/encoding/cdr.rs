//! Little-endian CDR (XCDR1, the ROS 2 default) writer and reader.
//!
//! Alignment is relative to the first byte after the 4-byte encapsulation header,
//! as the ROS 2 middleware does it.

/// Encapsulation header: representation CDR_LE, options 0.
const HEADER_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Errors reading CDR bytes.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum CdrError {
    #[error("CDR buffer ended at byte {at} while reading {what}")]
    Truncated { what: &'static str, at: usize },
    #[error("unsupported CDR encapsulation {0:02x?} (only CDR_LE is written by graspdb)")]
    Encapsulation([u8; 4]),
    #[error("CDR string at byte {at} is not valid UTF-8 or lacks its NUL terminator")]
    BadString { at: usize },
}

/// Appends CDR-encoded fields to a byte buffer.
#[derive(Debug, Default)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl CdrWriter {
    /// Starts a message: writes the encapsulation header.
    pub fn new() -> Self {
        Self::with_capacity(64)
    }

    pub fn with_capacity(capacity: usize) -> Self {
        let mut buf = Vec::with_capacity(capacity.max(4));
        buf.extend_from_slice(&HEADER_LE);
        Self { buf }
    }

    /// Clears the buffer for reuse, keeping its allocation.
    pub fn reset(&mut self) {
        self.buf.clear();
        self.buf.extend_from_slice(&HEADER_LE);
    }

    fn align(&mut self, n: usize) {
        let offset = self.buf.len() - HEADER_LE.len();
        let pad = (n - offset % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn u16(&mut self, v: u16) {
        self.align(2);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn u64(&mut self, v: u64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn i64(&mut self, v: i64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn f32(&mut self, v: f32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A string: u32 length including the NUL, the bytes, the NUL.
    pub fn string(&mut self, s: &str) {
        self.u32(len_u32(s.len() + 1));
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// The u32 element count that starts a sequence.
    pub fn sequence_len(&mut self, n: usize) {
        self.u32(len_u32(n));
    }

    /// A `uint8[]`: count then the bytes.
    pub fn bytes(&mut self, data: &[u8]) {
        self.sequence_len(data.len());
        self.buf.extend_from_slice(data);
    }

    pub fn as_bytes(&self) -> &[u8] {
        &self.buf
    }

    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }
}

/// Sequence and string lengths are u32 in CDR; longer inputs are a programming error
/// upstream (device reads and messages are far below 4 GiB), so they saturate.
fn len_u32(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

/// Reads CDR fields in order from a message.
#[derive(Debug)]
pub struct CdrReader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> CdrReader<'a> {
    pub fn new(buf: &'a [u8]) -> Result<Self, CdrError> {
        let header: [u8; 4] = buf
            .get(..4)
            .and_then(|h| h.try_into().ok())
            .ok_or(CdrError::Truncated { what: "encapsulation header", at: 0 })?;
        if header[..2] != HEADER_LE[..2] {
            return Err(CdrError::Encapsulation(header));
        }
        Ok(Self { buf, pos: 4 })
    }

    fn align(&mut self, n: usize) {
        let offset = self.pos - 4;
        self.pos += (n - offset % n) % n;
    }

    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], CdrError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len());
        let end = end.ok_or(CdrError::Truncated { what, at: self.pos })?;
        let out = &self.buf[self.pos..end];
        self.pos = end;
        Ok(out)
    }

    fn array<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], CdrError> {
        self.align(N.min(8));
        let bytes = self.take(N, what)?;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        Ok(out)
    }

    pub fn u8(&mut self) -> Result<u8, CdrError> {
        Ok(self.take(1, "u8")?[0])
    }

    pub fn u16(&mut self) -> Result<u16, CdrError> {
        self.array::<2>("u16").map(u16::from_le_bytes)
    }

    pub fn u32(&mut self) -> Result<u32, CdrError> {
        self.array::<4>("u32").map(u32::from_le_bytes)
    }

    pub fn i32(&mut self) -> Result<i32, CdrError> {
        self.array::<4>("i32").map(i32::from_le_bytes)
    }

    pub fn u64(&mut self) -> Result<u64, CdrError> {
        self.array::<8>("u64").map(u64::from_le_bytes)
    }

    pub fn i64(&mut self) -> Result<i64, CdrError> {
        self.array::<8>("i64").map(i64::from_le_bytes)
    }

    pub fn f32(&mut self) -> Result<f32, CdrError> {
        self.array::<4>("f32").map(f32::from_le_bytes)
    }

    pub fn f64(&mut self) -> Result<f64, CdrError> {
        self.array::<8>("f64").map(f64::from_le_bytes)
    }

    pub fn string(&mut self) -> Result<String, CdrError> {
        let len = self.u32()? as usize;
        let at = self.pos;
        let bytes = self.take(len, "string")?;
        match bytes.split_last() {
            Some((0, text)) => {
                std::str::from_utf8(text).map(str::to_owned).map_err(|_| CdrError::BadString { at })
            }
            _ => Err(CdrError::BadString { at }),
        }
    }

    pub fn sequence_len(&mut self) -> Result<usize, CdrError> {
        let n = self.u32()? as usize;
        // Every element takes at least one byte: a larger count is a corrupt message.
        if n > self.buf.len().saturating_sub(self.pos) {
            return Err(CdrError::Truncated { what: "sequence", at: self.pos });
        }
        Ok(n)
    }

    pub fn bytes(&mut self) -> Result<&'a [u8], CdrError> {
        let n = self.sequence_len()?;
        self.take(n, "uint8[]")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_is_relative_to_the_payload() {
        let mut w = CdrWriter::new();
        w.u8(7);
        w.f64(1.5);
        w.string("ab");
        w.u32(9);
        let bytes = w.into_bytes();
        // header 4 | u8 1 | pad 7 | f64 8 | len 4 | "ab\0" 3 | pad 1 | u32 4
        assert_eq!(bytes.len(), 4 + 1 + 7 + 8 + 4 + 3 + 1 + 4);
        let mut r = CdrReader::new(&bytes).unwrap();
        assert_eq!(r.u8().unwrap(), 7);
        assert_eq!(r.f64().unwrap(), 1.5);
        assert_eq!(r.string().unwrap(), "ab");
        assert_eq!(r.u32().unwrap(), 9);
        assert!(r.u8().is_err());
    }

    #[test]
    fn corrupt_lengths_are_errors_not_panics() {
        let mut w = CdrWriter::new();
        w.u32(u32::MAX);
        let bytes = w.into_bytes();
        assert!(CdrReader::new(&bytes).unwrap().string().is_err());
        assert!(CdrReader::new(&bytes).unwrap().bytes().is_err());
        assert!(CdrReader::new(&[0, 1]).is_err());
        assert!(CdrReader::new(&[0, 0, 0, 0]).is_err());
    }
}
