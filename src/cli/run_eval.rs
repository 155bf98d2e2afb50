//! `posebench run-eval`: get poses from a backend (saved poses, or the
//! method's pipeline over an oracle or an ONNX network), score them, and
//! write a run directory.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::Context;
use posebench::backend::onnx::{DEFAULT_BATCH, OnnxModel};
use posebench::backend::{BackendSpec, DirectionModel, ModelSpec, Oracle};
use posebench::dataset::{Dataset, DatasetKind, ImageId, ModelSet, open_dataset};
use posebench::estimates::open_bop_results;
use posebench::evaluation::{Criterion, Evaluation, Scoring};
use posebench::job::journal::{JOURNAL_FILE, Journal, JournalHeader, Wave, read_journal};
use posebench::job::{BlockRecord, Shard, assemble, owned_blocks, plan_blocks, run_blocks};
use posebench::keypoints::DEFAULT_KEYPOINT_COUNT;
use posebench::keypoints::KeypointsFile;
use posebench::pipeline::icp::IcpSettings;
use posebench::pipeline::voting::{
    DEFAULT_CONFIDENCE, DEFAULT_HYPOTHESES, DEFAULT_THETA, VotingSettings,
};
use posebench::pipeline::{MaskSource, Pipeline, PipelineRun, PipelineSettings};
use posebench::prepare::samples::DEFAULT_POINT_COUNT;
use posebench::protocol::{Protocol, ProtocolSettings};
use posebench::report::{PipelineContext, RunContext, write_run};
use serde::{Deserialize, Serialize};

use super::progress::progress_bar;

/// Arguments of `run-eval`. Those that decide the results are recorded in
/// the run's journal ([`run_settings`]); `--out`, `--resume` and `--shard`
/// are not.
#[derive(clap::Args, Clone, Serialize, Deserialize)]
pub struct Args {
    /// Dataset folder: BOP (`lm`, `lmo`) or DenseFusion's `Linemod_preprocessed`.
    #[arg(long, value_name = "DIR")]
    pub dataset: PathBuf,
    /// Where the poses come from: `poses:FILE.csv` (a BOP results file),
    /// `oracle[:sigma_deg=S,outliers=F,seed=N]` (ground-truth vectors with
    /// noise, through the method's voting) or `onnx:MODEL.onnx` (a network,
    /// through the method's voting).
    #[arg(long, value_name = "KIND:ARG")]
    pub backend: String,
    /// Output run directory (created; existing files are replaced).
    #[arg(long, value_name = "DIR")]
    #[serde(skip)]
    pub out: PathBuf,
    /// Evaluation protocol: `bop` (models_eval, every vertex, ADD-S ground
    /// truth to estimate) or `densefusion` (models, 500 seeded vertices,
    /// ADD-S estimate to ground truth, symmetric {10, 11}).
    #[arg(long, default_value = "bop", value_parser = parse_protocol)]
    #[serde(with = "protocol_name")]
    pub protocol: Protocol,
    /// Dataset kind (`lm` or `lmo`); decides the symmetric objects. Default:
    /// inferred from the dataset folder's name.
    #[arg(long, value_parser = parse_kind)]
    #[serde(with = "kind_name")]
    pub dataset_kind: Option<DatasetKind>,
    /// Seed of every random draw: the densefusion protocol's vertices, the
    /// pipeline's point sampling and voting.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Only these scenes (comma-separated ids). Default: all.
    #[arg(long, value_delimiter = ',', value_name = "IDS")]
    pub scenes: Vec<u32>,
    #[command(flatten)]
    pub method: MethodArgs,
    /// Continue the interrupted run in `--out` from the blocks its journal
    /// (`run.journal`) holds; the settings must be the run's. Without a
    /// journal there, the run starts from the beginning.
    #[arg(long)]
    #[serde(skip)]
    pub resume: bool,
    /// Compute only shard I of N: the blocks of images `b` with
    /// `b mod N = I - 1` (a deterministic 1/N of the targets). `posebench
    /// merge` combines the N shard directories into the whole run.
    #[arg(long, value_name = "I/N", value_parser = Shard::parse)]
    #[serde(skip)]
    pub shard: Option<Shard>,
}

