//! The journal of a run: what it was asked (a header) and each wave of
//! completed blocks, appended and synced to disk as the run goes, so that a
//! killed run can resume from what it finished and shard runs can be merged.
//!
//! The file is a sequence of frames: a 4-byte little-endian payload length, a
//! 4-byte little-endian CRC-32 of the payload, and the payload (CBOR, which
//! keeps every `f64` exactly, infinities included). The first frame is the
//! [`JournalHeader`], each later one a [`Wave`]. An incomplete or damaged
//! last frame is what a kill during a write leaves, and is dropped (and cut
//! off before the next append); a damaged frame before the last one is an
//! error.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{BlockRecord, Shard};
use crate::error::{Error, Result};

/// The journal's file name inside a run directory.
pub const JOURNAL_FILE: &str = "run.journal";

/// Version of the journal format: 2 records the run's [`RunConfig`] (1 held
/// the command line's arguments).
///
/// [`RunConfig`]: crate::run::RunConfig
const FORMAT: u32 = 2;

/// Bytes before each payload: its length and its CRC-32.
const FRAME_HEAD: usize = 8;

/// What a run was asked: two journals describe the same run (to resume, or
/// as shards to merge) exactly when their headers agree but for the shard.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JournalHeader {
    /// Version of the journal format.
    pub format: u32,
    /// The run's config as a JSON object, with the fingerprints of its
    /// input files (`crate::run::RunConfig::fingerprint`).
    pub settings: String,
    /// The shard this run computes, if it is one.
    pub shard: Option<Shard>,
    /// Blocks of the whole run (every shard).
    pub block_count: usize,
    /// Estimates in the results file, for a run that scores saved poses.
    pub estimates_read: Option<usize>,
}

impl JournalHeader {
    /// A header of the current format.
    pub fn new(
        settings: String,
        shard: Option<Shard>,
        block_count: usize,
        estimates_read: Option<usize>,
    ) -> Self {
        JournalHeader {
            format: FORMAT,
            settings,
            shard,
            block_count,
            estimates_read,
        }
    }

    /// Why `other` is not the same run as `self` (shards aside), or `None`.
    pub fn difference(&self, other: &JournalHeader) -> Option<String> {
        if self.format != other.format {
            return Some(format!(
                "journal format {}, not {}",
                other.format, self.format
            ));
        }
        if self.settings != other.settings {
            return Some(settings_difference(&self.settings, &other.settings));
        }
        if self.block_count != other.block_count {
            return Some(format!(
                "{} blocks, not {}",
                other.block_count, self.block_count
            ));
        }
        if self.estimates_read != other.estimates_read {
            return Some("a different number of estimates".to_string());
        }
        None
    }
}

/// Names the first setting that differs between two settings objects
/// (nested settings by their dotted path, `backend.method.points`).
fn settings_difference(ours: &str, theirs: &str) -> String {
    let parse = |s: &str| serde_json::from_str::<serde_json::Value>(s).map(|v| flatten(&v));
    if let (Ok(a), Ok(b)) = (parse(ours), parse(theirs)) {
        for (key, value) in &a {
            let other = b.get(key).unwrap_or(&serde_json::Value::Null);
            if other != value {
                return format!("{key} {other}, not {value}");
            }
        }
        if let Some(key) = b.keys().find(|k| !a.contains_key(*k)) {
            return format!("a setting {key} this run does not have");
        }
    }
    "other settings".to_string()
}

