//! Checkpoint storage: a small binary archive for large arrays (replay buffers), JSON for
//! everything else, and an atomic swap of the whole checkpoint folder.
//!
//! Archive layout (little-endian): the magic `DRLARCH1`, a u64 header length, a JSON header
//! `{"meta": {..}, "sections": [{"name", "dtype", "len"}, ..]}`, the sections' raw values in
//! order, and a trailing u64 FNV-1a hash of every byte before it. A truncated or corrupted
//! file is rejected with a message naming the file, never half-loaded. Raw IEEE bytes make
//! the round trip bit-exact (JSON would be too, but 10× larger for a million transitions).

use std::fs;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::error::RlError;

const MAGIC: &[u8; 8] = b"DRLARCH1";

#[derive(Serialize, Deserialize)]
struct SectionHeader {
    name: String,
    dtype: String,
    len: usize,
}

#[derive(Serialize, Deserialize)]
struct Header {
    meta: Value,
    sections: Vec<SectionHeader>,
}

enum Section {
    F32(Vec<f32>),
    F64(Vec<f64>),
    U8(Vec<u8>),
    U16(Vec<u16>),
    U64(Vec<u64>),
}

impl Section {
    fn len(&self) -> usize {
        match self {
            Section::F32(v) => v.len(),
            Section::F64(v) => v.len(),
            Section::U8(v) => v.len(),
            Section::U16(v) => v.len(),
            Section::U64(v) => v.len(),
        }
    }
    fn dtype(&self) -> &'static str {
        match self {
            Section::F32(_) => "f32",
            Section::F64(_) => "f64",
            Section::U8(_) => "u8",
            Section::U16(_) => "u16",
            Section::U64(_) => "u64",
        }
    }
    fn write(&self, out: &mut Vec<u8>) {
        match self {
            Section::F32(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
            Section::F64(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
            Section::U8(v) => out.extend_from_slice(v),
            Section::U16(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
            Section::U64(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
        }
    }
    fn read(dtype: &str, raw: &[u8]) -> Section {
        match dtype {
            "f32" => Section::F32(
                raw.chunks_exact(4)
                    .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                    .collect(),
            ),
            "f64" => Section::F64(
                raw.chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
                    .collect(),
            ),
            "u8" => Section::U8(raw.to_vec()),
            "u16" => Section::U16(
                raw.chunks_exact(2)
                    .map(|c| u16::from_le_bytes(c.try_into().unwrap()))
                    .collect(),
            ),
            _ => Section::U64(
                raw.chunks_exact(8)
                    .map(|c| u64::from_le_bytes(c.try_into().unwrap()))
                    .collect(),
            ),
        }
    }
}

/// Named arrays plus a JSON `meta` value, written and read as one file.
#[derive(Default)]
pub struct Archive {
    /// Free-form JSON metadata written in the header (configs, counters, shapes).
    pub meta: Value,
    sections: Vec<(String, Section)>,
    /// The file it was read from (for messages).
    path: String,
}

fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

impl Archive {
    /// An archive with metadata `meta` and no sections yet.
    pub fn new(meta: Value) -> Self {
        Archive {
            meta,
            ..Default::default()
        }
    }
    /// Appends the f32 section `name` (sections keep the order they were put in).
    pub fn put_f32(&mut self, name: &str, values: &[f32]) {
        self.sections
            .push((name.into(), Section::F32(values.to_vec())));
    }
    /// Appends the f64 section `name`.
    pub fn put_f64(&mut self, name: &str, values: &[f64]) {
        self.sections
            .push((name.into(), Section::F64(values.to_vec())));
    }
    /// Appends the u8 section `name`.
    pub fn put_u8(&mut self, name: &str, values: &[u8]) {
        self.sections
            .push((name.into(), Section::U8(values.to_vec())));
    }
    /// Appends the u16 section `name`.
    pub fn put_u16(&mut self, name: &str, values: &[u16]) {
        self.sections
            .push((name.into(), Section::U16(values.to_vec())));
    }
    /// Appends the u64 section `name`.
    pub fn put_u64(&mut self, name: &str, values: &[u64]) {
        self.sections
            .push((name.into(), Section::U64(values.to_vec())));
    }

    fn corrupt(&self, message: impl Into<String>) -> RlError {
        RlError::Checkpoint {
            path: self.path.clone(),
            message: message.into(),
        }
    }

    fn take(&mut self, name: &str, len: usize) -> Result<Section, RlError> {
        let Some(k) = self.sections.iter().position(|(n, _)| n == name) else {
            return Err(self.corrupt(format!("section `{name}` is missing")));
        };
        let (_, section) = self.sections.remove(k);
        let found = section.len();
        if found != len {
            return Err(self.corrupt(format!(
                "section `{name}` holds {found} values, expected {len}"
            )));
        }
        Ok(section)
    }
    /// The f32 section `name`, which must hold exactly `len` values.
    pub fn take_f32(&mut self, name: &str, len: usize) -> Result<Vec<f32>, RlError> {
        match self.take(name, len)? {
            Section::F32(v) => Ok(v),
            other => Err(self.wrong_type(name, other.dtype(), "f32")),
        }
    }
    /// The f64 section `name`, which must hold exactly `len` values; removes it from the archive.
    pub fn take_f64(&mut self, name: &str, len: usize) -> Result<Vec<f64>, RlError> {
        match self.take(name, len)? {
            Section::F64(v) => Ok(v),
            other => Err(self.wrong_type(name, other.dtype(), "f64")),
        }
    }
    /// The u8 section `name`, which must hold exactly `len` values; removes it from the archive.
    pub fn take_u8(&mut self, name: &str, len: usize) -> Result<Vec<u8>, RlError> {
        match self.take(name, len)? {
            Section::U8(v) => Ok(v),
            other => Err(self.wrong_type(name, other.dtype(), "u8")),
        }
    }
    /// The u16 section `name`, which must hold exactly `len` values; removes it from the archive.
    pub fn take_u16(&mut self, name: &str, len: usize) -> Result<Vec<u16>, RlError> {
        match self.take(name, len)? {
            Section::U16(v) => Ok(v),
            other => Err(self.wrong_type(name, other.dtype(), "u16")),
        }
    }
    /// The u64 section `name`, which must hold exactly `len` values; removes it from the archive.
    pub fn take_u64(&mut self, name: &str, len: usize) -> Result<Vec<u64>, RlError> {
        match self.take(name, len)? {
            Section::U64(v) => Ok(v),
            other => Err(self.wrong_type(name, other.dtype(), "u64")),
        }
    }
    fn wrong_type(&self, name: &str, found: &str, wanted: &str) -> RlError {
        self.corrupt(format!("section `{name}` is {found}, expected {wanted}"))
    }
    /// A field of `meta`, deserialised.
    pub fn meta_field<T: for<'de> Deserialize<'de>>(&self, key: &str) -> Result<T, RlError> {
        let v = self
            .meta
            .get(key)
            .ok_or_else(|| self.corrupt(format!("header field `{key}` is missing")))?;
        serde_json::from_value(v.clone())
            .map_err(|e| self.corrupt(format!("header field `{key}`: {e}")))
    }

    /// The archive as file bytes: magic, header length, JSON header, sections, FNV-1a hash
    /// (the layout of the module docs).
    pub fn to_bytes(&self) -> Vec<u8> {
        let header = Header {
            meta: self.meta.clone(),
            sections: self
                .sections
                .iter()
                .map(|(name, s)| SectionHeader {
                    name: name.clone(),
                    dtype: s.dtype().into(),
                    len: s.len(),
                })
                .collect(),
        };
        let header = serde_json::to_vec(&header).expect("a JSON value always serialises");
        let mut out = Vec::with_capacity(header.len() + 32);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&(header.len() as u64).to_le_bytes());
        out.extend_from_slice(&header);
        for (_, s) in &self.sections {
            s.write(&mut out);
        }
        let hash = fnv1a(&out);
        out.extend_from_slice(&hash.to_le_bytes());
        out
    }

    /// Parses bytes written by [`Archive::to_bytes`], checking the magic, the hash, the header
    /// and every section's extent; `path` names the file in errors ([`RlError::Checkpoint`]).
    pub fn from_bytes(bytes: &[u8], path: &str) -> Result<Self, RlError> {
        let err = |m: &str| RlError::Checkpoint {
            path: path.into(),
            message: m.into(),
        };
        if bytes.len() < 24 || &bytes[..8] != MAGIC {
            return Err(err("not a delayrl archive (bad magic or too short)"));
        }
        let (body, tail) = bytes.split_at(bytes.len() - 8);
        if fnv1a(body) != u64::from_le_bytes(tail.try_into().unwrap()) {
            return Err(err("checksum mismatch: the file is truncated or corrupted"));
        }
        let hlen = u64::from_le_bytes(body[8..16].try_into().unwrap()) as usize;
        let header_bytes = body
            .get(16..16usize.saturating_add(hlen))
            .ok_or_else(|| err("header runs past the end of the file"))?;
        let header: Header = serde_json::from_slice(header_bytes)
            .map_err(|e| err(&format!("unreadable header: {e}")))?;
        let mut at = 16 + hlen;
        let mut sections = Vec::new();
        for s in header.sections {
            let width = match s.dtype.as_str() {
                "u8" => 1,
                "u16" => 2,
                "f32" => 4,
                "f64" | "u64" => 8,
                other => return Err(err(&format!("section `{}`: unknown dtype {other}", s.name))),
            };
            let end = s
                .len
                .checked_mul(width)
                .and_then(|n| n.checked_add(at))
                .filter(|&e| e <= body.len())
                .ok_or_else(|| err(&format!("section `{}` runs past the end", s.name)))?;
            let section = Section::read(&s.dtype, &body[at..end]);
            sections.push((s.name, section));
            at = end;
        }
        if at != body.len() {
            return Err(err("trailing bytes after the last section"));
        }
        Ok(Archive {
            meta: header.meta,
            sections,
            path: path.into(),
        })
    }

    /// Writes the archive to `path` atomically (a temporary file renamed over it).
    pub fn save(&self, path: &Path) -> Result<(), RlError> {
        nn::serialize::write_atomic(path, &self.to_bytes()).map_err(RlError::from)
    }
    /// Reads and checks an archive written by [`Archive::save`].
    pub fn load(path: &Path) -> Result<Self, RlError> {
        let bytes = fs::read(path).map_err(|e| RlError::io(path, e))?;
        Archive::from_bytes(&bytes, &path.display().to_string())
    }
}

/// Saves JSON atomically (serde errors and IO errors as `RlError`).
pub fn save_json<S: Serialize>(value: &S, path: &Path) -> Result<(), RlError> {
    nn::serialize::save_json(value, path).map_err(RlError::from)
}
/// Reads a JSON file into `D` (serde errors and IO errors as `RlError`, naming the file).
pub fn load_json<D: for<'de> Deserialize<'de>>(path: &Path) -> Result<D, RlError> {
    nn::serialize::load_json(path).map_err(RlError::from)
}
/// Reads a learner's JSON state from `path` and refuses it, naming the file, when `mismatch`
/// says why it does not fit this run (other table sizes, other settings).
pub fn load_json_checked<D: for<'de> Deserialize<'de>>(
    path: &Path,
    mismatch: impl FnOnce(&D) -> Option<String>,
) -> Result<D, RlError> {
    let state = load_json(path)?;
    match mismatch(&state) {
        None => Ok(state),
        Some(message) => Err(RlError::Checkpoint {
            path: path.display().to_string(),
            message,
        }),
    }
}

/// Writes a checkpoint folder atomically: `write` fills a fresh temporary folder next to
/// `dir`, which then replaces `dir` (the previous checkpoint is kept as `<dir>.old` until
/// the swap is done, and `resolve` falls back to it if a crash interrupted the swap).
pub fn write_dir_atomic(
    dir: &Path,
    write: impl FnOnce(&Path) -> Result<(), RlError>,
) -> Result<(), RlError> {
    let tmp = sibling(dir, &format!("tmp{}", std::process::id()));
    let old = sibling(dir, "old");
    let _ = fs::remove_dir_all(&tmp);
    fs::create_dir_all(&tmp).map_err(|e| RlError::io(&tmp, e))?;
    if let Err(e) = write(&tmp) {
        let _ = fs::remove_dir_all(&tmp);
        return Err(e);
    }
    if dir.exists() {
        let _ = fs::remove_dir_all(&old);
        fs::rename(dir, &old).map_err(|e| RlError::io(dir, e))?;
    }
    fs::rename(&tmp, dir).map_err(|e| RlError::io(dir, e))?;
    let _ = fs::remove_dir_all(&old);
    Ok(())
}

/// The checkpoint folder to read: `dir`, or `<dir>.old` if a swap was interrupted.
pub fn resolve(dir: &Path) -> Option<PathBuf> {
    if dir.is_dir() {
        return Some(dir.to_path_buf());
    }
    let old = sibling(dir, "old");
    old.is_dir().then_some(old)
}

fn sibling(dir: &Path, suffix: &str) -> PathBuf {
    let name = dir
        .file_name()
        .map_or("checkpoint".into(), |n| n.to_string_lossy().into_owned());
    dir.with_file_name(format!("{name}.{suffix}"))
}
