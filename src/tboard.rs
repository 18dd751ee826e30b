//! TensorBoard event files: the scalars of a run's CSV logs in the format
//! TensorBoard (and Weights & Biases, which imports it) reads, written
//! beside them (`events.out.tfevents.<secs>.<host>`). The CSV files stay
//! the source of truth; this is a view of them.
//!
//! A file is a sequence of records, each
//!
//! ```text
//! len: u64 LE | masked_crc(len bytes): u32 LE | data: len bytes | masked_crc(data): u32 LE
//! masked_crc(x) = rotate_right(crc32c(x), 15) + 0xa282ead8   (mod 2^32)
//! ```
//!
//! with CRC-32C the Castagnoli CRC (not the IEEE one of zip and PNG). Each
//! record's data is one `Event` protocol buffer: `wall_time` (field 1,
//! double), `step` (2, int64), and either `file_version` (3, string,
//! `brain.Event:2` in the first record) or a `summary` (5) holding one
//! `Summary.Value` with a `tag` (1, string) and a `simple_value` (2,
//! float). The encoder below writes exactly those fields.
//!
//! Like the CSV files, an event file is append-only and cut back to the
//! length a checkpoint recorded when a run resumes, so a resumed run's file
//! reads as one curve with every step once.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::atomic::reopen_cut;

/// The version string of the first record.
pub const FILE_VERSION: &str = "brain.Event:2";

/// TensorBoard's masked CRC-32C of `data`.
pub fn masked_crc(data: &[u8]) -> u32 {
    crc32c::crc32c(data)
        .rotate_right(15)
        .wrapping_add(0xa282_ead8)
}

/// Appends `v` as a protobuf varint.
fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8 & 0x7f) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// Appends a length-delimited field (wire type 2).
fn bytes_field(out: &mut Vec<u8>, field: u32, data: &[u8]) {
    varint(out, u64::from(field << 3 | 2));
    varint(out, data.len() as u64);
    out.extend_from_slice(data);
}

/// The `Event` with `wall_time`, `step` and, as its last field, `rest`
/// (already encoded).
fn event(wall_time: f64, step: i64, rest: &[u8]) -> Vec<u8> {
    let mut e = Vec::with_capacity(24 + rest.len());
    e.push(1 << 3 | 1); // wall_time: 64-bit
    e.extend_from_slice(&wall_time.to_le_bytes());
    varint(&mut e, 2 << 3); // step: varint
    varint(&mut e, step as u64);
    e.extend_from_slice(rest);
    e
}

/// The `Event` that opens a file.
pub fn version_event(wall_time: f64) -> Vec<u8> {
    let mut rest = Vec::new();
    bytes_field(&mut rest, 3, FILE_VERSION.as_bytes());
    event(wall_time, 0, &rest)
}

/// The `Event` of one scalar.
pub fn scalar_event(wall_time: f64, step: i64, tag: &str, value: f32) -> Vec<u8> {
    let mut v = Vec::with_capacity(tag.len() + 8);
    bytes_field(&mut v, 1, tag.as_bytes());
    v.push(2 << 3 | 5); // simple_value: 32-bit
    v.extend_from_slice(&value.to_le_bytes());
    let mut summary = Vec::with_capacity(v.len() + 2);
    bytes_field(&mut summary, 1, &v);
    let mut rest = Vec::with_capacity(summary.len() + 2);
    bytes_field(&mut rest, 5, &summary);
    event(wall_time, step, &rest)
}

/// One record around `data`.
pub fn record(data: &[u8]) -> Vec<u8> {
    let len = (data.len() as u64).to_le_bytes();
    let mut r = Vec::with_capacity(data.len() + 16);
    r.extend_from_slice(&len);
    r.extend_from_slice(&masked_crc(&len).to_le_bytes());
    r.extend_from_slice(data);
    r.extend_from_slice(&masked_crc(data).to_le_bytes());
    r
}

