//! A run as a library call: a [`RunConfig`] in, the scored results in
//! memory out ([`execute`]); writing the run directory is a separate step
//! ([`RunResults::write`]).
//!
//! A run cuts the images with targets into blocks ([`crate::job`]), solves
//! (for the method) and scores each block on its own, and puts the blocks
//! together. [`execute_journalled`] appends each completed wave of blocks to
//! a journal in a folder, so that a killed run resumes from what it
//! finished, and can compute one shard of the blocks; [`merge`] puts the
//! shards of a run together. Every way gives the same results.
//!
//! ```no_run
//! use posebench::run::{Backend, RunConfig, execute};
//!
//! let config = RunConfig::new(
//!     "../shared/lmo",
//!     Backend::Poses {
//!         file: "poses.csv".into(),
//!     },
//! );
//! let results = execute(&config, &posebench::progress::Silent)?;
//! println!(
//!     "ADD(-S) {:.2}%",
//!     100.0 * results.evaluation.recall["ad"].mean_object
//! );
//! results.write("results/run".as_ref(), false)?;
//! # Ok::<(), posebench::Error>(())
//! ```

mod check;
mod config;
mod detection;
mod warnings;

pub use crate::pipeline::Refiner;
pub use crate::pipeline::refine::parse_refiners;
pub use check::check_results_file;
pub use config::{Backend, MethodConfig, RunConfig, VotingConfig};
pub use detection::{BOP24_TARGETS_FILE, DetectionResults, Task, execute_detection};
pub use warnings::run_warnings;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use crate::backend::onnx::OnnxModel;
use crate::backend::{DirectionModel, ModelSpec, Oracle};
use crate::dataset::{Dataset, ImageId, ModelSet, open_dataset};
use crate::error::{Error, Result};
use crate::estimates::{Estimate, open_bop_results};
use crate::evaluation::criteria::{ADD_OR_ADDS, Criterion};
use crate::evaluation::{Evaluation, Scoring};
use crate::job::journal::{
    JOURNAL_FILE, Journal, JournalContent, JournalHeader, Wave, read_journal,
};
use crate::job::{BlockRecord, Shard, assemble, owned_blocks, plan_blocks, run_blocks};
use crate::keypoints::{DEFAULT_KEYPOINT_COUNT, KeypointsFile};
use crate::output::{Existing, FileSet, publish};
use crate::pipeline::{MaskSource, Pipeline, PipelineRun, PipelineSettings};
use crate::progress::Progress;
use crate::protocol::{Protocol, ProtocolSettings};
use crate::report::{
    PipelineContext, PosesCsv, RunContext, RunReport, bop_layout_files, run_files,
};
use crate::run_dir::{POSES_FILE, PosesFile};

/// Target instances per block of a run over saved poses.
pub const BLOCK_INSTANCES: usize = 64;

/// How [`execute_journalled`] keeps its journal.
#[derive(Clone, Debug, PartialEq)]
pub struct Journalling {
    /// The folder of the journal (`run.journal`), created if missing: the
    /// run directory.
    pub dir: PathBuf,
    /// Continue the journal there (it must be of the same run) instead of
    /// starting a new one. Without a journal there, the run starts anew.
    pub resume: bool,
    /// Compute only this shard of the blocks.
    pub shard: Option<Shard>,
}

impl Journalling {
    /// Whether the folder `dir` holds a run's journal to resume from.
    pub fn journal_in(dir: &Path) -> bool {
        dir.join(JOURNAL_FILE).is_file()
    }
}

/// What a run produced, in memory.
pub struct RunResults {
    /// The config that made it.
    pub config: RunConfig,
    /// The dataset, its scenes filtered.
    pub dataset: Dataset,
    /// The scores.
    pub evaluation: Evaluation,
    /// The method's pipeline run, if the method made the poses.
    pub pipeline: Option<PipelineRun>,
    /// The method's settings and keypoints, if the method made the poses.
    pub method: Option<MethodSetup>,
    /// The shard, when the run is one.
    pub shard: Option<Shard>,
    /// Worker threads of the run.
    pub threads: usize,
    /// Warnings about likely wrong results ([`run_warnings`]).
    pub warnings: Vec<String>,
}

