//! TensorBoard event files, written from scratch: the scalars of a run's `metrics.jsonl` in
//! the format TensorBoard (and every tool that reads its logs) loads, so a sweep's run
//! folders overlay in one TensorBoard as CleanRL's and Stable-Baselines3's runs do.
//!
//! # The format
//!
//! An event file is a sequence of TFRecords: `u64` little-endian length, `u32` masked
//! CRC-32C of those 8 length bytes, the data, `u32` masked CRC-32C of the data. CRC-32C is
//! Castagnoli's polynomial (reflected, 0x82F63B78); the mask is
//! `((crc >> 15) | (crc << 17)) + 0xa282ead8`, wrapping. Each record's data is a protobuf
//! `Event`, hand-encoded here (only the fields used):
//!
//! ```text
//! message Event   { double wall_time = 1; int64 step = 2; string file_version = 3; Summary summary = 5; }
//! message Summary { repeated Value value = 1; }
//! message Value   { string tag = 1; float simple_value = 2; }
//! ```
//!
//! The first record is `file_version = "brain.Event:2"`: with version 2, TensorBoard purges
//! data only on a logged restart, never because a step goes backwards between tags. Every
//! later record is one `Summary` of `simple_value` scalars at one step. The file is named
//! `events.out.tfevents.<unix seconds>.<hostname>` (TensorBoard picks files by the
//! `events.out.tfevents` prefix; `delayrl` stands in for a host name it cannot read).
//!
//! # In a run folder
//!
//! With `[log] tensorboard = true` (`train --tensorboard`, `reproduce --tensorboard`),
//! `run::execute` writes `<run folder>/tensorboard/`, one event file per run folder, which is
//! what TensorBoard shows as one run (`tensorboard --logdir` of a sweep's parent folder
//! overlays them). The tags, one per scalar of `metrics.jsonl`, at its `step`:
//!
//! | `metrics.jsonl` record | tags |
//! |---|---|
//! | `"kind": "episode"` (a training episode ended) | `episode/return`, `episode/length` |
//! | `"kind": "eval"` (an evaluation) | `eval/mean`, `eval/median`, `eval/std`, `eval/min`, `eval/max` |
//! | its `updates` (the learner's metrics' means since the last evaluation) | `train/<name>`, e.g. `train/loss`, `train/mean_q`, `train/alpha`, `train/epsilon` |
//!
//! The episode counter and an evaluation's per-episode `returns` stay in `metrics.jsonl`
//! only. Values are `f32` (TensorBoard's `simple_value`): the `f32` rounding of the logged
//! `f64`. The writer buffers, and flushes after every evaluation, so a live TensorBoard
//! follows the run evaluation by evaluation.
//!
//! # Resume
//!
//! `--resume` truncates `metrics.jsonl` back to the checkpoint's step (a killed run's log
//! may run past its last checkpoint). The event file would then hold orphaned steps, and the
//! resumed run would write them a second time: duplicates, which TensorBoard shows as a
//! zig-zag. So on resume the event file is regenerated from the kept `metrics.jsonl`
//! records, written atomically (temporary file, then rename) under its old name, and
//! appended to from there. `metrics.jsonl` is the run's record of truth and the event file
//! a view of it; regenerating (rather than cutting the old file at the checkpoint's step)
//! also gives the right file when the old one is missing, damaged or was never written (a
//! run resumed with `--tensorboard` that did not have it). `metrics.jsonl` has no wall-clock
//! fields, so each regenerated event takes its wall time from the old file's event of the
//! same step and first tag where there is one (TensorBoard's relative and wall-time axes
//! then survive a resume), and the current time otherwise. A resumed run's event file holds
//! the same (tag, step, value) triples as an uninterrupted one's; only wall times differ.
//! TensorBoard's own remedy, a `SessionLog { status: START }` event at the restart step that
//! tells its reader to drop the later steps, is not used: the orphans would stay in the
//! file for every reader that does not implement that purge, and the file would no longer
//! be a plain view of `metrics.jsonl`.

use std::collections::{HashMap, VecDeque};
use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::RlError;

/// The prefix TensorBoard recognises event files by.
pub const FILE_PREFIX: &str = "events.out.tfevents";

/// The `file_version` of the first record.
pub const FILE_VERSION: &str = "brain.Event:2";

