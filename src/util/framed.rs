//! The one container of every binary file the project writes (the motion database with its
//! feature tables, the music analysis cache): a fixed prefix that says what the file is, which
//! format version its body has, how long its two parts are and a BLAKE3 checksum of each, then a
//! small header and the body.
//!
//! ```text
//! magic      8 bytes   what the file is (b"CHOREODB", b"CHOREOMU")
//! container  u32 LE    this layout's version (FRAME_VERSION)
//! format     u32 LE    the body's format version (the writer's own)
//! header_len u64 LE
//! body_len   u64 LE
//! header     32 bytes  BLAKE3 of the header
//! body       32 bytes  BLAKE3 of the body
//! header, then body
//! ```
//!
//! A reader never trusts a length: both are checked against the file's size (without
//! overflow) before anything is sliced or allocated, and the checksums are verified before a
//! byte is decoded, so that a truncated, corrupt or foreign file is a [`FrameError`] that says
//! what is wrong, and a cache can rebuild itself. The header can be read alone
//! ([`read_header`]) for a cheap staleness check.

use std::io::Read;
use std::path::Path;

/// The layout's own version; a file with another is from an older (or newer) build.
pub const FRAME_VERSION: u32 = 2;

const PREFIX: usize = 8 + 4 + 4 + 8 + 8 + 32 + 32;

/// Why a file is not a readable frame.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("not a {what} file (its first bytes are not {magic:?})")]
    NotThisKind { what: &'static str, magic: String },
    #[error("written by another build of choreo (container version {found}, this build reads {FRAME_VERSION})")]
    OtherContainer { found: u32 },
    #[error("format version {found} (this build reads {expected})")]
    OtherFormat { found: u32, expected: u32 },
    #[error("truncated: {len} bytes, where its lengths say {needed}")]
    Truncated { len: u64, needed: String },
    #[error("its {part} fails its checksum: the file is damaged")]
    Checksum { part: &'static str },
    #[error("cannot read: {0}")]
    Io(String),
}

/// What a file is, for reading and writing it.
#[derive(Clone, Copy, Debug)]
pub struct Kind {
    pub magic: &'static [u8; 8],
    /// For messages ("choreo motion database").
    pub what: &'static str,
    /// The body's format version this build writes and reads.
    pub format: u32,
}

/// The whole file: prefix, header, body.
pub fn write(kind: Kind, header: &[u8], body: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(PREFIX + header.len() + body.len());
    out.extend_from_slice(kind.magic);
    out.extend_from_slice(&FRAME_VERSION.to_le_bytes());
    out.extend_from_slice(&kind.format.to_le_bytes());
    out.extend_from_slice(&(header.len() as u64).to_le_bytes());
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(blake3::hash(header).as_bytes());
    out.extend_from_slice(blake3::hash(body).as_bytes());
    out.extend_from_slice(header);
    out.extend_from_slice(body);
    out
}

struct Prefix {
    header_len: u64,
    body_len: u64,
    header_sum: [u8; 32],
    body_sum: [u8; 32],
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

/// Checks the prefix against `kind` and the file's length `len`.
fn prefix(kind: Kind, b: &[u8], len: u64) -> Result<Prefix, FrameError> {
    if b.len() < 8 || &b[..8] != kind.magic {
        return Err(FrameError::NotThisKind {
            what: kind.what,
            magic: String::from_utf8_lossy(kind.magic).into_owned(),
        });
    }
    if b.len() < PREFIX {
        return Err(FrameError::Truncated { len, needed: format!("at least {PREFIX}") });
    }
    let container = u32_at(b, 8);
    if container != FRAME_VERSION {
        return Err(FrameError::OtherContainer { found: container });
    }
    let format = u32_at(b, 12);
    if format != kind.format {
        return Err(FrameError::OtherFormat { found: format, expected: kind.format });
    }
    let header_len = u64_at(b, 16);
    let body_len = u64_at(b, 24);
    let needed = (PREFIX as u64).checked_add(header_len).and_then(|n| n.checked_add(body_len));
    if needed != Some(len) {
        return Err(FrameError::Truncated {
            len,
            needed: needed.map_or_else(|| "more than any file holds".to_string(), |n| n.to_string()),
        });
    }
    let mut header_sum = [0u8; 32];
    header_sum.copy_from_slice(&b[32..64]);
    let mut body_sum = [0u8; 32];
    body_sum.copy_from_slice(&b[64..96]);
    Ok(Prefix { header_len, body_len, header_sum, body_sum })
}

/// The header and body of a whole file's bytes, both verified.
pub fn read(kind: Kind, bytes: &[u8]) -> Result<(&[u8], &[u8]), FrameError> {
    let p = prefix(kind, bytes, bytes.len() as u64)?;
    // Both lengths are now known to fit in `bytes`.
    let h_end = PREFIX + p.header_len as usize;
    let (header, body) = (&bytes[PREFIX..h_end], &bytes[h_end..h_end + p.body_len as usize]);
    if blake3::hash(header).as_bytes() != &p.header_sum {
        return Err(FrameError::Checksum { part: "header" });
    }
    if blake3::hash(body).as_bytes() != &p.body_sum {
        return Err(FrameError::Checksum { part: "body" });
    }
    Ok((header, body))
}

/// The verified header of the file at `path`, without reading its body.
pub fn read_header(kind: Kind, path: &Path) -> Result<Vec<u8>, FrameError> {
    let mut f = std::fs::File::open(path).map_err(|e| FrameError::Io(e.to_string()))?;
    let len = f.metadata().map_err(|e| FrameError::Io(e.to_string()))?.len();
    let mut head = vec![0u8; PREFIX.min(len as usize)];
    f.read_exact(&mut head).map_err(|e| FrameError::Io(e.to_string()))?;
    let p = prefix(kind, &head, len)?;
    let mut header = vec![0u8; p.header_len as usize];
    f.read_exact(&mut header).map_err(|e| FrameError::Io(e.to_string()))?;
    if blake3::hash(&header).as_bytes() != &p.header_sum {
        return Err(FrameError::Checksum { part: "header" });
    }
    Ok(header)
}

#[cfg(test)]
mod tests {
    use super::*;

    const K: Kind = Kind { magic: b"CHOREOTS", what: "test", format: 7 };

    #[test]
    fn round_trips_and_refuses_every_damage() {
        let bytes = write(K, b"head", b"the body");
        assert_eq!(read(K, &bytes).unwrap(), (&b"head"[..], &b"the body"[..]));
        // Every cut is an error, never a panic.
        for n in 0..bytes.len() {
            assert!(read(K, &bytes[..n]).is_err(), "cut at {n}");
        }
        // Every flipped byte is an error.
        for i in 0..bytes.len() {
            let mut b = bytes.clone();
            b[i] ^= 0x40;
            assert!(read(K, &b).is_err(), "byte {i} flipped");
        }
        // Lengths of 0xFF..FF do not overflow.
        let mut b = bytes.clone();
        b[16..24].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(matches!(read(K, &b), Err(FrameError::Truncated { .. })), "{:?}", read(K, &b));
        let other = Kind { format: 8, ..K };
        assert_eq!(read(other, &bytes), Err(FrameError::OtherFormat { found: 7, expected: 8 }));
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f");
        std::fs::write(&p, &bytes).unwrap();
        assert_eq!(read_header(K, &p).unwrap(), b"head");
        std::fs::write(&p, &bytes[..bytes.len() - 1]).unwrap();
        assert!(read_header(K, &p).is_err());
    }
}