impl RunResults {
    /// What the reports of the run directory are rendered from.
    pub fn context(&self) -> RunContext<'_> {
        RunContext {
            warnings: &self.warnings,
            evaluation: &self.evaluation,
            dataset: &self.dataset,
            backend: describe_backend(&self.config.backend),
            poses_file: Some(match &self.config.backend {
                Backend::Poses { file } => PosesFile::ResultsFile(file.clone()),
                Backend::Method(_) => PosesFile::InRunDirectory(POSES_FILE.to_string()),
            }),
            shard: self.shard,
            pipeline: match (&self.pipeline, &self.method) {
                (Some(run), Some(method)) => Some(PipelineContext {
                    run,
                    settings: &method.settings,
                    keypoints_source: method.keypoints_source.clone(),
                    omit_times: matches!(&self.config.backend, Backend::Method(m) if m.omit_times),
                    threads: self.threads,
                }),
                _ => None,
            },
        }
    }

    /// The files of the run directory, by name: every report of the run
    /// and, with `bop_layout`, the BOP toolkit's error files and
    /// `scores_bop19.json` ([`bop_layout_files`]; only for runs under the
    /// `bop` protocol, whose candidates are the toolkit's).
    pub fn files(&self, bop_layout: bool) -> Result<FileSet> {
        let context = self.context();
        let mut files = run_files(&context)?;
        if !bop_layout {
            return Ok(files);
        }
        check_bop_layout(self.evaluation.settings.protocol)?;
        let (path, bytes) = match &self.config.backend {
            Backend::Poses { file } => (file.clone(), crate::error::read_file(file)?),
            Backend::Method(_) => (
                PathBuf::from(PosesCsv.file_name()),
                PosesCsv.render(&context)?,
            ),
        };
        for (relative, bytes) in bop_layout_files(&context, &path, &bytes)? {
            files.add(relative, bytes);
        }
        Ok(files)
    }

    /// The summary of the run in a few lines, as run-eval prints it: the
    /// method's instances, the estimates and targets with the protocol and
    /// the headline scores, and the notes on the targets and the depth.
    pub fn summary_lines(&self) -> Vec<String> {
        let mut lines = Vec::new();
        let evaluation = &self.evaluation;
        if let Some(run) = &self.pipeline {
            lines.push(format!(
                "{} instances: {} solved, {} failed; {:.1} instances/s",
                run.instance_count(),
                run.solved.len(),
                run.failures.len(),
                run.instance_count() as f64 / run.wall_seconds.max(1e-9)
            ));
        }
        let ad = &evaluation.recall[ADD_OR_ADDS.name()];
        let settings = &evaluation.settings;
        let left_out: u64 = evaluation.left_out.values().sum();
        lines.push(format!(
            "{} estimates, {} targets ({} missed{}), protocol {}, {}: ADD(-S) {:.2}% (mean over objects), {:.2}% (over targets); \
             AR_MSSD {:.4}, AR_MSPD {:.4}",
            evaluation.estimates_read,
            evaluation.target_count(),
            evaluation.missed_count(),
            if left_out > 0 {
                format!(", {left_out} of them left out of the denominator")
            } else {
                String::new()
            },
            settings.protocol.name(),
            settings.targets.describe(),
            100.0 * ad.mean_object,
            100.0 * ad.overall,
            evaluation.ar_mssd,
            evaluation.ar_mspd
        ));
        if let (Some(vsd), Some(ar)) = (evaluation.ar_vsd, evaluation.ar_bop()) {
            lines.push(format!(
                "AR_VSD {vsd:.4}, BOP AR (mean of VSD, MSSD, MSPD) {ar:.4}"
            ));
        }
        if let Some(note) = &settings.targets_note {
            lines.push(format!("note: {note}"));
        }
        if let Some(provenance) = &self.dataset.provenance {
            lines.push(format!("dataset depth: {}", provenance.depth));
        }
        lines
    }

    /// Writes the run directory `out` ([`RunResults::files`]) as a whole:
    /// created if missing; its files that the run writes are replaced, its
    /// others (the journal) kept; a failure leaves it as it was. Returns
    /// the paths written.
    pub fn write(&self, out: &Path, bop_layout: bool) -> Result<Vec<PathBuf>> {
        let files = self.files(bop_layout)?;
        publish(&files, out, Existing::Update)?;
        Ok(files.paths_in(out))
    }
}