/// CRC-32C's table (Castagnoli, reflected polynomial 0x82F63B78), built at compile time.
const CRC_TABLE: [u32; 256] = {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                (c >> 1) ^ 0x82F6_3B78
            } else {
                c >> 1
            };
            k += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
};

/// CRC-32C (Castagnoli) of `data`.
pub fn crc32c(data: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in data {
        c = CRC_TABLE[((c ^ b as u32) & 0xff) as usize] ^ (c >> 8);
    }
    !c
}

/// TFRecord's masked CRC-32C of `data`: `((crc >> 15) | (crc << 17)) + 0xa282ead8`.
pub fn masked_crc32c(data: &[u8]) -> u32 {
    let c = crc32c(data);
    c.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// Appends `data` to `out` framed as a TFRecord.
pub fn frame_record(data: &[u8], out: &mut Vec<u8>) {
    let len = (data.len() as u64).to_le_bytes();
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc32c(&len).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc32c(data).to_le_bytes());
}

/// Scalars logged at one step.
#[derive(Clone, Debug, PartialEq)]
pub struct ScalarEvent {
    /// Seconds since the Unix epoch.
    pub wall_time: f64,
    /// The run's step (env steps; gradient steps offline).
    pub step: u64,
    /// (tag, value) pairs.
    pub values: Vec<(String, f32)>,
}

// protobuf wire types
const VARINT: u64 = 0;
const FIXED64: u64 = 1;
const LEN: u64 = 2;
const FIXED32: u64 = 5;

fn put_varint(mut v: u64, out: &mut Vec<u8>) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn put_key(field: u64, wire: u64, out: &mut Vec<u8>) {
    put_varint((field << 3) | wire, out);
}

fn put_bytes(field: u64, bytes: &[u8], out: &mut Vec<u8>) {
    put_key(field, LEN, out);
    put_varint(bytes.len() as u64, out);
    out.extend_from_slice(bytes);
}

fn event_head(wall_time: f64, step: u64, out: &mut Vec<u8>) {
    put_key(1, FIXED64, out);
    out.extend_from_slice(&wall_time.to_le_bytes());
    put_key(2, VARINT, out);
    put_varint(step, out);
}

/// The protobuf `Event` of `event`: its wall time, step, and a `Summary` of its scalars.
pub fn encode_event(event: &ScalarEvent) -> Vec<u8> {
    let mut summary = Vec::new();
    for (tag, value) in &event.values {
        let mut v = Vec::new();
        put_bytes(1, tag.as_bytes(), &mut v);
        put_key(2, FIXED32, &mut v);
        v.extend_from_slice(&value.to_le_bytes());
        put_bytes(1, &v, &mut summary);
    }
    let mut out = Vec::new();
    event_head(event.wall_time, event.step, &mut out);
    put_bytes(5, &summary, &mut out);
    out
}

/// The protobuf `Event` that opens a file: `file_version = "brain.Event:2"`, step 0.
pub fn encode_file_version(wall_time: f64) -> Vec<u8> {
    let mut out = Vec::new();
    event_head(wall_time, 0, &mut out);
    put_bytes(3, FILE_VERSION.as_bytes(), &mut out);
    out
}

/// What [`parse`] reads back from an event file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EventLog {
    /// The wall time of the `file_version` record, if there is one.
    pub start_wall_time: Option<f64>,
    /// The scalar events, in file order.
    pub events: Vec<ScalarEvent>,
}

/// A protobuf reader over one message's bytes: `None` on malformed input.
struct Fields<'a> {
    bytes: &'a [u8],
}

enum Field<'a> {
    Varint(u64),
    Fixed64([u8; 8]),
    Fixed32([u8; 4]),
    Bytes(&'a [u8]),
}

impl<'a> Fields<'a> {
    fn varint(&mut self) -> Option<u64> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let (&b, rest) = self.bytes.split_first()?;
            self.bytes = rest;
            v |= ((b & 0x7f) as u64) << shift;
            if b < 0x80 {
                return Some(v);
            }
        }
        None
    }
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        if self.bytes.len() < n {
            return None;
        }
        let (a, b) = self.bytes.split_at(n);
        self.bytes = b;
        Some(a)
    }
    /// The next (field number, value), `Some(None)` at the end.
    fn next_field(&mut self) -> Option<Option<(u64, Field<'a>)>> {
        if self.bytes.is_empty() {
            return Some(None);
        }
        let key = self.varint()?;
        let field = match key & 7 {
            VARINT => Field::Varint(self.varint()?),
            FIXED64 => Field::Fixed64(self.take(8)?.try_into().ok()?),
            FIXED32 => Field::Fixed32(self.take(4)?.try_into().ok()?),
            LEN => {
                let n = usize::try_from(self.varint()?).ok()?;
                Field::Bytes(self.take(n)?)
            }
            _ => return None,
        };
        Some(Some((key >> 3, field)))
    }
}

