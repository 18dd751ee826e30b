//! Thin HDF5 helpers shared by the D4RL and Minari readers and the writer:
//! opening a file with one-line errors (missing, not HDF5, truncated), and
//! reading a dataset as `f32` values or as boolean flags whatever numeric
//! type it was stored with.
//!
//! The HDF5 C library prints its error stack to stderr by default;
//! `hdf5-metno` turns that off on every thread it enters, and [`open`]
//! turns it off once more before touching the file, so users see only the
//! message built here.

use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use hdf5::types::{FloatSize, TypeDescriptor};

/// The hint appended to every error that looks like a file cut short.
pub const TRUNCATED_HINT: &str = "the file is shorter than its HDF5 header says: \
     it may be an incomplete download, fetch it again";

/// Whether an HDF5 error message reads like a file cut short of its
/// declared size (HDF5 1.10 says "truncated file", or reports reads past
/// the end of file / address overflow).
fn looks_truncated(msg: &str) -> bool {
    let m = msg.to_ascii_lowercase();
    m.contains("truncated")
        || m.contains("eof")
        || m.contains("addr overflow")
        || m.contains("address overflow")
        || m.contains("end of file")
}

/// Turns an HDF5 error met while working on `what` into a one-line message,
/// adding the incomplete-download hint when it looks like truncation.
pub fn h5_error(what: &str, err: hdf5::Error) -> anyhow::Error {
    let msg = err.to_string();
    if looks_truncated(&msg) {
        anyhow!("{what}: {TRUNCATED_HINT} (HDF5: {msg})")
    } else {
        anyhow!("{what}: {msg}")
    }
}

/// Opens an HDF5 file for reading (without a file lock), with a clear
/// message when it is missing, not HDF5, or truncated.
pub fn open(path: &Path) -> Result<hdf5::File> {
    hdf5::silence_errors(true);
    let shown = path.display();
    let meta = std::fs::metadata(path).with_context(|| format!("{shown}: cannot read file"))?;
    if meta.is_dir() {
        bail!("{shown}: is a directory, expected an HDF5 file");
    }
    if !meta.is_file() {
        bail!("{shown}: not a regular file (a FIFO, socket or device), expected an HDF5 file");
    }
    if let Err(e) = std::fs::File::open(path) {
        if e.kind() == std::io::ErrorKind::PermissionDenied {
            bail!(
                "{shown}: permission denied: this user cannot read it (check the file's permissions)"
            );
        }
        bail!("{shown}: cannot open: {e}");
    }
    if meta.len() == 0 {
        bail!("{shown}: the file is empty; it may be an incomplete download");
    }
    // Readers take no file lock: a lock buys nothing when only reading, and
    // it fails on file systems without locks (some NFS and container
    // mounts) and against a writer's lock inherited by a child process.
    let mut builder = hdf5::File::with_options();
    builder.fapl().file_locking(false);
    builder.open(path).map_err(|e| {
        let msg = e.to_string();
        // HDF5 files start with this 8-byte signature (at offset 0 unless a
        // user block precedes it, which HDF5 itself then finds).
        let mut head = [0u8; 8];
        let n = std::fs::File::open(path)
            .and_then(|mut f| std::io::Read::read(&mut f, &mut head))
            .unwrap_or(0);
        if looks_truncated(&msg) || (n < 8 && b"\x89HDF\r\n\x1a\n".starts_with(&head[..n])) {
            anyhow!("{shown}: {TRUNCATED_HINT} (HDF5: {msg})")
        } else if &head != b"\x89HDF\r\n\x1a\n" {
            anyhow!("{shown}: not an HDF5 file (no HDF5 signature at the start)")
        } else {
            anyhow!("{shown}: {msg}")
        }
    })
}

/// Whether `group` holds a link called `name`; `name` may be a path
/// (`infos/qpos`), each part checked in turn.
pub fn has(group: &hdf5::Group, name: &str) -> bool {
    let mut prefix = String::new();
    for part in name.split('/').filter(|p| !p.is_empty()) {
        if !prefix.is_empty() {
            prefix.push('/');
        }
        prefix.push_str(part);
        if !group.link_exists(&prefix) {
            return false;
        }
    }
    !prefix.is_empty()
}

/// A dataset read as `f32`, with its shape.
pub struct Floats {
    /// Shape as stored.
    pub shape: Vec<usize>,
    /// Row-major values.
    pub data: Vec<f32>,
}

/// Opens dataset `name` of `group`; `what` names it in messages
/// (`file.hdf5: key 'actions'`).
pub fn dataset(group: &hdf5::Group, name: &str, what: &str) -> Result<hdf5::Dataset> {
    if !has(group, name) {
        bail!("{what}: missing");
    }
    group
        .dataset(name)
        .map_err(|e| h5_error(&format!("{what}: not a dataset"), e))
}

/// Fails, naming the dataset and its shape, when reading `ds` at
/// `bytes_per_value` would take more memory than the machine has: a file
/// of a few kilobytes can declare any shape, and a read allocates it all.
pub fn check_declared(ds: &hdf5::Dataset, what: &str, bytes_per_value: usize) -> Result<()> {
    let shape = ds.shape();
    let values = shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
    let bytes = values.map_or(f64::INFINITY, |v| v as f64 * bytes_per_value as f64);
    if let Some(total) = crate::runtime::memory_bytes()
        && bytes > total
    {
        bail!(
            "{what}: declares shape {shape:?} ({} values, {:.1} GiB to read), more than this \
             machine's {:.1} GiB of memory: the file is damaged or was not made for a machine \
             this size",
            values.map_or("too many".to_string(), |v| format!("{v:.3e}")),
            bytes / (1u64 << 30) as f64,
            total / (1u64 << 30) as f64
        );
    }
    Ok(())
}

