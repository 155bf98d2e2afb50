//! What runs on one dataset compute alike, kept on disk between them,
//! keyed by the content it is computed from.
//!
//! A user scores many result files on one dataset, and each run needs the
//! same models' Delaunay graphs and Voronoi grids (`metrics::nearest`) and
//! the same ground truths' depth renders (VSD). The first run computes
//! each and writes it to the cache folder; later runs read it back.
//!
//! The cache never changes a result. An entry is named by a SHA-256
//! [`Key`] of everything its value is computed from (the exact bits of the
//! coordinates, poses and camera, and the [`Kind`]'s format version); its
//! file holds the key again and a CRC-32 of its contents; the kind's
//! decoder then checks what it holds. An entry that is missing, truncated,
//! corrupt, written for another key or by another format version is
//! computed afresh and written again. Entries appear whole (a temporary
//! file renamed into place), so runs that share the folder, at once or one
//! after another, never read half of one; a folder that cannot be written
//! only means the values are computed every run.

use std::io::Write;
use std::path::{Path, PathBuf};

use sha2::Digest;

use crate::output::readable_temp_file;

/// What an entry's file starts with.
const MAGIC: &[u8; 8] = b"PBCACHE\n";

/// One kind of cached value: the folder its entries go in and the version
/// of its format and of the computation that makes it. Bump the version
/// when either changes, so that entries written before are computed
/// afresh.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Kind {
    /// The entries' subfolder of the cache folder.
    pub folder: &'static str,
    /// The format's version.
    pub version: u32,
}

/// The name of an entry: the SHA-256 of its kind and of what its value is
/// computed from, fed through a [`KeyBuilder`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Key([u8; 32]);

impl Key {
    /// Starts the key of an entry of `kind`.
    pub fn builder(kind: &Kind) -> KeyBuilder {
        let mut hasher = sha2::Sha256::new();
        hasher.update(MAGIC);
        hasher.update(kind.folder.as_bytes());
        hasher.update([0]);
        hasher.update(kind.version.to_le_bytes());
        KeyBuilder { hasher }
    }

    /// The key in hex, an entry's file name.
    fn hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }
}

/// What a [`Key`] is computed from, fed in order; numbers go in by their
/// exact bits, and each slice with its length.
pub struct KeyBuilder {
    hasher: sha2::Sha256,
}

impl KeyBuilder {
    /// Feeds a number.
    pub fn u64(mut self, value: u64) -> Self {
        self.hasher.update(value.to_le_bytes());
        self
    }

    /// Feeds numbers by their bits.
    pub fn f64s(mut self, values: &[f64]) -> Self {
        self.hasher.update((values.len() as u64).to_le_bytes());
        let bytes: Vec<u8> = values
            .iter()
            .flat_map(|v| v.to_bits().to_le_bytes())
            .collect();
        self.hasher.update(&bytes);
        self
    }

    /// Feeds numbers.
    pub fn u32s(mut self, values: &[u32]) -> Self {
        self.hasher.update((values.len() as u64).to_le_bytes());
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.hasher.update(&bytes);
        self
    }

    /// Feeds another key.
    pub fn key(mut self, key: &Key) -> Self {
        self.hasher.update(key.0);
        self
    }

    /// The key.
    pub fn finish(self) -> Key {
        Key(self.hasher.finalize().into())
    }
}

/// Where cached values are kept between runs, if anywhere.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Cache {
    dir: Option<PathBuf>,
}

impl Cache {
    /// The environment variable that names the cache folder: a folder, or
    /// `off` for no cache.
    pub const ENVIRONMENT_VARIABLE: &'static str = "POSEBENCH_CACHE";

    /// A cache in folder `dir` (created when first written).
    pub fn at(dir: impl Into<PathBuf>) -> Self {
        Cache {
            dir: Some(dir.into()),
        }
    }

    /// No cache: every value is computed.
    pub fn disabled() -> Self {
        Cache { dir: None }
    }

