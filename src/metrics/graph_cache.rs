//! Delaunay graphs kept on disk between runs, keyed by the points they are
//! built over.
//!
//! A user scores many result files on one dataset: each run needs the same
//! models' graphs, and building them is about a fifth of scoring the five
//! pose errors of a result file on LM-O. The first run builds each graph
//! and writes it to the cache folder; later runs read it back.
//!
//! The cache never changes a result. An entry's name is the SHA-256 of the
//! points' exact coordinates (and the format's version); the file holds
//! that key again and a CRC-32 of its contents; what it holds is then
//! checked against the points as [`DelaunayGraph::decode`] checks it. An
//! entry that is missing, truncated, corrupt, written for other points or
//! by another format version is built afresh and written again. Entries
//! appear whole (a temporary file renamed into place), so runs that share
//! the folder, at once or one after another, never read half of one; a
//! folder that cannot be written only means the graphs are built each
//! time.

use std::io::Write;
use std::path::{Path, PathBuf};

use sha2::Digest;

use super::delaunay::DelaunayGraph;
use crate::math::Point3;
use crate::output::readable_temp_file;

/// What an entry's file starts with.
const MAGIC: &[u8; 8] = b"PBGRAPH\n";

/// The format of an entry (the graph's encoding and the build that made
/// it): bump it when either changes, so that entries written before are
/// built afresh.
const FORMAT_VERSION: u32 = 1;

/// Where the Delaunay graphs of models are kept between runs, if anywhere.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GraphCache {
    dir: Option<PathBuf>,
}

impl GraphCache {
    /// The environment variable that names the cache folder: a folder, or
    /// `off` for no cache.
    pub const ENVIRONMENT_VARIABLE: &'static str = "POSEBENCH_CACHE";

    /// A cache in folder `dir` (created when first written).
    pub fn at(dir: impl Into<PathBuf>) -> Self {
        GraphCache {
            dir: Some(dir.into()),
        }
    }

