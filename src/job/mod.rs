//! A run as blocks of work: resumable, shardable, with bounded memory.
//!
//! The images with targets, in order, are cut into blocks of consecutive
//! images holding at least a given number of target instances
//! ([`plan_blocks`]); the cut depends on the dataset and the settings only.
//! Each block is solved and scored on its own ([`BlockRecord`]), which gives
//! exactly what a run over all images at once gives, so:
//!
//! - blocks run in parallel waves, and each wave is appended to the run's
//!   [`journal`] as it completes; a killed run resumes from the blocks its
//!   journal holds;
//! - a shard `I/N` computes the blocks `b` with `b mod N = I - 1`, and the
//!   records of all shards, put in block order, are those of the whole run
//!   ([`assemble`]).

pub mod journal;

use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dataset::ImageId;
use crate::error::{Error, Result};
use crate::evaluation::{EvaluatedEstimate, Scoring};
use crate::pipeline::PipelineRun;
use crate::progress::Progress;
use journal::{Journal, Wave};

/// One shard of a run: the `index`-th (from 1) of `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// Which shard, from 1.
    pub index: usize,
    /// How many shards.
    pub count: usize,
}

impl Shard {
    /// Parses `I/N` (1 <= I <= N).
    pub fn parse(text: &str) -> std::result::Result<Self, String> {
        let bad = || format!("shard '{text}' is not I/N with 1 <= I <= N (for example 2/8)");
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if index == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// Whether block `block` is this shard's.
    pub fn owns(&self, block: usize) -> bool {
        block % self.count == self.index - 1
    }

    /// `I/N`, or `none` for a whole run.
    pub fn describe(shard: Option<Shard>) -> String {
        shard.map_or_else(|| "none".to_string(), |s| s.to_string())
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// What one block gave: the pipeline's outcome on its images, if the method
/// made the poses, and its evaluated estimates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BlockRecord {
    /// Index of the block in the whole run.
    pub block: usize,
    /// The pipeline run of the block's images.
    pub pipeline: Option<PipelineRun>,
    /// The evaluated estimates of the block's targets.
    pub evaluated: Vec<EvaluatedEstimate>,
}

/// Cuts the images with targets into blocks of consecutive images, each with
/// at least `min_instances` target instances (the last may have fewer).
pub fn plan_blocks(scoring: &Scoring, min_instances: usize) -> Vec<Vec<ImageId>> {
    let mut blocks = Vec::new();
    let mut block = Vec::new();
    let mut instances = 0;
    for image in scoring.images() {
        block.push(image);
        instances += scoring.instances_of(image);
        if instances >= min_instances {
            blocks.push(std::mem::take(&mut block));
            instances = 0;
        }
    }
    if !block.is_empty() {
        blocks.push(block);
    }
    blocks
}

/// The blocks a run computes: all, or a shard's.
pub fn owned_blocks(block_count: usize, shard: Option<Shard>) -> Vec<usize> {
    (0..block_count)
        .filter(|&b| shard.is_none_or(|s| s.owns(b)))
        .collect()
}

/// Computes the `owned` blocks that `done` (from a journal) lacks, in waves
/// of one block per thread, appending each wave to `journal` (when the run
/// keeps one) while the next computes; returns every wave, the earlier ones
/// first, once all are on disk.
pub fn run_blocks(
    blocks: &[Vec<ImageId>],
    owned: &[usize],
    done: Vec<Wave>,
    journal: Option<&mut Journal>,
    work: impl Fn(usize, &[ImageId]) -> Result<BlockRecord> + Sync,
    progress: &dyn Progress,
) -> Result<Vec<Wave>> {
    let finished: BTreeSet<usize> = done
        .iter()
        .flat_map(|w| w.blocks.iter().map(|b| b.block))
        .collect();
    let images_of = |list: &[usize]| list.iter().map(|&b| blocks[b].len() as u64).sum::<u64>();
    let todo: Vec<usize> = owned
        .iter()
        .copied()
        .filter(|b| !finished.contains(b))
        .collect();
    progress.begin("solving and scoring images", images_of(owned));
    progress.advance(images_of(owned) - images_of(&todo));
    let mut waves = done;
    std::thread::scope(|scope| {
        // A thread of its own writes and syncs the journal, each wave while
        // the next computes (0.3 to 0.5 ms a wave here, which the workers
        // waited for); the run returns once every frame is on disk.
        let (frames, received) = std::sync::mpsc::channel::<Vec<u8>>();
        let writer = journal.map(|journal| {
            scope.spawn(move || {
                (received.into_iter()).try_for_each(|frame| journal.append_frame(&frame))
            })
        });
        let computed = (|| -> Result<()> {
            for wave in todo.chunks(rayon::current_num_threads().max(1)) {
                let start = Instant::now();
                let records = wave
                    .par_iter()
                    .map(|&b| work(b, &blocks[b]))
                    .collect::<Result<Vec<_>>>()?;
                let wave_record = Wave {
                    seconds: start.elapsed().as_secs_f64(),
                    blocks: records,
                };
                if writer.is_some() && frames.send(Journal::frame(&wave_record)?).is_err() {
                    // The writer stopped at an error, which it returns.
                    break;
                }
                waves.push(wave_record);
                progress.advance(images_of(wave));
            }
            Ok(())
        })();
        drop(frames);
        let written = writer.map_or(Ok(()), |writer| {
            (writer.join())
                .unwrap_or_else(|_| Err(Error::Internal("the journal writer panicked".into())))
        });
        computed.and(written)
    })?;
    progress.end();
    Ok(waves)
}

/// A run put together from its waves (of one run or of every shard).
pub struct Assembled {
    /// The images whose targets were scored.
    pub images: BTreeSet<ImageId>,
    /// The evaluated estimates, in block order.
    pub evaluated: Vec<EvaluatedEstimate>,
    /// The pipeline run, in block order, if the method made the poses; its
    /// `wall_seconds` is the sum of the waves' seconds.
    pub pipeline: Option<PipelineRun>,
}

/// Puts waves together in block order, checking that they hold each of the
/// `expected` blocks exactly once.
pub fn assemble(
    blocks: &[Vec<ImageId>],
    expected: &[usize],
    waves: Vec<Wave>,
) -> Result<Assembled> {
    let seconds: f64 = waves.iter().map(|w| w.seconds).sum();
    let mut by_block: BTreeMap<usize, BlockRecord> = BTreeMap::new();
    for record in waves.into_iter().flat_map(|w| w.blocks) {
        let block = record.block;
        if by_block.insert(block, record).is_some() {
            return Err(Error::Config(format!("block {block} was computed twice")));
        }
    }
    let have: Vec<usize> = by_block.keys().copied().collect();
    if have != expected {
        let missing: Vec<String> = expected
            .iter()
            .filter(|b| !by_block.contains_key(b))
            .map(usize::to_string)
            .collect();
        return Err(Error::Config(format!(
            "the run is incomplete: blocks {} are missing",
            if missing.is_empty() {
                "none (but others are present)".to_string()
            } else {
                missing.join(", ")
            }
        )));
    }
    let mut images = BTreeSet::new();
    let mut evaluated = Vec::new();
    let mut pipeline: Option<PipelineRun> = None;
    for (block, record) in by_block {
        images.extend(blocks[block].iter().copied());
        evaluated.extend(record.evaluated);
        if let Some(run) = record.pipeline {
            pipeline
                .get_or_insert_with(PipelineRun::default)
                .append(run);
        }
    }
    if let Some(run) = &mut pipeline {
        run.wall_seconds = seconds;
    }
    Ok(Assembled {
        images,
        evaluated,
        pipeline,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_split_the_blocks_between_them() {
        assert_eq!(Shard::parse("2/3"), Ok(Shard { index: 2, count: 3 }));
        for bad in ["0/3", "4/3", "3", "a/b", "1/0", ""] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        let mut all: Vec<usize> = (1..=3)
            .flat_map(|i| owned_blocks(10, Some(Shard { index: i, count: 3 })))
            .collect();
        all.sort_unstable();
        assert_eq!(all, owned_blocks(10, None));
        assert_eq!(
            owned_blocks(10, Some(Shard { index: 1, count: 3 })),
            [0, 3, 6, 9]
        );
    }

    #[test]
    fn assembling_needs_every_block_once() {
        let blocks = vec![vec![], vec![]];
        let wave = |b: usize| Wave {
            seconds: 1.0,
            blocks: vec![BlockRecord {
                block: b,
                pipeline: None,
                evaluated: Vec::new(),
            }],
        };
        assert!(assemble(&blocks, &[0, 1], vec![wave(1), wave(0)]).is_ok());
        let e = assemble(&blocks, &[0, 1], vec![wave(1)]).err().unwrap();
        assert!(e.to_string().contains("blocks 0 are missing"), "{e}");
        let e = assemble(&blocks, &[0, 1], vec![wave(0), wave(0), wave(1)])
            .err()
            .unwrap();
        assert!(e.to_string().contains("block 0 was computed twice"), "{e}");
    }
}