/// Reads any numeric (or boolean) dataset as `f32` values.
pub fn read_floats(ds: &hdf5::Dataset, what: &str) -> Result<Floats> {
    // The widest read (8 bytes) plus the f32 copy.
    check_declared(ds, what, 12)?;
    let shape = ds.shape();
    let err = |e| h5_error(what, e);
    let dtype = ds.dtype().map_err(err)?;
    if is_float16(&dtype) {
        // HDF5 converts half floats to f32 on reading (the descriptor
        // has no 2-byte float).
        return Ok(Floats {
            shape,
            data: ds.read_raw::<f32>().map_err(err)?,
        });
    }
    let desc = dtype.to_descriptor().map_err(err)?;
    let data: Vec<f32> = match desc {
        TypeDescriptor::Float(FloatSize::U4) => ds.read_raw::<f32>().map_err(err)?,
        TypeDescriptor::Float(FloatSize::U8) => ds
            .read_raw::<f64>()
            .map_err(err)?
            .into_iter()
            .map(|x| x as f32)
            .collect(),
        TypeDescriptor::Integer(_) => ds
            .read_raw::<i64>()
            .map_err(err)?
            .into_iter()
            .map(|x| x as f32)
            .collect(),
        TypeDescriptor::Unsigned(_) => ds
            .read_raw::<u64>()
            .map_err(err)?
            .into_iter()
            .map(|x| x as f32)
            .collect(),
        TypeDescriptor::Boolean => ds
            .read_raw::<bool>()
            .map_err(err)?
            .into_iter()
            .map(|b| if b { 1.0 } else { 0.0 })
            .collect(),
        other => bail!("{what}: stored as {other}, expected numbers"),
    };
    Ok(Floats { shape, data })
}

/// Reads a flag dataset (h5py's bool enum, or any integer / float type
/// holding only 0 and 1: anything else is an error naming its row) as
/// booleans, with its shape.
pub fn read_flags(ds: &hdf5::Dataset, what: &str) -> Result<(Vec<usize>, Vec<bool>)> {
    let desc = ds
        .dtype()
        .and_then(|t| t.to_descriptor())
        .map_err(|e| h5_error(what, e))?;
    if desc == TypeDescriptor::Boolean {
        check_declared(ds, what, 1)?;
        let v = ds.read_raw::<bool>().map_err(|e| h5_error(what, e))?;
        return Ok((ds.shape(), v));
    }
    let f = read_floats(ds, what)?;
    if let Some(i) = f.data.iter().position(|&x| x != 0.0 && x != 1.0) {
        bail!(
            "{what}: row {i} is {}, expected a 0/1 flag (or bool)",
            f.data[i]
        );
    }
    Ok((f.shape, f.data.into_iter().map(|x| x == 1.0).collect()))
}

/// Reads a rank-1 (`(n,)` or `(n, 1)`) numeric dataset.
pub fn read_column(group: &hdf5::Group, name: &str, what: &str) -> Result<Vec<f32>> {
    let f = read_floats(&dataset(group, name, what)?, what)?;
    match f.shape.as_slice() {
        [_] | [_, 1] => Ok(f.data),
        s => bail!("{what}: shape {s:?}, expected (n,)"),
    }
}

/// Reads a rank-1 flag dataset.
pub fn read_flag_column(group: &hdf5::Group, name: &str, what: &str) -> Result<Vec<bool>> {
    let (shape, v) = read_flags(&dataset(group, name, what)?, what)?;
    match shape.as_slice() {
        [_] | [_, 1] => Ok(v),
        s => bail!("{what}: shape {s:?}, expected (n,)"),
    }
}

/// Reads a rank-2 `(rows, cols)` numeric dataset (a rank-1 one counts as
/// one column); returns `(cols, data)`.
pub fn read_matrix(group: &hdf5::Group, name: &str, what: &str) -> Result<(usize, Vec<f32>)> {
    let f = read_floats(&dataset(group, name, what)?, what)?;
    match f.shape.as_slice() {
        [_] => Ok((1, f.data)),
        [_, c] => Ok((*c, f.data)),
        s => bail!("{what}: shape {s:?}, expected (rows, columns)"),
    }
}

/// Whether `t` is a 2-byte float (numpy's float16, as h5py stores it).
fn is_float16(t: &hdf5::Datatype) -> bool {
    t.size() == 2 && t.to_descriptor().is_err() && t.conv_to::<f32>().is_some()
}

/// A short `dtype shape` description of a dataset for `dataset info`.
pub fn describe(ds: &hdf5::Dataset) -> String {
    let dtype = match ds.dtype().and_then(|t| t.to_descriptor()) {
        Ok(TypeDescriptor::Float(FloatSize::U4)) => "float32".to_string(),
        Ok(TypeDescriptor::Float(FloatSize::U8)) => "float64".to_string(),
        Ok(TypeDescriptor::Boolean) => "bool".to_string(),
        Ok(TypeDescriptor::VarLenUnicode | TypeDescriptor::VarLenAscii) => "string".to_string(),
        Ok(d) => d.to_string(),
        Err(_) if ds.dtype().is_ok_and(|t| is_float16(&t)) => "float16".to_string(),
        Err(_) => "?".to_string(),
    };
    format!("{dtype} {:?}", ds.shape())
}