/// (tag, value) of a `Summary.Value`; values that are not `simple_value` are skipped.
fn decode_value(bytes: &[u8]) -> Option<Option<(String, f32)>> {
    let mut f = Fields { bytes };
    let (mut tag, mut value) = (None, None);
    while let Some((n, field)) = f.next_field()? {
        match (n, field) {
            (1, Field::Bytes(b)) => tag = Some(String::from_utf8_lossy(b).into_owned()),
            (2, Field::Fixed32(b)) => value = Some(f32::from_le_bytes(b)),
            _ => {}
        }
    }
    Some(tag.zip(value))
}

/// One `Event`: (wall time, step, file version, scalars).
#[allow(clippy::type_complexity)]
fn decode_event(bytes: &[u8]) -> Option<(f64, u64, Option<String>, Vec<(String, f32)>)> {
    let mut f = Fields { bytes };
    let (mut wall, mut step, mut version, mut values) = (0.0, 0u64, None, Vec::new());
    while let Some((n, field)) = f.next_field()? {
        match (n, field) {
            (1, Field::Fixed64(b)) => wall = f64::from_le_bytes(b),
            (2, Field::Varint(v)) => step = v,
            (3, Field::Bytes(b)) => version = Some(String::from_utf8_lossy(b).into_owned()),
            (5, Field::Bytes(b)) => {
                let mut s = Fields { bytes: b };
                while let Some((n, field)) = s.next_field()? {
                    if let (1, Field::Bytes(v)) = (n, field)
                        && let Some(tv) = decode_value(v)?
                    {
                        values.push(tv);
                    }
                }
            }
            _ => {}
        }
    }
    Some((wall, step, version, values))
}

/// The events of an event file's bytes, up to the first record that is cut short or fails
/// its checksums (the tail a killed process leaves).
pub fn parse(bytes: &[u8]) -> EventLog {
    let mut log = EventLog::default();
    let mut rest = bytes;
    while rest.len() >= 12 {
        let (len_bytes, tail) = rest.split_at(8);
        let len_crc = u32::from_le_bytes(tail[..4].try_into().expect("4 bytes"));
        if masked_crc32c(len_bytes) != len_crc {
            break;
        }
        let len = u64::from_le_bytes(len_bytes.try_into().expect("8 bytes"));
        let tail = &tail[4..];
        let Some(len) = usize::try_from(len)
            .ok()
            .filter(|&n| n <= tail.len().saturating_sub(4))
        else {
            break;
        };
        let (data, tail) = tail.split_at(len);
        let crc = u32::from_le_bytes(tail[..4].try_into().expect("4 bytes"));
        if masked_crc32c(data) != crc {
            break;
        }
        rest = &tail[4..];
        let Some((wall_time, step, version, values)) = decode_event(data) else {
            break;
        };
        if version.is_some() {
            log.start_wall_time.get_or_insert(wall_time);
        } else if !values.is_empty() {
            log.events.push(ScalarEvent {
                wall_time,
                step,
                values,
            });
        }
    }
    log
}

fn now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// This machine's host name, as a file-name part (`delayrl` when it cannot be read).
fn hostname() -> String {
    let name = ["/proc/sys/kernel/hostname", "/etc/hostname"]
        .iter()
        .find_map(|p| fs::read_to_string(p).ok())
        .unwrap_or_default();
    let clean: String = name
        .trim()
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        .collect();
    if clean.is_empty() {
        "delayrl".into()
    } else {
        clean
    }
}

/// The event files in `dir`, by name (temporaries of interrupted writes, which start with a
/// dot, are not among them).
fn event_files(dir: &Path) -> Result<Vec<PathBuf>, RlError> {
    let mut files: Vec<PathBuf> = fs::read_dir(dir)
        .map_err(|e| RlError::io(dir, e))?
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().starts_with(FILE_PREFIX))
        .map(|e| e.path())
        .collect();
    files.sort();
    Ok(files)
}