    /// The cache of this process: the folder that `POSEBENCH_CACHE` names
    /// (none where it is `off` or empty), else `posebench` in the user's
    /// cache folder (`$XDG_CACHE_HOME` or `~/.cache` on Linux,
    /// `~/Library/Caches` on macOS, `%LOCALAPPDATA%` on Windows), else none.
    pub fn from_environment() -> Self {
        match std::env::var_os(Self::ENVIRONMENT_VARIABLE) {
            Some(value) if value.is_empty() || value == "off" => Self::disabled(),
            Some(value) => Self::at(value),
            None => {
                dirs::cache_dir().map_or_else(Self::disabled, |d| Self::at(d.join("posebench")))
            }
        }
    }

    /// The cache folder; `None` for no cache.
    pub fn dir(&self) -> Option<&Path> {
        self.dir.as_deref()
    }

    /// The value of entry `key` of `kind`: `decode` of the entry's bytes
    /// where a sound entry holds some it accepts, otherwise `make()`'s,
    /// written as `encode` gives it (a failed write is let go: the cache
    /// only saves time).
    pub fn get_or_make<T>(
        &self,
        kind: &Kind,
        key: &Key,
        decode: impl FnOnce(&[u8]) -> Option<T>,
        make: impl FnOnce() -> T,
        encode: impl FnOnce(&T) -> Vec<u8>,
    ) -> T {
        let Some(dir) = &self.dir else {
            return make();
        };
        let path = dir.join(kind.folder).join(format!("{}.entry", key.hex()));
        if let Some(value) = std::fs::read(&path)
            .ok()
            .as_deref()
            .and_then(|bytes| payload(bytes, kind, key))
            .and_then(decode)
        {
            return value;
        }
        let value = make();
        let _ = write_entry(&path, &entry_bytes(kind, key, &encode(&value)));
        value
    }
}

/// An entry's bytes: the magic, the kind's version, the key, the payload,
/// then the CRC-32 of everything before it.
fn entry_bytes(kind: &Kind, key: &Key, payload: &[u8]) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(48 + payload.len());
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&kind.version.to_le_bytes());
    bytes.extend_from_slice(&key.0);
    bytes.extend_from_slice(payload);
    let crc = crc32fast::hash(&bytes);
    bytes.extend_from_slice(&crc.to_le_bytes());
    bytes
}

/// The bytes of a value made of counts and lists of ids, the format of
/// the kinds that keep such lists (graphs, grids): `counts` (`u64` each),
/// then each of `lists` (`u32` each), little-endian.
pub fn encode_words(counts: &[u64], lists: &[&[u32]]) -> Vec<u8> {
    let words: usize = lists.iter().map(|list| list.len()).sum();
    let mut bytes = Vec::with_capacity(8 * counts.len() + 4 * words);
    for count in counts {
        bytes.extend_from_slice(&count.to_le_bytes());
    }
    for &word in lists.iter().copied().flatten() {
        bytes.extend_from_slice(&word.to_le_bytes());
    }
    bytes
}

/// What [`encode_words`] wrote: its `N` counts and the `K` lists after
/// them, of the lengths `lengths` gives for those counts (`None` there for
/// counts that do not fit the value); `None` where the bytes are shorter
/// than the counts or the lengths do not add up to the words that follow.
pub fn decode_words<const N: usize, const K: usize>(
    bytes: &[u8],
    lengths: impl FnOnce(&[u64; N]) -> Option<[usize; K]>,
) -> Option<([u64; N], [Vec<u32>; K])> {
    let (header, body) = bytes.split_at_checked(8 * N)?;
    let counts: [u64; N] =
        std::array::from_fn(|i| u64::from_le_bytes(header[8 * i..8 * i + 8].try_into().unwrap()));
    let lengths = lengths(&counts)?;
    let words = lengths
        .iter()
        .try_fold(0usize, |sum, &length| sum.checked_add(length))?;
    if words.checked_mul(4)? != body.len() {
        return None;
    }
    let mut words = body
        .chunks_exact(4)
        .map(|w| u32::from_le_bytes(w.try_into().unwrap()));
    let lists = lengths.map(|length| words.by_ref().take(length).collect());
    Some((counts, lists))
}