/// Checks the first `len` bytes of the event file `path` record by record
/// (each record's length and data against their CRCs): an error naming the
/// first damage, or the file being shorter than `len`. Returns those
/// bytes' [`crate::checksum::hex`], which a checkpoint records
/// ([`prefix_hash`]) so a resumed run knows its own file from another
/// run's intact one.
pub fn check_records(path: &Path, len: u64) -> Result<String> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let len = usize::try_from(len).unwrap_or(usize::MAX);
    if bytes.len() < len {
        anyhow::bail!(
            "{}: {} bytes, shorter than the {len} recorded in the checkpoint",
            path.display(),
            bytes.len()
        );
    }
    let mut at = 0usize;
    let u32_at = |b: &[u8], i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    while at < len {
        let damaged = || anyhow::anyhow!("{}: the record at byte {at} is damaged", path.display());
        if at + 12 > len {
            return Err(damaged());
        }
        let head = &bytes[at..at + 8];
        if masked_crc(head) != u32_at(&bytes, at + 8) {
            return Err(damaged());
        }
        let n = u64::from_le_bytes(head.try_into().expect("8 bytes")) as usize;
        let end = at
            .checked_add(12 + n + 4)
            .filter(|&e| e <= len)
            .ok_or_else(damaged)?;
        if masked_crc(&bytes[at + 12..at + 12 + n]) != u32_at(&bytes, at + 12 + n) {
            return Err(damaged());
        }
        at = end;
    }
    Ok(crate::checksum::hex(&bytes[..len]))
}

/// The [`crate::checksum::hex`] of the first `len` bytes of `path` (the
/// whole file when it is shorter).
pub fn prefix_hash(path: &Path, len: u64) -> Result<String> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let len = usize::try_from(len).unwrap_or(usize::MAX).min(bytes.len());
    Ok(crate::checksum::hex(&bytes[..len]))
}

/// How every event file's name starts.
pub const FILE_PREFIX: &str = "events.out.tfevents.";

/// The file name TensorBoard looks for: `events.out.tfevents.<secs>.<host>`.
pub fn file_name(secs: u64) -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "localhost".into());
    format!("{FILE_PREFIX}{secs}.{host}")
}

/// Seconds since the Unix epoch.
pub fn now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// An append-only event file.
#[derive(Debug)]
pub struct EventFile {
    file: std::fs::File,
    path: PathBuf,
}

impl EventFile {
    /// A new file `dir/<file_name>` opened by its version record.
    pub fn create(dir: &Path) -> Result<EventFile> {
        let t = now();
        let path = dir.join(file_name(t as u64));
        let mut file =
            std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        file.write_all(&record(&version_event(t)))
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(EventFile { file, path })
    }

    /// Opens `path` for appending after cutting it to `len` bytes (the
    /// records written after the checkpoint a resumed run starts from).
    pub fn resume(path: PathBuf, len: u64) -> Result<EventFile> {
        let file = reopen_cut(&path, len)?;
        Ok(EventFile { file, path })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The file's name within its folder.
    pub fn name(&self) -> String {
        self.path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    /// Appends one record per `(tag, value)`, all at `step`, in one write
    /// (non-finite values are written as they are; TensorBoard shows NaN
    /// as a gap).
    pub fn scalars<T: AsRef<str>>(&mut self, step: u64, scalars: &[(T, f64)]) -> Result<()> {
        let t = now();
        let mut bytes = Vec::new();
        for (tag, value) in scalars {
            bytes.extend(record(&scalar_event(
                t,
                step as i64,
                tag.as_ref(),
                *value as f32,
            )));
        }
        self.file
            .write_all(&bytes)
            .with_context(|| format!("writing {}", self.path.display()))
    }

    /// Flushes to disk and returns the length.
    pub fn sync(&mut self) -> Result<u64> {
        let what = || format!("writing {}", self.path.display());
        self.file.sync_data().with_context(what)?;
        Ok(self.file.metadata().with_context(what)?.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    // The mask written out as TensorBoard's own code has it (shifts), an
    // independent check of the rotate above.
    #[allow(clippy::manual_rotate)]
    fn crc32c_is_castagnolis() {
        // The catalogued check value of CRC-32C (iSCSI) for "123456789".
        assert_eq!(crc32c::crc32c(b"123456789"), 0xe306_9283);
        let c = crc32c::crc32c(b"abc");
        assert_eq!(
            masked_crc(b"abc"),
            ((c >> 15) | (c << 17)).wrapping_add(0xa282_ead8)
        );
    }

    #[test]
    fn varints_and_records_have_the_wire_layout() {
        let mut v = Vec::new();
        varint(&mut v, 300);
        assert_eq!(v, [0xac, 0x02]);
        let e = scalar_event(1.5, 7, "train/x", 2.0);
        // wall_time, step 7, then the summary (field 5).
        assert_eq!(e[0], 0x09);
        assert_eq!(&e[1..9], &1.5f64.to_le_bytes());
        assert_eq!(&e[9..11], &[0x10, 7]);
        assert_eq!(e[11], 0x2a);
        let r = record(&e);
        assert_eq!(
            u64::from_le_bytes(r[..8].try_into().unwrap()),
            e.len() as u64
        );
        assert_eq!(&r[12..12 + e.len()], &e[..]);
        assert_eq!(r.len(), e.len() + 16);
    }
}