/// Checks that a run under `protocol` can have the BOP toolkit's layout
/// ([`RunResults::files`]): only the `bop` protocol's candidates and rules
/// are the toolkit's.
pub fn check_bop_layout(protocol: Protocol) -> Result<()> {
    if protocol == Protocol::BOP {
        return Ok(());
    }
    Err(Error::Config(format!(
        "the BOP toolkit's layout needs the bop protocol (its estimates per target and its \
         rules); this run is {}",
        protocol.name()
    )))
}

/// The method's settings and keypoints, set up for a dataset.
pub struct MethodSetup {
    /// The pipeline's settings.
    pub settings: PipelineSettings,
    /// The keypoints.
    pub keypoints: KeypointsFile,
    /// Where the keypoints come from, in words.
    pub keypoints_source: String,
}

/// The backend as outputs name it (`poses:FILE.csv`, `oracle:...`, `onnx:FILE`).
pub fn describe_backend(backend: &Backend) -> String {
    match backend {
        Backend::Poses { file } => format!("poses:{}", file.display()),
        Backend::Method(m) => m.model.describe(),
    }
}

/// Runs `config` at once, in memory (no journal).
pub fn execute(config: &RunConfig, progress: &dyn Progress) -> Result<RunResults> {
    run(config, None, progress)
}

/// Runs `config` with a journal in `journalling.dir`: each completed wave
/// of blocks is appended and synced as the run goes. With `resume`, the
/// blocks already in the journal are not computed again. On an error, a
/// journal without a completed block is removed, and so is the folder if
/// this call created it and it is empty: bad input leaves nothing behind.
pub fn execute_journalled(
    config: &RunConfig,
    journalling: &Journalling,
    progress: &dyn Progress,
) -> Result<RunResults> {
    let dir = &journalling.dir;
    let dir_existed = dir.exists();
    let outcome = run(config, Some(journalling), progress);
    if outcome.is_err() {
        let journal = dir.join(JOURNAL_FILE);
        if read_journal(&journal).is_ok_and(|c| c.waves.is_empty()) {
            let _ = std::fs::remove_file(&journal);
        }
        if !dir_existed {
            // Fails, as it should, unless the folder is empty.
            let _ = std::fs::remove_dir(dir);
        }
    }
    outcome
}

/// The work of [`execute`] and [`execute_journalled`]: the blocks a run
/// owns, computed (those not in the journal, when it keeps one), put
/// together and scored.
fn run(
    config: &RunConfig,
    journalling: Option<&Journalling>,
    progress: &dyn Progress,
) -> Result<RunResults> {
    if let Some(j) = journalling
        && j.dir.is_file()
    {
        return Err(Error::data(&j.dir, "is a file, not a folder"));
    }
    let prepared = Prepared::new(config)?;
    let (checked, parsed) = match &config.backend {
        Backend::Poses { .. } => {
            let task = Task::Localization;
            let (checked, parsed) = check::check_and_parse_with(config, task, &prepared.dataset)?;
            let parsed = check::scorable(&checked, parsed, task);
            (Some(checked), parsed)
        }
        Backend::Method(_) => (None, None),
    };
    let scoring = Scoring::new(&prepared.dataset, &prepared.protocol)?;
    let shard = journalling.and_then(|j| j.shard);
    let blocks = plan_blocks(&scoring, block_instances(config));
    let owned = owned_blocks(blocks.len(), shard);
    let journal = match journalling {
        Some(j) => {
            std::fs::create_dir_all(&j.dir).map_err(|e| Error::write(&j.dir, e))?;
            Some((j, j.dir.join(JOURNAL_FILE), config.fingerprint()?))
        }
        None => None,
    };
    let open = |estimates_read: Option<usize>| {
        let Some((j, path, fingerprint)) = &journal else {
            return Ok((None, Vec::new()));
        };
        let header = JournalHeader::new(fingerprint.clone(), j.shard, blocks.len(), estimates_read);
        if j.resume && path.is_file() {
            let (journal, done) = Journal::resume(path, &header)?;
            Ok((Some(journal), done))
        } else {
            Ok((Some(Journal::create(path, &header)?), Vec::new()))
        }
    };
    let (waves, estimates_read) = compute(
        &prepared, parsed, &scoring, &blocks, &owned, progress, &open,
    )?;
    let scored = score_waves(scoring, &blocks, &owned, waves, estimates_read)?;
    let mut results = prepared.results(scored, shard);
    results
        .warnings
        .extend(checked.and_then(|c| check::check_warning(&c, &[])));
    Ok(results)
}