/// What one kind's entries take in a cache folder.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct KindUsage {
    /// The kind's subfolder ([`Kind::folder`]).
    pub folder: String,
    /// How many entries it holds.
    pub entries: usize,
    /// The bytes of its files: the entries and the temporary files of
    /// writes that were cut short.
    pub bytes: u64,
}

impl Cache {
    /// The entries of the cache folder, kind by kind (by folder name; each
    /// subfolder that holds one), as they are on disk: none for no cache
    /// or a folder not yet made.
    pub fn usage(&self) -> std::io::Result<Vec<KindUsage>> {
        Ok(self
            .kind_files()?
            .into_iter()
            .map(|(folder, files)| KindUsage {
                folder,
                entries: files.iter().filter(|file| file.entry).count(),
                bytes: files.iter().map(|file| file.bytes).sum(),
            })
            .filter(|usage| usage.entries > 0)
            .collect())
    }

    /// Deletes every entry of the cache folder, with the temporary files
    /// that interrupted writes left beside them, and the kind folders that
    /// end up empty; nothing else (a file of another name stays, and so
    /// does its folder). Returns what was deleted, as [`Self::usage`]
    /// gives it.
    pub fn clear(&self) -> std::io::Result<Vec<KindUsage>> {
        let kinds = self.kind_files()?;
        let mut deleted = Vec::new();
        for (folder, files) in kinds {
            let mut usage = KindUsage {
                folder,
                entries: 0,
                bytes: 0,
            };
            for file in files {
                std::fs::remove_file(&file.path)?;
                usage.entries += usize::from(file.entry);
                usage.bytes += file.bytes;
            }
            if let Some(dir) = &self.dir {
                // (Fails, and is let go, where other files remain.)
                let _ = std::fs::remove_dir(dir.join(&usage.folder));
            }
            if usage.entries > 0 || usage.bytes > 0 {
                deleted.push(usage);
            }
        }
        Ok(deleted)
    }

    /// The cache's files in each subfolder of the cache folder, sorted by
    /// folder name and path; files of other names are left out.
    fn kind_files(&self) -> std::io::Result<Vec<(String, Vec<CacheFile>)>> {
        let Some(dir) = &self.dir else {
            return Ok(Vec::new());
        };
        let listing = match std::fs::read_dir(dir) {
            Ok(listing) => listing,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(e),
        };
        let mut kinds = Vec::new();
        for kind in listing {
            let kind = kind?;
            let Ok(folder) = kind.file_name().into_string() else {
                continue;
            };
            if !kind.file_type()?.is_dir() {
                continue;
            }
            let mut files = Vec::new();
            for file in std::fs::read_dir(kind.path())? {
                let file = file?;
                let name = file.file_name();
                let name = name.to_string_lossy();
                let entry = is_entry_name(&name);
                if (entry || name.starts_with(".tmp")) && file.file_type()?.is_file() {
                    files.push(CacheFile {
                        path: file.path(),
                        entry,
                        bytes: file.metadata()?.len(),
                    });
                }
            }
            files.sort_by(|a, b| a.path.cmp(&b.path));
            kinds.push((folder, files));
        }
        kinds.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(kinds)
    }
}

/// One of the cache's files in a kind's folder.
struct CacheFile {
    path: PathBuf,
    /// An entry, else the temporary file of a write.
    entry: bool,
    bytes: u64,
}

/// Whether `name` is that of an entry's file: a key in hex, `.entry`.
fn is_entry_name(name: &str) -> bool {
    name.strip_suffix(".entry").is_some_and(|hex| {
        hex.len() == 64
            && hex
                .bytes()
                .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
    })
}