    /// No cache: every graph is built.
    pub fn disabled() -> Self {
        GraphCache { dir: None }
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

    /// The Delaunay graph of `points` laid out in `layout`: the cached one
    /// where a sound entry holds it, otherwise `build()`'s, which is then
    /// written (a failed write is let go: the cache only saves time).
    pub(crate) fn graph(
        &self,
        points: &[Point3],
        layout: &[usize],
        build: impl FnOnce() -> DelaunayGraph,
    ) -> DelaunayGraph {
        let Some(dir) = &self.dir else {
            return build();
        };
        let key = key_of(points);
        let path = entry_path(dir, &key);
        if let Some(graph) = std::fs::read(&path)
            .ok()
            .and_then(|bytes| read_entry(&bytes, &key, points, layout))
        {
            return graph;
        }
        let graph = build();
        let _ = write_entry(&path, &key, &graph);
        graph
    }
}

/// The key of the graph over `points`: the SHA-256 of the format's version,
/// the number of points and each coordinate's bits.
fn key_of(points: &[Point3]) -> [u8; 32] {
    let mut hasher = sha2::Sha256::new();
    hasher.update(MAGIC);
    hasher.update(FORMAT_VERSION.to_le_bytes());
    hasher.update((points.len() as u64).to_le_bytes());
    let mut bytes = Vec::with_capacity(24 * points.len());
    for p in points {
        for c in [p.x, p.y, p.z] {
            bytes.extend_from_slice(&c.to_bits().to_le_bytes());
        }
    }
    hasher.update(&bytes);
    hasher.finalize().into()
}

/// The file of the entry `key` in cache folder `dir`.
fn entry_path(dir: &Path, key: &[u8; 32]) -> PathBuf {
    let name: String = key.iter().map(|b| format!("{b:02x}")).collect();
    dir.join("delaunay").join(format!("{name}.graph"))
}

/// An entry's bytes: the magic, the format's version, the key, the encoded
/// graph, then the CRC-32 of everything before it.
fn entry_bytes(key: &[u8; 32], graph: &DelaunayGraph) -> Vec<u8> {
    let mut bytes = Vec::new();
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    bytes.extend_from_slice(key);
    bytes.extend_from_slice(&graph.encode());
    let crc = crc32fast::hash(&bytes);
    bytes.extend_from_slice(&crc.to_le_bytes());
    bytes
}

/// The graph an entry's `bytes` hold, if they are a sound entry for `key`
/// and a graph of `points` laid out in `layout`.
fn read_entry(
    bytes: &[u8],
    key: &[u8; 32],
    points: &[Point3],
    layout: &[usize],
) -> Option<DelaunayGraph> {
    let (contents, crc) = bytes.split_last_chunk::<4>()?;
    if crc32fast::hash(contents) != u32::from_le_bytes(*crc) {
        return None;
    }
    let (magic, rest) = contents.split_first_chunk::<8>()?;
    let (version, rest) = rest.split_first_chunk::<4>()?;
    let (stored_key, encoded) = rest.split_first_chunk::<32>()?;
    if magic != MAGIC || u32::from_le_bytes(*version) != FORMAT_VERSION || stored_key != key {
        return None;
    }
    DelaunayGraph::decode(encoded, points, layout)
}

/// Writes the entry of `graph` to `path`, whole or not at all: a temporary
/// file in the same folder, renamed into place (no sync: an entry a crash
/// cut short fails its checksum and is built again).
fn write_entry(path: &Path, key: &[u8; 32], graph: &DelaunayGraph) -> std::io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let mut tmp = readable_temp_file(dir)?;
    tmp.write_all(&entry_bytes(key, graph))?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// `n` points drawn in a box, and a coherent layout of them (any
    /// permutation serves).
    fn points(seed: u64, n: usize) -> (Vec<Point3>, Vec<usize>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let points: Vec<Point3> = (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(-40.0..40.0),
                    rng.random_range(-40.0..40.0),
                    rng.random_range(-10.0..10.0),
                )
            })
            .collect();
        let mut layout: Vec<usize> = (0..n).collect();
        layout.sort_by(|&a, &b| points[a].x.total_cmp(&points[b].x));
        (points, layout)
    }

    fn build(points: &[Point3], layout: &[usize]) -> DelaunayGraph {
        DelaunayGraph::new(points, layout, layout)
    }

    /// The one entry file in `dir`.
    fn only_entry(dir: &Path) -> PathBuf {
        let entries: Vec<PathBuf> = std::fs::read_dir(dir.join("delaunay"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        assert_eq!(entries.len(), 1, "{entries:?}");
        entries[0].clone()
    }

    #[test]
    fn a_graph_read_back_is_the_graph_built() {
        let dir = tempfile::tempdir().unwrap();
        let cache = GraphCache::at(dir.path());
        // With near-coincident points, whose vertices form groups.
        let (mut points, _) = points(1, 400);
        points.push(points[7] + nalgebra::Vector3::new(1e-13, 0.0, 0.0));
        points.push(points[7]);
        let layout: Vec<usize> = (0..points.len()).rev().collect();
        let built = build(&points, &layout);
        let first = cache.graph(&points, &layout, || build(&points, &layout));
        assert_eq!(first, built);
        let entry = only_entry(dir.path());
        let read = cache.graph(&points, &layout, || panic!("the entry is sound"));
        assert_eq!(read, built);
        assert_eq!(
            std::fs::read(&entry).unwrap(),
            entry_bytes(&key_of(&points), &built)
        );
    }

    #[test]
    fn a_corrupt_or_truncated_entry_is_built_again_and_rewritten() {
        let dir = tempfile::tempdir().unwrap();
        let cache = GraphCache::at(dir.path());
        let (points, layout) = points(2, 300);
        let built = build(&points, &layout);
        cache.graph(&points, &layout, || built.clone());
        let entry = only_entry(dir.path());
        let sound = std::fs::read(&entry).unwrap();
        let mut flipped = sound.clone();
        flipped[sound.len() / 2] ^= 0x10;
        for bad in [
            flipped,
            sound[..sound.len() - 9].to_vec(),
            Vec::new(),
            b"not a graph".to_vec(),
        ] {
            std::fs::write(&entry, &bad).unwrap();
            let mut built_again = false;
            let graph = cache.graph(&points, &layout, || {
                built_again = true;
                build(&points, &layout)
            });
            assert!(built_again, "{} bytes", bad.len());
            assert_eq!(graph, built);
            assert_eq!(std::fs::read(&entry).unwrap(), sound);
        }
    }

    #[test]
    fn a_stale_entry_is_built_again() {
        let dir = tempfile::tempdir().unwrap();
        let cache = GraphCache::at(dir.path());
        let (points_a, layout_a) = points(3, 200);
        let (points_b, layout_b) = points(4, 200);
        // Another set's graph under this set's name, its key and checksum
        // made to match: decoding against these points refuses it.
        let graph_b = build(&points_b, &layout_b);
        let forged = entry_bytes(&key_of(&points_a), &graph_b);
        let path = entry_path(dir.path(), &key_of(&points_a));
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, forged).unwrap();
        let mut built_again = false;
        let graph = cache.graph(&points_a, &layout_a, || {
            built_again = true;
            build(&points_a, &layout_a)
        });
        assert!(built_again);
        assert_eq!(graph, build(&points_a, &layout_a));
        // One coordinate moved by its last bit is another key.
        let mut moved = points_a.clone();
        moved[0].x = moved[0].x.next_up();
        assert_ne!(key_of(&moved), key_of(&points_a));
        // An entry of another format version is not read.
        let mut bytes = std::fs::read(&path).unwrap();
        bytes[8] ^= 1;
        let len = bytes.len();
        let crc = crc32fast::hash(&bytes[..len - 4]);
        bytes[len - 4..].copy_from_slice(&crc.to_le_bytes());
        assert!(read_entry(&bytes, &key_of(&points_a), &points_a, &layout_a).is_none());
    }

    #[test]
    fn decoding_refuses_lists_a_walk_cannot_trust() {
        let (points, layout) = points(5, 100);
        let graph = build(&points, &layout);
        let encoded = graph.encode();
        assert_eq!(
            DelaunayGraph::decode(&encoded, &points, &layout).as_ref(),
            Some(&graph)
        );
        let n = points.len();
        let word = |i: usize| 16 + 4 * i;
        let set = |bytes: &mut Vec<u8>, i: usize, v: u32| {
            bytes[word(i)..word(i) + 4].copy_from_slice(&v.to_le_bytes())
        };
        let blocks = (encoded.len() - 16) / 4 - (n + 1) - 2 * n;
        let neighbours = n + 1;
        let group_next = neighbours + blocks + n;
        // A neighbour beyond the far vertices; an offset past the lists; a
        // group that loops; two neighbours out of order.
        let mut beyond = encoded.clone();
        set(&mut beyond, neighbours, (n + 4) as u32);
        let mut past = encoded.clone();
        set(&mut past, 1, u32::MAX);
        let mut looped = encoded.clone();
        set(&mut looped, group_next, 0);
        let mut swapped = encoded.clone();
        swapped[word(neighbours)..word(neighbours + 2)].rotate_left(4);
        for bad in [beyond, past, looped, swapped] {
            assert!(DelaunayGraph::decode(&bad, &points, &layout).is_none());
        }
        // Other points, another layout, bytes cut short.
        let (other, _) = super::tests::points(6, 100);
        assert!(DelaunayGraph::decode(&encoded, &other, &layout).is_none());
        let reversed: Vec<usize> = layout.iter().rev().copied().collect();
        assert!(DelaunayGraph::decode(&encoded, &points, &reversed).is_none());
        assert!(DelaunayGraph::decode(&encoded[..20], &points, &layout).is_none());
    }

    #[test]
    fn no_cache_writes_nothing_and_an_unwritable_folder_only_builds() {
        let (points, layout) = points(7, 50);
        let graph = GraphCache::disabled().graph(&points, &layout, || build(&points, &layout));
        assert_eq!(graph, build(&points, &layout));
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("a file");
        std::fs::write(&file, "").unwrap();
        let cache = GraphCache::at(&file);
        assert_eq!(
            cache.graph(&points, &layout, || build(&points, &layout)),
            build(&points, &layout)
        );
    }
}
