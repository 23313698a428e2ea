//! The checkpoint file format: a framed, checksummed little-endian byte
//! stream holding the full dynamic state of a [`Simulation`]
//! (what it holds: [`Simulation::checkpoint`]).
//!
//! ```text
//! magic     8 bytes  "GFLOWCKP"
//! format    u32      CHECKPOINT_FORMAT
//! version   str      the granflow version that wrote it
//! length    u64      payload bytes
//! payload   length bytes
//! checksum  u64      FNV-1a 64 of every byte before it
//! ```
//!
//! A `str` is a `u64` byte count and UTF-8 bytes; an `f64` is stored as its
//! IEEE-754 bits, so a state read back is the state written, to the bit.
//! Reading checks, in order, the magic, the format, the version (a resumed
//! run is bit-identical only with the code that wrote it), the length (a
//! truncated file), the checksum (a corrupted one), and then every array
//! length and index of the payload (a file that passes the checksum but was
//! not written by this code), so that no input can make the engine panic.
//!
//! [`Simulation`]: crate::engine::Simulation
//! [`Simulation::checkpoint`]: crate::engine::Simulation::checkpoint

use crate::error::{Error, Result};

/// Version of the checkpoint layout. 3: the spec gained
/// `force_block_particles` (the force summation order); 2: the adaptive
/// skin.
pub const CHECKPOINT_FORMAT: u32 = 3;
/// The granflow version written into (and required of) checkpoints.
pub const GRANFLOW_VERSION: &str = env!("CARGO_PKG_VERSION");
/// First bytes of every checkpoint.
pub const MAGIC: &[u8; 8] = b"GFLOWCKP";

/// FNV-1a 64-bit hash (a corruption check, not a cryptographic one).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn bad(msg: impl Into<String>) -> Error {
    Error::BadCheckpoint(msg.into())
}

/// Appends values to a payload.
#[derive(Debug, Default)]
pub struct Writer {
    buf: Vec<u8>,
}

impl Writer {
    /// An empty payload.
    pub fn new() -> Self {
        Writer::default()
    }

    /// A `u8`.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// A `u32`.
    pub fn u32(&mut self, v: u32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `u64`.
    pub fn u64(&mut self, v: u64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `usize` as `u64`.
    pub fn len(&mut self, v: usize) {
        self.u64(v as u64);
    }

    /// A `bool` as one byte.
    pub fn bool(&mut self, v: bool) {
        self.u8(v as u8);
    }

    /// An `f64` by its bits.
    pub fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }

    /// A string.
    pub fn str(&mut self, s: &str) {
        self.len(s.len());
        self.buf.extend_from_slice(s.as_bytes());
    }

    /// A length-prefixed array of `f64` groups of `K`.
    pub fn f64s<const K: usize>(&mut self, v: &[[f64; K]]) {
        self.len(v.len());
        self.buf.reserve(v.len() * K * 8);
        for x in v.iter().flatten() {
            self.f64(*x);
        }
    }

    /// A length-prefixed array of `f64`.
    pub fn f64_vec(&mut self, v: &[f64]) {
        self.len(v.len());
        for x in v {
            self.f64(*x);
        }
    }

    /// A length-prefixed array of `u32` groups of `K`.
    pub fn u32s<const K: usize>(&mut self, v: &[[u32; K]]) {
        self.len(v.len());
        for x in v.iter().flatten() {
            self.u32(*x);
        }
    }

    /// A length-prefixed array of `u32`.
    pub fn u32_vec(&mut self, v: &[u32]) {
        self.len(v.len());
        for x in v {
            self.u32(*x);
        }
    }

    /// A length-prefixed array of `u64`.
    pub fn u64_vec(&mut self, v: &[u64]) {
        self.len(v.len());
        for x in v {
            self.u64(*x);
        }
    }

    /// A length-prefixed array of bytes.
    pub fn bytes(&mut self, v: &[u8]) {
        self.len(v.len());
        self.buf.extend_from_slice(v);
    }

    /// The framed file: header, payload and checksum.
    pub fn finish(self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.buf.len() + 64);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&CHECKPOINT_FORMAT.to_le_bytes());
        out.extend_from_slice(&(GRANFLOW_VERSION.len() as u64).to_le_bytes());
        out.extend_from_slice(GRANFLOW_VERSION.as_bytes());
        out.extend_from_slice(&(self.buf.len() as u64).to_le_bytes());
        out.extend_from_slice(&self.buf);
        let sum = fnv1a64(&out);
        out.extend_from_slice(&sum.to_le_bytes());
        out
    }
}