/// The event file of one run folder, appended to as the run logs.
pub struct EventWriter {
    path: PathBuf,
    file: BufWriter<fs::File>,
}

impl EventWriter {
    /// Opens the event file in `dir` (created if missing), rewritten atomically to hold the
    /// `file_version` record and then exactly `history` — the (step, scalars) a resumed run
    /// keeps, empty for a new run — and ready to append. An event file already there (of
    /// several, the one holding the most events) keeps its name and lends its wall times to
    /// the events of `history` it holds (matched by step and first tag); any other event
    /// files in `dir` are removed, so the folder stays one run.
    pub fn open(dir: &Path, history: &[(u64, Vec<(String, f32)>)]) -> Result<Self, RlError> {
        fs::create_dir_all(dir).map_err(|e| RlError::io(dir, e))?;
        // the file kept is the one holding the most events (there is one, unless someone
        // copied files in)
        let mut old: Option<(PathBuf, EventLog)> = None;
        let existing = event_files(dir)?;
        for p in &existing {
            let log = parse(&fs::read(p).map_err(|e| RlError::io(p, e))?);
            if old
                .as_ref()
                .is_none_or(|o| log.events.len() > o.1.events.len())
            {
                old = Some((p.clone(), log));
            }
        }
        let (kept, old) = old.unzip();
        let old = old.unwrap_or_default();
        let start = old.start_wall_time.unwrap_or_else(now);
        let path = kept.unwrap_or_else(|| {
            dir.join(format!(
                "{FILE_PREFIX}.{}.{}",
                start.floor() as u64,
                hostname()
            ))
        });
        let mut times: HashMap<(u64, String), VecDeque<f64>> = HashMap::new();
        for e in &old.events {
            times
                .entry((e.step, e.values[0].0.clone()))
                .or_default()
                .push_back(e.wall_time);
        }
        let mut bytes = Vec::new();
        frame_record(&encode_file_version(start), &mut bytes);
        for (step, values) in history.iter().filter(|h| !h.1.is_empty()) {
            let wall_time = times
                .get_mut(&(*step, values[0].0.clone()))
                .and_then(VecDeque::pop_front)
                .unwrap_or_else(now);
            let event = ScalarEvent {
                wall_time,
                step: *step,
                values: values.clone(),
            };
            frame_record(&encode_event(&event), &mut bytes);
        }
        nn::write_atomic(&path, &bytes)?;
        for other in existing.iter().filter(|p| **p != path) {
            fs::remove_file(other).map_err(|e| RlError::io(other, e))?;
        }
        let file = fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(|e| RlError::io(&path, e))?;
        Ok(EventWriter {
            path,
            file: BufWriter::new(file),
        })
    }

    /// The event file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends `values` at `step`, stamped with the current time (buffered: see `flush`).
    pub fn write(&mut self, step: u64, values: Vec<(String, f32)>) -> Result<(), RlError> {
        if values.is_empty() {
            return Ok(());
        }
        let mut bytes = Vec::new();
        let event = ScalarEvent {
            wall_time: now(),
            step,
            values,
        };
        frame_record(&encode_event(&event), &mut bytes);
        self.file
            .write_all(&bytes)
            .map_err(|e| RlError::io(&self.path, e))
    }