/// Opens the journal of a run (none for a run in memory) given the number
/// of estimates read (for saved poses), with the waves it already holds.
type OpenJournal<'a> = dyn Fn(Option<usize>) -> Result<(Option<Journal>, Vec<Wave>)> + 'a;

/// Computes the `owned` blocks of a run that the journal does not hold yet,
/// for saved poses from the estimates `parsed` where the check gave them
/// (else read from the file). Returns every wave and, for saved poses, the
/// estimates read.
fn compute(
    prepared: &Prepared,
    parsed: Option<Vec<Estimate>>,
    scoring: &Scoring,
    blocks: &[Vec<ImageId>],
    owned: &[usize],
    progress: &dyn Progress,
    open_journal: &OpenJournal,
) -> Result<(Vec<Wave>, Option<usize>)> {
    let run = |estimates_read: Option<usize>,
               work: &(dyn Fn(usize, &[ImageId]) -> Result<BlockRecord> + Sync)| {
        let (mut journal, done) = open_journal(estimates_read)?;
        run_blocks(blocks, owned, done, journal.as_mut(), work, progress)
    };
    match (&prepared.config.backend, &prepared.method) {
        (Backend::Poses { file }, _) => {
            let candidates = match parsed {
                Some(parsed) => scoring.candidates(parsed.into_iter().map(Ok), file)?,
                None => scoring.candidates(open_bop_results(file)?, file)?,
            };
            let work = |block, images: &[ImageId]| {
                Ok(BlockRecord {
                    block,
                    pipeline: None,
                    evaluated: scoring.score_images(images, &candidates)?,
                })
            };
            Ok((run(Some(candidates.read), &work)?, Some(candidates.read)))
        }
        (Backend::Method(config), Some(method)) => {
            let model = load_model(&config.model, config.batch_size, method, &prepared.dataset)?;
            let pipeline = Pipeline::new(
                &prepared.dataset,
                model.as_ref(),
                &method.keypoints,
                &method.settings,
            )?;
            let source = Path::new("poses.csv");
            let work = |block, images: &[ImageId]| {
                let run = pipeline.solve_images(images)?;
                let estimates = run.estimates(config.omit_times);
                let candidates = scoring.candidates(estimates.into_iter().map(Ok), source)?;
                Ok(BlockRecord {
                    block,
                    evaluated: scoring.score_images(images, &candidates)?,
                    pipeline: Some(run),
                })
            };
            Ok((run(None, &work)?, None))
        }
        (Backend::Method(_), None) => Err(Error::Internal(
            "a method run without the method's settings".into(),
        )),
    }
}

/// Target instances per block: [`BLOCK_INSTANCES`], and for the method at
/// least two batches, so that a block's batches are full and run in parallel.
fn block_instances(config: &RunConfig) -> usize {
    match &config.backend {
        Backend::Poses { .. } => BLOCK_INSTANCES,
        Backend::Method(m) => BLOCK_INSTANCES.max(2 * m.batch_size),
    }
}