/// Reads values back from a payload; every read fails cleanly past the end.
#[derive(Debug)]
pub struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// Check the frame of `file` (magic, format, version, length, checksum)
    /// and return a reader of its payload.
    pub fn open(file: &'a [u8]) -> Result<Reader<'a>> {
        let mut head = Reader { data: file, pos: 0 };
        let magic = head.take(8).map_err(|_| {
            bad(format!(
                "not a granflow checkpoint: only {} bytes",
                file.len()
            ))
        })?;
        if magic != MAGIC {
            return Err(bad("not a granflow checkpoint (wrong magic bytes)"));
        }
        let truncated = |what: &str| {
            bad(format!(
                "truncated: the file ends ({} bytes) inside the {what}",
                file.len()
            ))
        };
        let format = head.u32().map_err(|_| truncated("header"))?;
        if format != CHECKPOINT_FORMAT {
            return Err(bad(format!(
                "checkpoint format {format}; this granflow ({GRANFLOW_VERSION}) reads format {CHECKPOINT_FORMAT}"
            )));
        }
        let version = head.str().map_err(|_| truncated("header"))?;
        if version != GRANFLOW_VERSION {
            return Err(bad(format!(
                "written by granflow {version}; this is granflow {GRANFLOW_VERSION}, and a resumed run is bit-identical only with the version that wrote it"
            )));
        }
        let len = head.u64().map_err(|_| truncated("header"))?;
        let start = head.pos;
        let expected = (start as u64).saturating_add(len).saturating_add(8);
        if (file.len() as u64) < expected {
            return Err(bad(format!(
                "truncated: {} of {expected} bytes",
                file.len()
            )));
        }
        if (file.len() as u64) > expected {
            return Err(bad(format!(
                "{} bytes after the end of the checkpoint ({expected} bytes)",
                file.len() as u64 - expected
            )));
        }
        let end = start + len as usize;
        let stored = u64::from_le_bytes(file[end..end + 8].try_into().expect("8 bytes"));
        if fnv1a64(&file[..end]) != stored {
            return Err(bad("corrupted: the checksum does not match the contents"));
        }
        Ok(Reader {
            data: &file[start..end],
            pos: 0,
        })
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.data.len())
            .ok_or_else(|| bad("inconsistent: a value runs past the end of the payload"))?;
        let s = &self.data[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    /// A `u8`.
    pub fn u8(&mut self) -> Result<u8> {
        Ok(self.take(1)?[0])
    }

    /// A `u32`.
    pub fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4")))
    }

    /// A `u64`.
    pub fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8")))
    }

    /// A `bool`.
    pub fn bool(&mut self) -> Result<bool> {
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            b => Err(bad(format!("inconsistent: boolean byte {b}"))),
        }
    }

    /// An `f64`.
    pub fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_bits(self.u64()?))
    }

    /// A length of items of `item_bytes` each, checked against what is left
    /// (no allocation larger than the file).
    pub fn len(&mut self, item_bytes: usize) -> Result<usize> {
        let n = self.u64()?;
        let left = (self.data.len() - self.pos) as u64;
        if item_bytes > 0 && n > left / item_bytes as u64 {
            return Err(bad(format!(
                "inconsistent: an array of {n} items is longer than the payload"
            )));
        }
        Ok(n as usize)
    }

    /// A string.
    pub fn str(&mut self) -> Result<&'a str> {
        let n = self.len(1)?;
        std::str::from_utf8(self.take(n)?).map_err(|_| bad("inconsistent: a string is not UTF-8"))
    }

    /// An array of `f64` groups of `K`.
    pub fn f64s<const K: usize>(&mut self) -> Result<Vec<[f64; K]>> {
        let n = self.len(8 * K)?;
        let mut v = Vec::with_capacity(n);
        for _ in 0..n {
            let mut x = [0.0; K];
            for c in x.iter_mut() {
                *c = self.f64()?;
            }
            v.push(x);
        }
        Ok(v)
    }

    /// An array of `f64`.
    pub fn f64_vec(&mut self) -> Result<Vec<f64>> {
        let n = self.len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }

    /// An array of `u32` groups of `K`.
    pub fn u32s<const K: usize>(&mut self) -> Result<Vec<[u32; K]>> {
        let n = self.len(4 * K)?;
        let mut v = Vec::with_capacity(n);
        for _ in 0..n {
            let mut x = [0u32; K];
            for c in x.iter_mut() {
                *c = self.u32()?;
            }
            v.push(x);
        }
        Ok(v)
    }

    /// An array of `u32`.
    pub fn u32_vec(&mut self) -> Result<Vec<u32>> {
        let n = self.len(4)?;
        (0..n).map(|_| self.u32()).collect()
    }

    /// An array of `u64`.
    pub fn u64_vec(&mut self) -> Result<Vec<u64>> {
        let n = self.len(8)?;
        (0..n).map(|_| self.u64()).collect()
    }

    /// An array of bytes.
    pub fn bytes(&mut self) -> Result<Vec<u8>> {
        let n = self.len(1)?;
        Ok(self.take(n)?.to_vec())
    }

    /// Fail unless every payload byte was read.
    pub fn finish(self) -> Result<()> {
        if self.pos == self.data.len() {
            Ok(())
        } else {
            Err(bad(format!(
                "inconsistent: {} payload bytes left unread",
                self.data.len() - self.pos
            )))
        }
    }
}

