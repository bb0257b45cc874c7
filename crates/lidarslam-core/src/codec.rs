//! A small binary codec for the saved system (`pipeline/state.rs`): little-endian
//! numbers and length-prefixed arrays behind a header with a magic tag, a format
//! version and a checksum, so that a wrong, old, truncated or corrupt file is an error
//! that says which, never a panic or a system built from garbage.

use crate::error::{Error, Result};

/// FNV-1a, 64 bits (Fowler, Noll, Vo): enough to catch a damaged file, not an attacker.
pub fn checksum(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

fn bad(reason: impl Into<String>) -> Error {
    Error::State {
        reason: reason.into(),
    }
}

/// Appends values to a payload.
#[derive(Default)]
pub struct Writer {
    bytes: Vec<u8>,
}

impl Writer {
    pub fn u64(&mut self, v: u64) {
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }

    pub fn usize(&mut self, v: usize) {
        self.u64(v as u64);
    }

    pub fn f64(&mut self, v: f64) {
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }

    pub fn f64s(&mut self, vs: &[f64]) {
        for &v in vs {
            self.f64(v);
        }
    }

    pub fn str(&mut self, s: &str) {
        self.usize(s.len());
        self.bytes.extend_from_slice(s.as_bytes());
    }

    pub fn points(&mut self, points: &[[f64; 2]]) {
        self.usize(points.len());
        for p in points {
            self.f64s(p);
        }
    }

    /// The file: `magic`, the format `version`, the payload's length and checksum, the payload.
    pub fn finish(self, magic: &[u8], version: u32) -> Vec<u8> {
        let mut out = Vec::with_capacity(magic.len() + 20 + self.bytes.len());
        out.extend_from_slice(magic);
        out.extend_from_slice(&version.to_le_bytes());
        out.extend_from_slice(&(self.bytes.len() as u64).to_le_bytes());
        out.extend_from_slice(&checksum(&self.bytes).to_le_bytes());
        out.extend_from_slice(&self.bytes);
        out
    }
}

/// Reads values back from a payload, each read checked against its end.
pub struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    /// The payload of a file written by [`Writer::finish`], checked: its magic, its
    /// version (`version`), its length and its checksum.
    pub fn open(file: &'a [u8], magic: &[u8], version: u32, what: &str) -> Result<Reader<'a>> {
        let head = magic.len() + 20;
        if file.len() < magic.len() || &file[..magic.len()] != magic {
            return Err(bad(format!(
                "not a {what} (it does not start with its tag)"
            )));
        }
        if file.len() < head {
            return Err(bad(format!("truncated {what}: {} bytes", file.len())));
        }
        let word = |at: usize, n: usize| -> u64 {
            let mut b = [0u8; 8];
            b[..n].copy_from_slice(&file[at..at + n]);
            u64::from_le_bytes(b)
        };
        let found = word(magic.len(), 4) as u32;
        if found != version {
            return Err(bad(format!(
                "{what} of format version {found}; this lidarslam reads version {version} only"
            )));
        }
        let len = word(magic.len() + 4, 8);
        let payload = &file[head..];
        if payload.len() as u64 != len {
            return Err(bad(format!(
                "truncated or extended {what}: {} payload bytes where the header says {len}",
                payload.len()
            )));
        }
        if checksum(payload) != word(magic.len() + 12, 8) {
            return Err(bad(format!("corrupt {what}: its checksum does not match")));
        }
        Ok(Reader {
            bytes: payload,
            at: 0,
        })
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        if self.bytes.len() - self.at < n {
            return Err(bad(format!("truncated payload at byte {}", self.at)));
        }
        let s = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }

    pub fn u64(&mut self) -> Result<u64> {
        let b = self.take(8)?;
        Ok(u64::from_le_bytes(b.try_into().expect("8 bytes")))
    }

    pub fn f64(&mut self) -> Result<f64> {
        let b = self.take(8)?;
        Ok(f64::from_le_bytes(b.try_into().expect("8 bytes")))
    }

    /// A count of items of `item_bytes` each, checked against what is left: a corrupt
    /// count can neither overrun the payload nor make a huge allocation.
    pub fn count(&mut self, item_bytes: usize) -> Result<usize> {
        let n = self.u64()?;
        let left = (self.bytes.len() - self.at) as u64;
        if n.saturating_mul(item_bytes.max(1) as u64) > left {
            return Err(bad(format!(
                "a count of {n} at byte {} exceeds the payload",
                self.at - 8
            )));
        }
        Ok(n as usize)
    }

    /// An index below `limit`.
    pub fn index(&mut self, limit: usize, what: &str) -> Result<usize> {
        let v = self.u64()?;
        if v >= limit as u64 {
            return Err(bad(format!("{what} {v} is out of range (0..{limit})")));
        }
        Ok(v as usize)
    }

    pub fn f64s<const N: usize>(&mut self) -> Result<[f64; N]> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }

    pub fn str(&mut self) -> Result<String> {
        let n = self.count(1)?;
        let b = self.take(n)?;
        String::from_utf8(b.to_vec()).map_err(|_| bad("a text field is not UTF-8"))
    }

    pub fn points(&mut self) -> Result<Vec<[f64; 2]>> {
        let n = self.count(16)?;
        (0..n).map(|_| self.f64s::<2>()).collect()
    }

    /// Fails unless every byte was read.
    pub fn end(&self) -> Result<()> {
        if self.at != self.bytes.len() {
            return Err(bad(format!(
                "{} unread bytes at the end of the payload",
                self.bytes.len() - self.at
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MAGIC: &[u8] = b"test-codec\n";

    fn sample() -> Vec<u8> {
        let mut w = Writer::default();
        w.str("héllo");
        w.points(&[[1.0, 2.0], [3.0, -4.5]]);
        w.u64(7);
        w.finish(MAGIC, 3)
    }

    #[test]
    fn what_is_written_reads_back() {
        let file = sample();
        let mut r = Reader::open(&file, MAGIC, 3, "test file").unwrap();
        assert_eq!(r.str().unwrap(), "héllo");
        assert_eq!(r.points().unwrap(), vec![[1.0, 2.0], [3.0, -4.5]]);
        assert_eq!(r.index(8, "n").unwrap(), 7);
        r.end().unwrap();
    }

    #[test]
    fn wrong_old_truncated_and_corrupt_files_are_errors_that_say_so() {
        let file = sample();
        let message =
            |bytes: &[u8], version: u32| match Reader::open(bytes, MAGIC, version, "test file") {
                Err(e) => e.to_string(),
                Ok(_) => "opened".into(),
            };
        assert!(message(b"PK\x03\x04 a zip", 3).contains("not a test file"));
        assert!(message(&file, 4).contains("format version 3"));
        assert!(message(&file[..file.len() - 1], 3).contains("truncated"));
        assert!(message(&file[..MAGIC.len() + 5], 3).contains("truncated"));
        let mut flipped = file.clone();
        *flipped.last_mut().unwrap() ^= 1;
        assert!(message(&flipped, 3).contains("checksum"));
        // A count beyond the payload is refused before anything is allocated.
        let mut w = Writer::default();
        w.u64(u64::MAX / 2);
        let huge = w.finish(MAGIC, 3);
        let mut r = Reader::open(&huge, MAGIC, 3, "test file").unwrap();
        assert!(r
            .points()
            .unwrap_err()
            .to_string()
            .contains("exceeds the payload"));
    }
}
