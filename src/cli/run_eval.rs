//! `posebench run-eval`: get poses from a backend (saved poses, or the
//! method's pipeline over an oracle or an ONNX network), score them, and
//! write a run directory.

use std::collections::BTreeSet;
use std::path::PathBuf;

use anyhow::Context;
use posebench::backend::onnx::{DEFAULT_BATCH, OnnxModel};
use posebench::backend::{BackendSpec, DirectionModel, ModelSpec, Oracle};
use posebench::dataset::{Dataset, DatasetKind, ModelSet, open_dataset};
use posebench::estimates::{Estimate, read_bop_results};
use posebench::evaluation::{Criterion, Evaluation, evaluate};
use posebench::keypoints::DEFAULT_KEYPOINT_COUNT;
use posebench::pipeline::icp::IcpSettings;
use posebench::pipeline::voting::{
    DEFAULT_CONFIDENCE, DEFAULT_HYPOTHESES, DEFAULT_THETA, VotingSettings,
};
use posebench::pipeline::{MaskSource, PipelineRun, PipelineSettings, run_pipeline};
use posebench::prepare::keypoints::KeypointsFile;
use posebench::prepare::samples::DEFAULT_POINT_COUNT;
use posebench::protocol::Protocol;
use posebench::report::{PipelineContext, RunContext, write_run};

use super::progress::progress_bar;

/// Arguments of `run-eval`.
#[derive(clap::Args, Clone)]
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
    pub out: PathBuf,
    /// Evaluation protocol: `bop` (models_eval, every vertex, ADD-S ground
    /// truth to estimate) or `densefusion` (models, 500 seeded vertices,
    /// ADD-S estimate to ground truth, symmetric {10, 11}).
    #[arg(long, default_value = "bop", value_parser = parse_protocol)]
    pub protocol: Protocol,
    /// Dataset kind (`lm` or `lmo`); decides the symmetric objects. Default:
    /// inferred from the dataset folder's name.
    #[arg(long, value_parser = parse_kind)]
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
}

/// Settings of the method's pipeline (oracle and onnx backends).
#[derive(clap::Args, Clone)]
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

/// Runs `run-eval` without printing.
pub(super) fn execute(args: &Args) -> anyhow::Result<Outcome> {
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
    let settings = args.protocol.settings(dataset.kind, args.seed);
    let progress = progress_bar();
    let (estimates, source, pipeline) = match &backend {
        BackendSpec::Poses(path) => (read_bop_results(path)?, path.clone(), None),
        BackendSpec::Model(spec) => {
            let (pipeline_settings, keypoints, keypoints_source) = method_setup(args, &dataset)?;
            let model: Box<dyn DirectionModel + '_> = match spec {
                ModelSpec::Oracle(oracle) => {
                    Box::new(Oracle::new(*oracle, &dataset.images, &keypoints))
                }
                ModelSpec::Onnx(path) => {
                    let model = OnnxModel::load(
                        path,
                        keypoints.k + 1,
                        pipeline_settings.points,
                        args.method.batch_size,
                    )?;
                    let objects: Vec<u32> = keypoints.objects.keys().copied().collect();
                    model.check_objects(&objects)?;
                    Box::new(model)
                }
            };
            let run = run_pipeline(
                &dataset,
                model.as_ref(),
                &keypoints,
                &pipeline_settings,
                &progress,
            )?;
            let estimates: Vec<Estimate> = run.estimates(args.method.omit_times);
            (
                estimates,
                args.out.join("poses.csv"),
                Some((run, pipeline_settings, keypoints_source)),
            )
        }
    };
    let evaluation = evaluate(&dataset, &estimates, &source, &settings, &progress)?;
    let run = RunContext {
        evaluation: &evaluation,
        dataset: &dataset,
        backend: backend.describe(),
        pipeline: pipeline.as_ref().map(|(run, s, source)| PipelineContext {
            run,
            settings: s,
            keypoints_source: source.clone(),
            omit_times: args.method.omit_times,
            threads: rayon::current_num_threads(),
        }),
    };
    write_run(&args.out, &run)
        .with_context(|| format!("writing the run directory {}", args.out.display()))?;
    Ok(Outcome {
        evaluation,
        pipeline: pipeline.map(|(run, _, _)| run),
        depth: dataset.provenance.as_ref().map(|p| p.depth.clone()),
    })
}

/// The pipeline's settings and keypoints from the arguments.
fn method_setup(
    args: &Args,
    dataset: &Dataset,
) -> anyhow::Result<(PipelineSettings, KeypointsFile, String)> {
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
    Ok((settings, keypoints, source))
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