/// Serde of a protocol by its name.
mod protocol_name {
    use posebench::protocol::Protocol;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(p: &Protocol, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(p.name())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Protocol, D::Error> {
        let name = String::deserialize(d)?;
        Protocol::parse(&name).ok_or_else(|| serde::de::Error::custom(format!("protocol {name}")))
    }
}

/// Serde of an optional dataset kind by its name.
mod kind_name {
    use posebench::dataset::DatasetKind;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(k: &Option<DatasetKind>, s: S) -> Result<S::Ok, S::Error> {
        match k {
            Some(k) => s.serialize_some(k.name()),
            None => s.serialize_none(),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<DatasetKind>, D::Error> {
        Option::<String>::deserialize(d)?
            .map(|name| {
                DatasetKind::parse(&name)
                    .ok_or_else(|| serde::de::Error::custom(format!("dataset kind {name}")))
            })
            .transpose()
    }
}

/// Settings of the method's pipeline (oracle and onnx backends).
#[derive(clap::Args, Clone, Serialize, Deserialize)]
pub struct MethodArgs {
    /// Points sampled per instance (the paper's N).
    #[arg(long, default_value_t = DEFAULT_POINT_COUNT)]
    pub points: usize,
    /// The most voting hypotheses per keypoint (the paper's M). With
    /// `--ransac-confidence 1` exactly this many are drawn.
    #[arg(long, default_value_t = DEFAULT_HYPOTHESES)]
    pub hypotheses: usize,
    /// Vote threshold on the cosine between `h - p` and the vector.
    #[arg(long, default_value_t = DEFAULT_THETA)]
    pub theta: f64,
    /// Stop drawing hypotheses once this RANSAC confidence is reached
    /// (1: always draw `--hypotheses`).
    #[arg(long, default_value_t = DEFAULT_CONFIDENCE)]
    pub ransac_confidence: f64,
    /// Re-estimate each voted keypoint by least squares over its voters.
    #[arg(long)]
    pub vote_refine: bool,
    /// Pose refinement: `none` or `icp` (point-to-point against the observed points).
    #[arg(long, default_value = "none", value_parser = ["none", "icp"])]
    pub refine: String,
    /// Predicted masks, `DIR/{scene_id:06}/{im_id:06}_{obj_id:06}.png`,
    /// instead of the dataset's visible masks.
    #[arg(long, value_name = "DIR")]
    pub masks: Option<PathBuf>,
    /// Keypoints JSON (from `prepare-data keypoints`). Default: 8
    /// farthest-point keypoints and the centre of each `models/` mesh.
    #[arg(long, value_name = "FILE.json")]
    pub keypoints: Option<PathBuf>,
    /// Instances per network call (onnx backend).
    #[arg(long, default_value_t = DEFAULT_BATCH)]
    pub batch_size: usize,
    /// Write -1 (unknown) in the time column of poses.csv, so that reruns
    /// give byte-identical files.
    #[arg(long)]
    pub omit_times: bool,
}

pub(super) fn parse_protocol(s: &str) -> Result<Protocol, String> {
    Protocol::parse(s).ok_or_else(|| format!("unknown protocol '{s}' (bop or densefusion)"))
}

pub(super) fn parse_kind(s: &str) -> Result<DatasetKind, String> {
    DatasetKind::parse(s).ok_or_else(|| format!("unknown dataset kind '{s}' (lm or lmo)"))
}

/// Runs `run-eval` and prints its summary.
pub fn run(args: Args) -> anyhow::Result<()> {
    let outcome = execute(&args)?;
    print_summary(&outcome);
    println!("wrote {}", args.out.display());
    Ok(())
}

/// What a run-eval produced, for printing.
pub(super) struct Outcome {
    /// The scores.
    pub evaluation: Evaluation,
    /// The pipeline run, if the method made the poses.
    pub pipeline: Option<PipelineRun>,
    /// The dataset's depth provenance, if posebench made it.
    pub depth: Option<String>,
}

/// Runs `run-eval` without printing. On an error, a journal without a
/// completed block is removed, and so is `--out` if the run created it and
/// it is empty: bad input leaves no output. A journal with completed blocks
/// stays, for `--resume` once the input is mended.
pub(super) fn execute(args: &Args) -> anyhow::Result<Outcome> {
    let out_existed = args.out.exists();
    let outcome = compute(args);
    if outcome.is_err() {
        let journal = args.out.join(JOURNAL_FILE);
        if read_journal(&journal).is_ok_and(|c| c.waves.is_empty()) {
            let _ = std::fs::remove_file(&journal);
        }
        if !out_existed {
            // Fails, as it should, unless the folder is empty.
            let _ = std::fs::remove_dir(&args.out);
        }
    }
    outcome
}

/// The work of [`execute`].
fn compute(args: &Args) -> anyhow::Result<Outcome> {
    let prepared = Prepared::new(args)?;
    let scoring = Scoring::new(&prepared.dataset, &prepared.protocol)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create the run directory {}", args.out.display()))?;
    let journal_path = args.out.join(JOURNAL_FILE);
    let settings = run_settings(args, &prepared.backend)?;
    let progress = progress_bar();
    let poses_path = args.out.join("poses.csv");
    let blocks = plan_blocks(&scoring, block_instances(args, &prepared.backend));
    let owned = owned_blocks(blocks.len(), args.shard);
    // The blocks of the journal in --out (with --resume), then the others.
    let run_journalled = |estimates_read: Option<usize>,
                          work: &(
                               dyn Fn(usize, &[ImageId]) -> posebench::Result<BlockRecord> + Sync
                           )| {
        let header = JournalHeader::new(settings.clone(), args.shard, blocks.len(), estimates_read);
        let (mut journal, done) = open_journal(args, &journal_path, &header)?;
        anyhow::Ok(run_blocks(
            &blocks,
            &owned,
            done,
            &mut journal,
            work,
            &progress,
        )?)
    };
    let (waves, estimates_read) = match (&prepared.backend, &prepared.method) {
        (BackendSpec::Poses(path), _) => {
            let candidates = scoring.candidates(open_bop_results(path)?, path)?;
            let work = |block, images: &[ImageId]| {
                Ok(BlockRecord {
                    block,
                    pipeline: None,
                    evaluated: scoring.score_images(images, &candidates)?,
                })
            };
            (
                run_journalled(Some(candidates.read), &work)?,
                Some(candidates.read),
            )
        }
        (BackendSpec::Model(spec), Some(method)) => {
            let model = load_model(spec, method, args, &prepared.dataset)?;
            let pipeline = Pipeline::new(
                &prepared.dataset,
                model.as_ref(),
                &method.keypoints,
                &method.settings,
            )?;
            let work = |block, images: &[ImageId]| {
                let run = pipeline.solve_images(images)?;
                let estimates = run.estimates(args.method.omit_times);
                let candidates = scoring.candidates(estimates.into_iter().map(Ok), &poses_path)?;
                Ok(BlockRecord {
                    block,
                    evaluated: scoring.score_images(images, &candidates)?,
                    pipeline: Some(run),
                })
            };
            (run_journalled(None, &work)?, None)
        }
        (BackendSpec::Model(_), None) => {
            anyhow::bail!("internal: a model backend without the method's settings")
        }
    };
    finish(
        args,
        &prepared,
        scoring,
        &blocks,
        &owned,
        waves,
        estimates_read,
    )
}

/// Target instances per block of a run over saved poses.
const BLOCK_INSTANCES: usize = 64;

/// Target instances per block: [`BLOCK_INSTANCES`], and for the method at
/// least two batches, so that a block's batches are full and run in parallel.
pub(super) fn block_instances(args: &Args, backend: &BackendSpec) -> usize {
    match backend {
        BackendSpec::Poses(_) => BLOCK_INSTANCES,
        BackendSpec::Model(_) => BLOCK_INSTANCES.max(2 * args.method.batch_size),
    }
}

/// What a run (or a merge) sets up before computing anything.
pub(super) struct Prepared {
    /// The dataset, its scenes filtered.
    pub dataset: Dataset,
    /// The protocol's settings.
    pub protocol: ProtocolSettings,
    /// The backend.
    pub backend: BackendSpec,
    /// The method's settings and keypoints (model backends).
    pub method: Option<MethodSetup>,
}

/// The method's settings and keypoints.
pub(super) struct MethodSetup {
    /// The pipeline's settings.
    pub settings: PipelineSettings,
    /// The keypoints.
    pub keypoints: KeypointsFile,
    /// Where the keypoints come from, in words.
    pub keypoints_source: String,
}

impl Prepared {
    /// Opens the dataset and checks the settings of `args`.
    pub fn new(args: &Args) -> anyhow::Result<Self> {
        let backend = BackendSpec::parse(&args.backend)?;
        if args.out.is_file() {
            anyhow::bail!("--out {} is a file, not a folder", args.out.display());
        }
        let mut dataset = open_dataset(&args.dataset, args.dataset_kind)?;
        if !args.scenes.is_empty() {
            let scenes: BTreeSet<u32> = args.scenes.iter().copied().collect();
            dataset.retain_scenes(&scenes);
            anyhow::ensure!(
                !dataset.targets.is_empty(),
                "{}: no targets in scenes {:?}",
                args.dataset.display(),
                args.scenes
            );
        }
        let protocol = args.protocol.settings(dataset.kind, args.seed);
        let method = match &backend {
            BackendSpec::Poses(_) => None,
            BackendSpec::Model(_) => Some(method_setup(args, &dataset)?),
        };
        Ok(Prepared {
            dataset,
            protocol,
            backend,
            method,
        })
    }
}

/// Loads the direction model of a model backend.
fn load_model<'a>(
    spec: &ModelSpec,
    method: &'a MethodSetup,
    args: &Args,
    dataset: &'a Dataset,
) -> anyhow::Result<Box<dyn DirectionModel + 'a>> {
    Ok(match spec {
        ModelSpec::Oracle(oracle) => {
            Box::new(Oracle::new(*oracle, &dataset.images, &method.keypoints))
        }
        ModelSpec::Onnx(path) => {
            let model = OnnxModel::load(
                path,
                method.keypoints.k + 1,
                method.settings.points,
                args.method.batch_size,
            )?;
            let objects: Vec<u32> = method.keypoints.objects.keys().copied().collect();
            model.check_objects(&objects)?;
            Box::new(model)
        }
    })
}

/// Starts the run's journal, or continues it with `--resume` (a new one
/// when there is none to continue).
fn open_journal(
    args: &Args,
    path: &Path,
    header: &JournalHeader,
) -> anyhow::Result<(Journal, Vec<Wave>)> {
    if args.resume && path.is_file() {
        return Ok(Journal::resume(path, header)?);
    }
    if args.resume {
        eprintln!(
            "note: {} has no journal to resume from: starting the run",
            args.out.display()
        );
    }
    Ok((Journal::create(path, header)?, Vec::new()))
}

/// Puts the waves of a run (or of every shard) together, scores them and
/// writes the run directory `args.out`.
pub(super) fn finish(
    args: &Args,
    prepared: &Prepared,
    scoring: Scoring,
    blocks: &[Vec<ImageId>],
    expected: &[usize],
    waves: Vec<Wave>,
    estimates_read: Option<usize>,
) -> anyhow::Result<Outcome> {
    let assembled = assemble(blocks, expected, waves)?;
    let estimates_read = estimates_read.unwrap_or_else(|| {
        assembled
            .pipeline
            .as_ref()
            .map_or(0, |run| run.solved.len())
    });
    let evaluation = scoring.aggregate(&assembled.images, assembled.evaluated, estimates_read)?;
    let run = RunContext {
        evaluation: &evaluation,
        dataset: &prepared.dataset,
        backend: prepared.backend.describe(),
        shard: args.shard,
        pipeline: match (&assembled.pipeline, &prepared.method) {
            (Some(run), Some(method)) => Some(PipelineContext {
                run,
                settings: &method.settings,
                keypoints_source: method.keypoints_source.clone(),
                omit_times: args.method.omit_times,
                threads: rayon::current_num_threads(),
            }),
            _ => None,
        },
    };
    write_run(&args.out, &run)
        .with_context(|| format!("writing the run directory {}", args.out.display()))?;
    Ok(Outcome {
        evaluation,
        pipeline: assembled.pipeline,
        depth: prepared
            .dataset
            .provenance
            .as_ref()
            .map(|p| p.depth.clone()),
    })
}

/// The settings of a run as a JSON object: every argument that decides its
/// results, and the SHA-256 of the files it reads but the dataset (the
/// results file or network, the keypoints), so that a changed input is
/// never mixed into a resumed or merged run.
pub(super) fn run_settings(args: &Args, backend: &BackendSpec) -> anyhow::Result<String> {
    let mut value = serde_json::to_value(args).context("recording the run's settings")?;
    let mut inputs = serde_json::Map::new();
    let backend_file = match backend {
        BackendSpec::Poses(path) | BackendSpec::Model(ModelSpec::Onnx(path)) => Some(path),
        BackendSpec::Model(ModelSpec::Oracle(_)) => None,
    };
    for (name, path) in [
        ("backend", backend_file),
        ("keypoints", args.method.keypoints.as_ref()),
    ] {
        if let Some(path) = path {
            inputs.insert(name.to_string(), sha256_of(path)?.into());
        }
    }
    value["input_sha256"] = inputs.into();
    Ok(value.to_string())
}

/// The arguments recorded in [`run_settings`].
pub(super) fn args_of_settings(settings: &str) -> anyhow::Result<Args> {
    let mut value: serde_json::Value = serde_json::from_str(settings)?;
    if let Some(map) = value.as_object_mut() {
        map.remove("input_sha256");
    }
    Ok(serde_json::from_value(value)?)
}

/// The SHA-256 of a file, in hex.
fn sha256_of(path: &Path) -> anyhow::Result<String> {
    use sha2::Digest;
    use std::io::Read;
    let mut file =
        std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut hasher = sha2::Sha256::new();
    let mut buffer = vec![0u8; 1 << 16];
    loop {
        let n = file
            .read(&mut buffer)
            .with_context(|| format!("cannot read {}", path.display()))?;
        if n == 0 {
            break;
        }
        hasher.update(&buffer[..n]);
    }
    Ok(hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect())
}

/// The pipeline's settings and keypoints from the arguments.
fn method_setup(args: &Args, dataset: &Dataset) -> anyhow::Result<MethodSetup> {
    let m = &args.method;
    anyhow::ensure!(m.points > 0, "--points must be at least 1");
    anyhow::ensure!(m.hypotheses > 0, "--hypotheses must be at least 1");
    anyhow::ensure!(
        (-1.0..=1.0).contains(&m.theta),
        "--theta {} is not a cosine (between -1 and 1)",
        m.theta
    );
    anyhow::ensure!(
        m.ransac_confidence > 0.0 && m.ransac_confidence <= 1.0,
        "--ransac-confidence {} is not in (0, 1]",
        m.ransac_confidence
    );
    anyhow::ensure!(m.batch_size > 0, "--batch-size must be at least 1");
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
        seed: args.seed,
        voting: VotingSettings {
            hypotheses: m.hypotheses,
            theta: m.theta,
            confidence: m.ransac_confidence,
            refine: m.vote_refine,
        },
        icp: (m.refine == "icp").then(IcpSettings::default),
        masks: m
            .masks
            .clone()
            .map_or(MaskSource::Dataset, MaskSource::Predicted),
    };
    Ok(MethodSetup {
        settings,
        keypoints,
        keypoints_source: source,
    })
}