/// What a run (or a merge) sets up before computing anything.
struct Prepared {
    config: RunConfig,
    dataset: Dataset,
    protocol: ProtocolSettings,
    method: Option<MethodSetup>,
}

impl Prepared {
    /// Checks `config` and opens its dataset.
    fn new(config: &RunConfig) -> Result<Self> {
        config.validate()?;
        let (dataset, protocol) = scoring_setup(config)?;
        let method = match &config.backend {
            Backend::Poses { .. } => None,
            Backend::Method(m) => Some(method_setup(m, config.seed, &dataset)?),
        };
        Ok(Prepared {
            config: config.clone(),
            dataset,
            protocol,
            method,
        })
    }
}

/// The dataset of `config` as it scores it and the protocol's settings: its
/// kind, its targets selected (the protocol's, or the config's set), the
/// config's scenes kept; the protocol with the config's seed, miss rule and
/// models. Every scoring of posebench is set up here (the backend is not
/// read), so that one config scores alike wherever it is scored.
pub fn scoring_setup(config: &RunConfig) -> Result<(Dataset, ProtocolSettings)> {
    let mut dataset = open_dataset(&config.dataset, config.dataset_kind)?;
    config.protocol.check_dataset(dataset.kind)?;
    let mut protocol = config.protocol.settings(&dataset, config.seed);
    if let Some(rule) = config.misses {
        protocol.misses = rule;
    }
    protocol.models_dir.clone_from(&config.models);
    protocol.select_targets(&mut dataset, config.targets.as_ref())?;
    if !config.scenes.is_empty() {
        let scenes: BTreeSet<u32> = config.scenes.iter().copied().collect();
        dataset.retain_scenes(&scenes);
        if dataset.targets.is_empty() {
            return Err(Error::data(
                &config.dataset,
                format!("no targets in scenes {:?}", config.scenes),
            ));
        }
    }
    Ok((dataset, protocol))
}

/// The pipeline's settings and keypoints of a method run.
fn method_setup(m: &MethodConfig, seed: u64, dataset: &Dataset) -> Result<MethodSetup> {
    let (keypoints, source) = match &m.keypoints {
        Some(path) => (KeypointsFile::read(path)?, path.display().to_string()),
        None => (
            KeypointsFile::sample(dataset, ModelSet::Full, DEFAULT_KEYPOINT_COUNT)?,
            format!(
                "farthest point sampling, K = {DEFAULT_KEYPOINT_COUNT} and the centre, on models/"
            ),
        ),
    };
    let settings = PipelineSettings {
        points: m.points,
        seed,
        voting: m.voting.resolve(&m.model)?,
        refiners: m.refiners.clone(),
        masks: m
            .masks
            .clone()
            .map_or(MaskSource::Dataset, MaskSource::predicted),
    };
    Ok(MethodSetup {
        settings,
        keypoints,
        keypoints_source: source,
    })
}

/// Loads the direction model of a method run.
fn load_model<'a>(
    spec: &ModelSpec,
    batch_size: usize,
    method: &'a MethodSetup,
    dataset: &'a Dataset,
) -> Result<Box<dyn DirectionModel + 'a>> {
    Ok(match spec {
        ModelSpec::Oracle(oracle) => {
            Box::new(Oracle::new(*oracle, &dataset.images, &method.keypoints))
        }
        ModelSpec::Onnx(path) => {
            let model = OnnxModel::load(
                path,
                method.keypoints.k + 1,
                method.settings.points,
                batch_size,
            )?;
            let objects: Vec<u32> = method.keypoints.objects.keys().copied().collect();
            model.check_objects(&objects)?;
            Box::new(model)
        }
    })
}

/// Puts the waves of a run (or of every shard) together and scores them.
fn score_waves(
    scoring: Scoring,
    blocks: &[Vec<ImageId>],
    expected: &[usize],
    waves: Vec<Wave>,
    estimates_read: Option<usize>,
) -> Result<(Evaluation, Option<PipelineRun>)> {
    let assembled = assemble(blocks, expected, waves)?;
    let estimates_read = estimates_read.unwrap_or_else(|| {
        assembled
            .pipeline
            .as_ref()
            .map_or(0, |run| run.solved.len())
    });
    let evaluation = scoring.aggregate(&assembled.images, assembled.evaluated, estimates_read)?;
    Ok((evaluation, assembled.pipeline))
}