/// The payload of an entry's `bytes`, if they are a sound entry of `kind`
/// for `key`.
fn payload<'a>(bytes: &'a [u8], kind: &Kind, key: &Key) -> Option<&'a [u8]> {
    let (contents, crc) = bytes.split_last_chunk::<4>()?;
    if crc32fast::hash(contents) != u32::from_le_bytes(*crc) {
        return None;
    }
    let (magic, rest) = contents.split_first_chunk::<8>()?;
    let (version, rest) = rest.split_first_chunk::<4>()?;
    let (stored_key, payload) = rest.split_first_chunk::<32>()?;
    (magic == MAGIC && u32::from_le_bytes(*version) == kind.version && *stored_key == key.0)
        .then_some(payload)
}

/// Writes an entry to `path`, whole or not at all: a temporary file in the
/// same folder, renamed into place (no sync: an entry a crash cut short
/// fails its checksum and is computed again).
fn write_entry(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let mut tmp = readable_temp_file(dir)?;
    tmp.write_all(bytes)?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const KIND: Kind = Kind {
        folder: "numbers",
        version: 3,
    };

    /// The cached square of `x` (as bytes): how many times it was computed.
    fn square(cache: &Cache, x: u64, computed: &mut u32) -> u64 {
        let key = Key::builder(&KIND).u64(x).finish();
        cache.get_or_make(
            &KIND,
            &key,
            |bytes| Some(u64::from_le_bytes(bytes.try_into().ok()?)),
            || {
                *computed += 1;
                x * x
            },
            |v| v.to_le_bytes().to_vec(),
        )
    }

    /// The one entry file of `KIND` in `dir`.
    fn only_entry(dir: &Path) -> PathBuf {
        let entries: Vec<PathBuf> = std::fs::read_dir(dir.join(KIND.folder))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        assert_eq!(entries.len(), 1, "{entries:?}");
        entries[0].clone()
    }

    #[test]
    fn a_value_is_computed_once_then_read() {
        let dir = tempfile::tempdir().unwrap();
        let cache = Cache::at(dir.path());
        let mut computed = 0;
        assert_eq!(square(&cache, 12, &mut computed), 144);
        assert_eq!(square(&cache, 12, &mut computed), 144);
        assert_eq!(computed, 1);
        assert_eq!(square(&cache, 13, &mut computed), 169);
        assert_eq!(computed, 2);
    }

    #[test]
    fn a_corrupt_truncated_or_foreign_entry_is_computed_again_and_rewritten() {
        let dir = tempfile::tempdir().unwrap();
        let cache = Cache::at(dir.path());
        let mut computed = 0;
        square(&cache, 7, &mut computed);
        let entry = only_entry(dir.path());
        let sound = std::fs::read(&entry).unwrap();
        let mut flipped = sound.clone();
        flipped[sound.len() / 2] ^= 0x10;
        let key_7 = Key::builder(&KIND).u64(7).finish();
        let key_8 = Key::builder(&KIND).u64(8).finish();
        let other_version = Kind {
            version: KIND.version + 1,
            ..KIND
        };
        for bad in [
            flipped,
            sound[..sound.len() - 3].to_vec(),
            Vec::new(),
            b"not an entry".to_vec(),
            // Checksums that hold, for another key or format version.
            entry_bytes(&KIND, &key_8, &49u64.to_le_bytes()),
            entry_bytes(&other_version, &key_7, &49u64.to_le_bytes()),
        ] {
            std::fs::write(&entry, &bad).unwrap();
            let before = computed;
            assert_eq!(square(&cache, 7, &mut computed), 49);
            assert_eq!(computed, before + 1, "{} bytes", bad.len());
            assert_eq!(std::fs::read(&entry).unwrap(), sound);
        }
        // An entry the decoder refuses is computed again too.
        std::fs::write(&entry, entry_bytes(&KIND, &key_7, b"short")).unwrap();
        assert_eq!(square(&cache, 7, &mut computed), 49);
        assert_eq!(std::fs::read(&entry).unwrap(), sound);
    }

    #[test]
    fn keys_tell_apart_every_bit_and_kind() {
        let key = |kind: &Kind, x: f64| Key::builder(kind).f64s(&[x]).finish();
        assert_ne!(key(&KIND, 1.0), key(&KIND, 1.0f64.next_up()));
        assert_ne!(key(&KIND, 0.0), key(&KIND, -0.0));
        let other = Kind {
            folder: "other",
            ..KIND
        };
        assert_ne!(key(&KIND, 1.0), key(&other, 1.0));
        // A slice's length goes in: [1, 2] then [] differs from [1] then [2].
        let split = |a: &[u32], b: &[u32]| Key::builder(&KIND).u32s(a).u32s(b).finish();
        assert_ne!(split(&[1, 2], &[]), split(&[1], &[2]));
    }

    #[test]
    fn no_cache_writes_nothing_and_an_unwritable_folder_only_computes() {
        let mut computed = 0;
        assert_eq!(square(&Cache::disabled(), 5, &mut computed), 25);
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("a file");
        std::fs::write(&file, "").unwrap();
        let cache = Cache::at(&file);
        assert_eq!(square(&cache, 5, &mut computed), 25);
        assert_eq!(square(&cache, 5, &mut computed), 25);
        assert_eq!(computed, 3);
    }

    #[test]
    fn words_read_back_as_written_and_misfits_are_refused() {
        let bytes = encode_words(&[2, 7], &[&[1, 2], &[], &[u32::MAX]]);
        assert_eq!(bytes.len(), 16 + 12);
        let lengths = |&[a, _]: &[u64; 2]| Some([a as usize, 0, 1]);
        assert_eq!(
            decode_words(&bytes, lengths),
            Some(([2, 7], [vec![1, 2], vec![], vec![u32::MAX]]))
        );
        // Counts the value refuses, lengths that do not add up to the
        // words (or overflow), bytes shorter than the counts.
        assert_eq!(
            decode_words(&bytes, |_: &[u64; 2]| None::<[usize; 1]>),
            None
        );
        assert_eq!(decode_words(&bytes, |_: &[u64; 2]| Some([2])), None);
        assert_eq!(
            decode_words(&bytes, |_: &[u64; 2]| Some([usize::MAX, 4])),
            None
        );
        assert_eq!(decode_words(&bytes[..12], lengths), None);
        assert_eq!(decode_words(&bytes[..27], lengths), None);
    }

    #[test]
    fn usage_counts_the_entries_and_clear_deletes_them_and_nothing_else() {
        let dir = tempfile::tempdir().unwrap();
        let cache = Cache::at(dir.path().join("cache"));
        assert_eq!(cache.usage().unwrap(), []);
        let mut computed = 0;
        for x in 0..3 {
            square(&cache, x, &mut computed);
        }
        let other = Kind {
            folder: "other",
            version: 1,
        };
        let key = Key::builder(&other).u64(7).finish();
        cache.get_or_make(&other, &key, |_| Some(()), || (), |_| vec![0; 100]);
        let folder = dir.path().join("cache");
        // A temporary file an interrupted write left, and files not the
        // cache's, which stay.
        std::fs::write(folder.join("numbers/.tmpAbC123"), [1, 2, 3]).unwrap();
        std::fs::write(folder.join("other/notes.txt"), "mine").unwrap();
        std::fs::write(folder.join("README"), "mine").unwrap();
        let entry = |payload: u64| 48 + payload;
        let usage = cache.usage().unwrap();
        assert_eq!(
            usage,
            [
                KindUsage {
                    folder: "numbers".into(),
                    entries: 3,
                    bytes: 3 * entry(8) + 3,
                },
                KindUsage {
                    folder: "other".into(),
                    entries: 1,
                    bytes: entry(100),
                },
            ]
        );
        assert_eq!(cache.clear().unwrap(), usage);
        assert_eq!(cache.usage().unwrap(), []);
        assert!(!folder.join("numbers").exists());
        assert!(folder.join("other/notes.txt").exists() && folder.join("README").exists());
        // Cleared, the values are computed again.
        square(&cache, 1, &mut computed);
        assert_eq!(computed, 4);
        assert_eq!(Cache::disabled().usage().unwrap(), []);
        assert_eq!(Cache::disabled().clear().unwrap(), []);
    }
}