/// Prints the one-line summary of a run.
pub(super) fn print_summary(outcome: &Outcome) {
    let evaluation = &outcome.evaluation;
    if let Some(run) = &outcome.pipeline {
        println!(
            "{} instances: {} solved, {} failed; {:.1} instances/s",
            run.instance_count(),
            run.solved.len(),
            run.failures.len(),
            run.instance_count() as f64 / run.wall_seconds.max(1e-9)
        );
    }
    let ad = &evaluation.recall[&Criterion::Ad];
    println!(
        "{} estimates, {} targets ({} missed), protocol {}: ADD(-S) {:.2}% (mean over objects), {:.2}% (over targets); \
         AR_MSSD {:.4}, AR_MSPD {:.4}",
        evaluation.estimates_read,
        evaluation.target_count(),
        evaluation.missed_count(),
        evaluation.settings.protocol.name(),
        100.0 * ad.mean_object,
        100.0 * ad.overall,
        evaluation.ar_mssd,
        evaluation.ar_mspd
    );
    if let (Some(vsd), Some(ar)) = (evaluation.ar_vsd, evaluation.ar_bop()) {
        println!("AR_VSD {vsd:.4}, BOP AR (mean of VSD, MSSD, MSPD) {ar:.4}");
    }
    if let Some(depth) = &outcome.depth {
        println!("dataset depth: {depth}");
    }
}