/// The leaves of a JSON value by dotted path.
fn flatten(value: &serde_json::Value) -> BTreeMap<String, serde_json::Value> {
    fn walk(
        prefix: &str,
        value: &serde_json::Value,
        out: &mut BTreeMap<String, serde_json::Value>,
    ) {
        match value {
            serde_json::Value::Object(map) if !map.is_empty() => {
                for (key, v) in map {
                    let path = if prefix.is_empty() {
                        key.clone()
                    } else {
                        format!("{prefix}.{key}")
                    };
                    walk(&path, v, out);
                }
            }
            _ => {
                out.insert(prefix.to_string(), value.clone());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk("", value, &mut out);
    out
}

/// Blocks completed together, with the seconds they took.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Wave {
    /// Wall seconds of the wave (solving and scoring).
    pub seconds: f64,
    /// The completed blocks.
    pub blocks: Vec<BlockRecord>,
}

/// What a journal file holds.
#[derive(Clone, Debug, PartialEq)]
pub struct JournalContent {
    /// The header.
    pub header: JournalHeader,
    /// The complete waves, in order.
    pub waves: Vec<Wave>,
    /// Bytes of the file up to the end of the last complete frame.
    pub valid_len: u64,
}

/// Parses a journal (`path` names it in errors).
pub fn parse_journal(path: &Path, bytes: &[u8]) -> Result<JournalContent> {
    let mut frames = Vec::new();
    let mut at = 0usize;
    while at < bytes.len() {
        match frame_at(bytes, at) {
            Some((payload, end)) => {
                frames.push((at, payload));
                at = end;
            }
            // A torn last frame: what a kill during its write leaves.
            None if is_last_frame(bytes, at) => break,
            None => {
                return Err(Error::data(
                    path,
                    format!("journal is damaged at byte {at} (a frame fails its checksum)"),
                ));
            }
        }
    }
    let valid_len = at as u64;
    let mut frames = frames.into_iter();
    let (_, header) = frames
        .next()
        .ok_or_else(|| Error::data(path, "journal has no header (the run wrote nothing)"))?;
    let header: JournalHeader = ciborium::from_reader(header)
        .map_err(|e| Error::data(path, format!("journal header is malformed: {e}")))?;
    if header.format != FORMAT {
        return Err(Error::data(
            path,
            format!(
                "journal format {}, written by another version of posebench (this one reads format {FORMAT} only)",
                header.format
            ),
        ));
    }
    let waves = frames
        .map(|(offset, payload)| {
            ciborium::from_reader(payload).map_err(|e| {
                Error::data(
                    path,
                    format!("journal frame at byte {offset} is malformed: {e}"),
                )
            })
        })
        .collect::<Result<Vec<Wave>>>()?;
    Ok(JournalContent {
        header,
        waves,
        valid_len,
    })
}

/// The payload of the frame at `at` and where the frame ends, if the frame
/// is whole and its checksum holds.
fn frame_at(bytes: &[u8], at: usize) -> Option<(&[u8], usize)> {
    let head = bytes.get(at..at.checked_add(FRAME_HEAD)?)?;
    let len = u32::from_le_bytes(head[..4].try_into().ok()?) as usize;
    let crc = u32::from_le_bytes(head[4..].try_into().ok()?);
    let start = at + FRAME_HEAD;
    let payload = bytes.get(start..start.checked_add(len)?)?;
    (crc32fast::hash(payload) == crc).then_some((payload, start + len))
}

/// Whether the bytes from `at` can only be one torn frame: its declared
/// length runs past the end of the file, or it is the file's last frame.
fn is_last_frame(bytes: &[u8], at: usize) -> bool {
    let Some(head) = bytes.get(at..at + FRAME_HEAD) else {
        return true;
    };
    let len = u32::from_le_bytes([head[0], head[1], head[2], head[3]]) as usize;
    at + FRAME_HEAD + len >= bytes.len()
}

/// Reads a journal file.
pub fn read_journal(path: &Path) -> Result<JournalContent> {
    parse_journal(path, &crate::error::read_file(path)?)
}

/// A journal open for appending waves.
pub struct Journal {
    path: PathBuf,
    file: File,
}

impl Journal {
    /// Starts a new journal at `path` (replacing any) with `header`.
    pub fn create(path: &Path, header: &JournalHeader) -> Result<Self> {
        let file = File::create(path).map_err(|e| Error::write(path, e))?;
        let mut journal = Journal {
            path: path.to_path_buf(),
            file,
        };
        journal.append_frame(&Self::frame(header)?)?;
        Ok(journal)
    }

    /// Opens the journal of an interrupted run to continue it: checks that
    /// it is the run `header` describes, cuts off a torn last frame, and
    /// returns the waves already complete.
    pub fn resume(path: &Path, header: &JournalHeader) -> Result<(Self, Vec<Wave>)> {
        let content = read_journal(path)?;
        if let Some(difference) = header.difference(&content.header) {
            return Err(Error::OtherRun {
                path: path.to_path_buf(),
                difference,
            });
        }
        if content.header.shard != header.shard {
            return Err(Error::data(
                path,
                format!(
                    "cannot resume: the run there is shard {}, not {}",
                    Shard::describe(content.header.shard),
                    Shard::describe(header.shard)
                ),
            ));
        }
        let file = OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(|e| Error::write(path, e))?;
        file.set_len(content.valid_len)
            .map_err(|e| Error::write(path, e))?;
        let mut journal = Journal {
            path: path.to_path_buf(),
            file,
        };
        use std::io::Seek;
        journal
            .file
            .seek(std::io::SeekFrom::End(0))
            .map_err(|e| Error::write(path, e))?;
        Ok((journal, content.waves))
    }

    /// The frame that [`Self::append_frame`] appends for `value`: its
    /// length, checksum and encoding. Made apart from the write, so that
    /// a run encodes a wave while it holds it and writes it elsewhere.
    pub fn frame(value: &impl Serialize) -> Result<Vec<u8>> {
        let mut payload = Vec::new();
        ciborium::into_writer(value, &mut payload)
            .map_err(|e| Error::Config(format!("encoding a journal frame: {e}")))?;
        let len = u32::try_from(payload.len()).map_err(|_| {
            Error::Config("a journal frame is over 4 GiB: use a smaller block".to_string())
        })?;
        let mut frame = Vec::with_capacity(FRAME_HEAD + payload.len());
        frame.extend_from_slice(&len.to_le_bytes());
        frame.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        frame.extend_from_slice(&payload);
        Ok(frame)
    }

    /// Appends a frame made by [`Self::frame`] and syncs it to disk.
    pub fn append_frame(&mut self, frame: &[u8]) -> Result<()> {
        self.file
            .write_all(frame)
            .and_then(|()| self.file.sync_data())
            .map_err(|e| Error::write(&self.path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> JournalHeader {
        JournalHeader::new(
            r#"{"seed":0,"backend":"oracle"}"#.to_string(),
            None,
            3,
            None,
        )
    }

    fn wave(block: usize) -> Wave {
        Wave {
            seconds: 0.5,
            blocks: vec![BlockRecord {
                block,
                pipeline: None,
                evaluated: Vec::new(),
            }],
        }
    }

    #[test]
    fn a_journal_of_another_format_is_refused_in_one_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(JOURNAL_FILE);
        let old = JournalHeader {
            format: 1,
            ..header()
        };
        Journal::create(&path, &old).unwrap();
        let e = read_journal(&path).unwrap_err().to_string();
        assert!(
            e.contains("run.journal: journal format 1, written by another version of posebench")
                && e.contains("reads format 2 only")
                && !e.contains('\n'),
            "{e}"
        );
        let e = Journal::resume(&path, &header()).err().unwrap().to_string();
        assert!(e.contains("journal format 1"), "{e}");
    }

    /// Appends wave `block`'s frame, as a run's writer thread does.
    fn append_wave(journal: &mut Journal, block: usize) {
        journal
            .append_frame(&Journal::frame(&wave(block)).unwrap())
            .unwrap();
    }

    /// A new journal at `path` holding waves 0 and 1.
    fn journal_of_two_waves(path: &Path) -> Journal {
        let mut journal = Journal::create(path, &header()).unwrap();
        append_wave(&mut journal, 0);
        append_wave(&mut journal, 1);
        journal
    }

    #[test]
    fn nested_settings_are_named_by_their_path() {
        let ours = r#"{"seed":0,"backend":{"method":{"points":500,"voting":{"theta":0.9}}}}"#;
        let theirs = r#"{"seed":0,"backend":{"method":{"points":500,"voting":{"theta":0.8}}}}"#;
        assert_eq!(
            settings_difference(ours, theirs),
            "backend.method.voting.theta 0.8, not 0.9"
        );
    }

    #[test]
    fn waves_read_back_and_a_torn_tail_is_dropped_then_cut() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(JOURNAL_FILE);
        drop(journal_of_two_waves(&path));
        let whole = std::fs::read(&path).unwrap();
        let content = parse_journal(&path, &whole).unwrap();
        assert_eq!(content.waves, vec![wave(0), wave(1)]);
        assert_eq!(content.valid_len, whole.len() as u64);
        // Every cut inside the last frame reads as the first wave alone.
        let first_end = parse_journal(&path, &whole[..whole.len() - 1])
            .unwrap()
            .valid_len as usize;
        for cut in first_end..whole.len() {
            let c = parse_journal(&path, &whole[..cut]).unwrap();
            assert_eq!(c.waves, vec![wave(0)], "cut at {cut}");
            assert_eq!(c.valid_len as usize, first_end);
        }
        // Resuming from a torn file cuts the tail off, then appends.
        std::fs::write(&path, &whole[..whole.len() - 3]).unwrap();
        let (mut journal, waves) = Journal::resume(&path, &header()).unwrap();
        assert_eq!(waves, vec![wave(0)]);
        append_wave(&mut journal, 2);
        assert_eq!(read_journal(&path).unwrap().waves, vec![wave(0), wave(2)]);
    }

    #[test]
    fn damage_before_the_last_frame_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(JOURNAL_FILE);
        let _journal = journal_of_two_waves(&path);
        let mut bytes = std::fs::read(&path).unwrap();
        let first_end = parse_journal(&path, &bytes).unwrap();
        assert_eq!(first_end.waves.len(), 2);
        // Flip a byte inside the header's payload.
        bytes[FRAME_HEAD + 2] ^= 0x40;
        let e = parse_journal(&path, &bytes).unwrap_err().to_string();
        assert!(e.contains("damaged at byte 0"), "{e}");
    }

    #[test]
    fn resuming_another_run_names_the_setting() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(JOURNAL_FILE);
        Journal::create(&path, &header()).unwrap();
        let other = JournalHeader::new(
            r#"{"seed":1,"backend":"oracle"}"#.to_string(),
            None,
            3,
            None,
        );
        let e = Journal::resume(&path, &other).err().unwrap().to_string();
        assert!(
            e.contains("cannot resume: the run there has seed 0, not 1"),
            "{e}"
        );
    }
}