    /// Writes the buffered events to the file, for a TensorBoard reading it live.
    pub fn flush(&mut self) -> Result<(), RlError> {
        self.file.flush().map_err(|e| RlError::io(&self.path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_of_the_check_string() {
        // the standard check value of CRC-32C (RFC 3720, B.4)
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(crc32c(b""), 0);
        // RFC 3720's test vector: 32 bytes of zeros
        assert_eq!(crc32c(&[0u8; 32]), 0x8A91_36AA);
    }

    #[test]
    #[allow(clippy::manual_rotate)] // the formula as TFRecord's spec writes it
    fn masked_crc_is_tensorflows() {
        // ((0xE3069283 >> 15) | (0xE3069283 << 17)) + 0xa282ead8, by hand:
        // rotate right 15 = 0x2507C60D, + 0xA282EAD8 = 0xC78AB0E5
        assert_eq!(masked_crc32c(b"123456789"), 0xC78A_B0E5);
        // an empty record's length field (8 zero bytes), as every TFRecord writer frames it
        let c = crc32c(&[0u8; 8]);
        assert_eq!(
            masked_crc32c(&[0u8; 8]),
            ((c >> 15) | (c << 17)).wrapping_add(0xa282_ead8)
        );
    }

    #[test]
    fn varints_encode_as_protobuf_does() {
        let enc = |v: u64| {
            let mut out = Vec::new();
            put_varint(v, &mut out);
            out
        };
        assert_eq!(enc(0), [0x00]);
        assert_eq!(enc(1), [0x01]);
        assert_eq!(enc(127), [0x7f]);
        assert_eq!(enc(128), [0x80, 0x01]);
        assert_eq!(enc(150), [0x96, 0x01]); // the protobuf docs' example
        assert_eq!(enc(300), [0xac, 0x02]);
        assert_eq!(enc(u64::MAX).len(), 10);
        for v in [0, 1, 127, 128, 150, 16_384, 1 << 35, u64::MAX] {
            let bytes = enc(v);
            assert_eq!(Fields { bytes: &bytes }.varint(), Some(v));
        }
    }

    #[test]
    fn an_event_encodes_field_by_field() {
        let e = ScalarEvent {
            wall_time: 1.5,
            step: 300,
            values: vec![("a".into(), 2.0)],
        };
        let mut want = vec![0x09];
        want.extend_from_slice(&1.5f64.to_le_bytes());
        want.extend_from_slice(&[0x10, 0xac, 0x02]); // step 300
        // summary (field 5, 10 bytes) { value (field 1, 8 bytes) { tag "a", simple_value 2.0 } }
        want.extend_from_slice(&[0x2a, 10, 0x0a, 8, 0x0a, 1, b'a', 0x15]);
        want.extend_from_slice(&2.0f32.to_le_bytes());
        assert_eq!(encode_event(&e), want);
    }

    #[test]
    fn files_parse_back_and_a_cut_tail_is_dropped() {
        let events: Vec<ScalarEvent> = (0..5)
            .map(|k| ScalarEvent {
                wall_time: 1e9 + k as f64,
                step: 1000 * k,
                values: vec![
                    ("eval/mean".into(), -123.25 * k as f32),
                    ("train/loss".into(), 0.5),
                ],
            })
            .collect();
        let mut bytes = Vec::new();
        frame_record(&encode_file_version(7.0), &mut bytes);
        for e in &events {
            frame_record(&encode_event(e), &mut bytes);
        }
        let log = parse(&bytes);
        assert_eq!(log.start_wall_time, Some(7.0));
        assert_eq!(log.events, events);
        // a record cut short, or one with a bad checksum, ends the file there
        assert_eq!(parse(&bytes[..bytes.len() - 3]).events, events[..4]);
        let mut bad = bytes.clone();
        let n = bad.len();
        bad[n - 6] ^= 1;
        assert_eq!(parse(&bad).events, events[..4]);
    }

    #[test]
    fn reopening_keeps_the_name_and_the_wall_times_of_the_history() {
        let dir = std::env::temp_dir().join(format!("delayrl_tb_unit_{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let row = |step: u64, v: f32| (step, vec![("episode/return".to_string(), v)]);
        let mut w = EventWriter::open(&dir, &[]).unwrap();
        let first = w.path().to_path_buf();
        assert!(
            first
                .file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("events.out.tfevents.")
        );
        for k in 1..=4 {
            w.write(k * 10, row(k * 10, k as f32).1).unwrap();
        }
        w.flush().unwrap();
        drop(w);
        let before = parse(&fs::read(&first).unwrap());
        // a stray second file is removed; the history keeps steps 10 and 20
        fs::write(dir.join(format!("{FILE_PREFIX}.1.other")), b"").unwrap();
        let w = EventWriter::open(&dir, &[row(10, 1.0), row(20, 2.0)]).unwrap();
        assert_eq!(w.path(), first);
        drop(w);
        assert_eq!(event_files(&dir).unwrap(), std::slice::from_ref(&first));
        let after = parse(&fs::read(&first).unwrap());
        assert_eq!(after.start_wall_time, before.start_wall_time);
        assert_eq!(after.events, before.events[..2]);
        fs::remove_dir_all(&dir).unwrap();
    }
}