/// Fail with an "inconsistent" checkpoint error unless `ok`.
pub fn ensure(ok: bool, what: &str) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(bad(format!("inconsistent: {what}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Vec<u8> {
        let mut w = Writer::new();
        w.u64(7);
        w.f64(-0.1);
        w.str("abc");
        w.f64s(&[[1.0, 2.0, 3.0]]);
        w.finish()
    }

    #[test]
    fn values_round_trip_to_the_bit() {
        let file = sample();
        let mut r = Reader::open(&file).unwrap();
        assert_eq!(r.u64().unwrap(), 7);
        assert_eq!(r.f64().unwrap().to_bits(), (-0.1f64).to_bits());
        assert_eq!(r.str().unwrap(), "abc");
        assert_eq!(r.f64s::<3>().unwrap(), vec![[1.0, 2.0, 3.0]]);
        r.finish().unwrap();
    }

    #[test]
    fn every_truncation_and_every_flipped_byte_is_an_error() {
        let file = sample();
        for n in 0..file.len() {
            let e = Reader::open(&file[..n]).unwrap_err().to_string();
            assert!(
                e.contains("truncated") || e.contains("not a granflow checkpoint"),
                "{n}: {e}"
            );
        }
        for k in 0..file.len() {
            let mut f = file.clone();
            f[k] ^= 0x10;
            assert!(Reader::open(&f).is_err(), "byte {k}");
        }
    }

    #[test]
    fn other_formats_and_versions_are_named() {
        let mut f = sample();
        f[8] = 9;
        let e = Reader::open(&f).unwrap_err().to_string();
        assert!(e.contains("checkpoint format 9"), "{e}");
        let mut w = sample();
        let at = 8 + 4 + 8;
        w[at] = b'X';
        let e = Reader::open(&w).unwrap_err().to_string();
        assert!(e.contains("written by granflow X"), "{e}");
    }

    #[test]
    fn lengths_beyond_the_payload_are_rejected_without_allocating() {
        let mut w = Writer::new();
        w.u64(u64::MAX);
        let file = w.finish();
        let mut r = Reader::open(&file).unwrap();
        let e = r.f64_vec().unwrap_err().to_string();
        assert!(e.contains("longer than the payload"), "{e}");
    }
}