impl Prepared {
    /// The results of the run this prepared.
    fn results(
        self,
        (evaluation, pipeline): (Evaluation, Option<PipelineRun>),
        shard: Option<Shard>,
    ) -> RunResults {
        RunResults {
            warnings: run_warnings(&evaluation, &self.dataset),
            config: self.config,
            dataset: self.dataset,
            evaluation,
            pipeline,
            method: self.method,
            shard,
            threads: rayon::current_num_threads(),
        }
    }
}

/// Puts the shards of a sharded run together (their run directories, all
/// N of one run, in any order) into the whole run, which is exactly the run
/// made at once. The shards must be complete, and the run's inputs
/// unchanged since they ran.
pub fn merge(shard_dirs: &[PathBuf]) -> Result<RunResults> {
    let shards: Vec<(PathBuf, JournalContent)> = shard_dirs
        .iter()
        .map(|dir| {
            let path = dir.join(JOURNAL_FILE);
            Ok((path.clone(), read_journal(&path)?))
        })
        .collect::<Result<_>>()?;
    let Some((first_path, first)) = shards.first() else {
        return Err(Error::Config("no shards to merge".into()));
    };
    let Some(count) = first.header.shard.map(|s| s.count) else {
        return Err(Error::data(
            first_path,
            "not a shard's journal (the run was not sharded)",
        ));
    };
    let mut seen: BTreeMap<usize, &PathBuf> = BTreeMap::new();
    for (path, content) in &shards {
        if let Some(difference) = first.header.difference(&content.header) {
            return Err(Error::data(
                path,
                format!(
                    "not a shard of the run of {}: it has {difference}",
                    first_path.display()
                ),
            ));
        }
        let shard = content
            .header
            .shard
            .filter(|s| s.count == count)
            .ok_or_else(|| Error::data(path, format!("not one of {count} shards")))?;
        if let Some(other) = seen.insert(shard.index, path) {
            return Err(Error::data(
                path,
                format!("shard {shard} is given twice (also {})", other.display()),
            ));
        }
        let owned = owned_blocks(content.header.block_count, Some(shard));
        let done = content.waves.iter().map(|w| w.blocks.len()).sum::<usize>();
        if done != owned.len() {
            return Err(Error::IncompleteShard {
                path: path.clone(),
                shard: shard.to_string(),
                done,
                owned: owned.len(),
            });
        }
    }
    let missing: Vec<String> = (1..=count)
        .filter(|i| !seen.contains_key(i))
        .map(|i| format!("{i}/{count}"))
        .collect();
    if !missing.is_empty() {
        return Err(Error::Config(format!(
            "shards {} are missing",
            missing.join(", ")
        )));
    }

    let config = RunConfig::from_fingerprint(&first.header.settings, first_path)?;
    let prepared = Prepared::new(&config)?;
    let now = JournalHeader {
        settings: config.fingerprint()?,
        ..first.header.clone()
    };
    if let Some(difference) = first.header.difference(&now) {
        return Err(Error::data(
            first_path,
            format!("the inputs changed since the shards ran: they now have {difference}"),
        ));
    }
    let scoring = Scoring::new(&prepared.dataset, &prepared.protocol)?;
    let blocks = plan_blocks(&scoring, block_instances(&config));
    if blocks.len() != first.header.block_count {
        return Err(Error::data(
            &config.dataset,
            format!(
                "the dataset now has {} blocks of images, the shards {}: has it changed?",
                blocks.len(),
                first.header.block_count
            ),
        ));
    }
    let estimates_read = first.header.estimates_read;
    let waves = shards.into_iter().flat_map(|(_, c)| c.waves).collect();
    let all = owned_blocks(blocks.len(), None);
    let scored = score_waves(scoring, &blocks, &all, waves, estimates_read)?;
    Ok(prepared.results(scored, None))
}
