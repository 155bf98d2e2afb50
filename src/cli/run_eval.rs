//! `posebench run-eval`: get poses from a backend (saved poses, or the
//! method's pipeline over an oracle or an ONNX network), score them, and
//! write a run directory. The work is the library's ([`posebench::run`]);
//! this file turns the flags into a [`RunConfig`] and prints.

use std::path::PathBuf;

use anyhow::Context;
use posebench::backend::{BackendSpec, ModelSpec};
use posebench::dataset::DatasetKind;
use posebench::dataset::TargetSet;
use posebench::job::Shard;
use posebench::protocol::{MissRule, Protocol};
use posebench::run::{
    Backend, Journalling, MethodConfig, RunConfig, Task, VotingConfig, parse_refiners,
};

use super::progress::progress_bar;

/// Arguments of `run-eval`. Those that decide the results become the
/// run's [`RunConfig`]; `--out`, `--resume` and `--shard` say where and how
/// it runs.
#[derive(clap::Args, Clone)]
pub struct Args {
    /// Dataset folder: BOP (lm, lmo) or Linemod_preprocessed.
    ///
    /// A BOP folder (`lm`, `lmo`) or DenseFusion's `Linemod_preprocessed`.
    /// The layout is detected from its files; the dataset kind (and with it
    /// the symmetric objects) from its name, or `--dataset-kind`.
    #[arg(long, value_name = "DIR")]
    pub dataset: PathBuf,
    /// Pose source: poses:FILE.csv, oracle[:...] or onnx:MODEL.onnx.
    ///
    /// `poses:FILE.csv` reads a BOP results file;
    /// `oracle[:sigma_deg=S,outliers=F,seed=N]` runs the method's voting over
    /// ground-truth vectors with noise; `onnx:MODEL.onnx` runs it over a
    /// network.
    #[arg(long, value_name = "KIND:ARG")]
    pub backend: String,
    /// Output run directory (created; existing files are replaced).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Also write the BOP toolkit's error and score files.
    ///
    /// Into --out: RESULT/error=TYPE_ntop=-1/errors_SCENE.json for ad, add,
    /// adi, mssd, mspd, proj, re, te, rete (and vsd per tau with depth), and
    /// RESULT/scores_bop19.json (with --task detection,
    /// RESULT/scores_bop24.json), RESULT being the results file's name (or
    /// posebench_DATASET-SPLIT), as the toolkit's scripts read them. The bop
    /// protocol only.
    #[arg(long)]
    pub bop_layout: bool,
    /// Task scored: localization or detection
    ///
    /// `localization`: the number of instances is known, scored by recall;
    /// `detection`: every estimate counts, scored by mean average precision
    /// as eval_bop24_pose.py computes it (the bop protocol; no --misses,
    /// --resume or --shard).
    #[arg(long, value_name = "TASK", default_value = "localization", value_parser = parse_with(Task::parse))]
    pub task: Task,
    /// Protocol: bop, densefusion, pvn3d or pvnet.
    ///
    /// Each is its reference's rules (docs/protocols.md): `bop` (the BOP
    /// toolkit), `densefusion` (500 vertices drawn per frame, ADD-S estimate
    /// to ground truth, lost detections left out), `pvn3d` (2000 vertices
    /// drawn per object, a miss scored as the identity pose) or `pvnet`
    /// (every vertex, PVNet's diameters).
    #[arg(long, value_name = "NAME", default_value = "bop", value_parser = parse_with(Protocol::parse))]
    pub protocol: Protocol,
    /// Targets: bop19, classic, all, keyframes:FILE or a BOP targets FILE.
    ///
    /// `bop19` is test_targets_bop19.json, `classic` the LINEMOD test split
    /// of Linemod_preprocessed's test.txt, `all` every annotated frame,
    /// `keyframes:FILE` the YCB-Video keyframes of a keyframe.txt.
    /// Default: the protocol's reference set (bop: bop19; the others:
    /// classic on lm, all on lmo).
    #[arg(long, value_name = "SET", value_parser = parse_with(TargetSet::parse))]
    pub targets: Option<TargetSet>,
    /// A target without an estimate counts as: count, left-out or identity.
    ///
    /// `count`: wrong; `left-out`: out of the denominator (DenseFusion);
    /// `identity`: scored as the identity pose (PVN3D). Default: the
    /// protocol's rule.
    #[arg(long, value_name = "RULE", value_parser = parse_with(MissRule::parse))]
    pub misses: Option<MissRule>,
    /// Score with meshes in PVNet's layout (DIR/ape/ape.ply, ...).
    ///
    /// The meshes are in metres, in the dataset's model frame, and replace
    /// the protocol's model set: PVNet's own meshes, for the `pvnet`
    /// protocol.
    #[arg(long, value_name = "DIR")]
    pub models: Option<PathBuf>,
    /// Dataset kind (default: from the folder's name).
    ///
    /// A dataset of the BOP toolkit's catalogue (lm, lmo, tless, tudl,
    /// icbin, itodd, hb, ycbv, hope, ...; `custom`: symmetric objects from
    /// models_eval/models_info.json); it decides the symmetric objects and
    /// the split folders.
    #[arg(long, value_name = "KIND", value_parser = parse_with(DatasetKind::parse))]
    pub dataset_kind: Option<DatasetKind>,
    /// Seed of every random draw.
    ///
    /// The densefusion and pvn3d protocols' vertices, the method's point
    /// sampling and voting.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub seed: u64,
    /// Only these scenes, comma-separated ids (default: all).
    #[arg(long, value_delimiter = ',', value_name = "IDS")]
    pub scenes: Vec<u32>,
    #[command(flatten)]
    pub method: MethodArgs,
    /// Continue the interrupted run in --out.
    ///
    /// The blocks its journal (`run.journal`) holds are not computed again;
    /// the settings must be the run's. Without a journal there, the run
    /// starts from the beginning.
    #[arg(long)]
    pub resume: bool,
    /// Compute only shard I of N (posebench merge combines them).
    ///
    /// Shard I holds the blocks of images `b` with `b mod N = I - 1`, a
    /// deterministic 1/N of the targets. `posebench merge` combines the N
    /// shard directories into the whole run.
    #[arg(long, value_name = "I/N", value_parser = Shard::parse)]
    pub shard: Option<Shard>,
}

/// Settings of the method's pipeline (oracle and onnx backends).
#[derive(clap::Args, Clone)]
pub struct MethodArgs {
    /// Points sampled per instance (the paper's N).
    #[arg(long, value_name = "N", default_value_t = MethodConfig::DEFAULT_POINTS)]
    pub points: usize,
    /// Most voting hypotheses per keypoint (the paper's M).
    ///
    /// With `--ransac-confidence 1` exactly this many are drawn.
    #[arg(long, value_name = "M", default_value_t = MethodConfig::DEFAULT_HYPOTHESES)]
    pub hypotheses: usize,
    /// Vote threshold on the cosine of h - p and the vector.
    ///
    /// Default: the network's own, where its metadata records the voting
    /// it was tuned with (`posebench.voting`, as the shipped network does),
    /// else 0.999 (the paper's).
    #[arg(long, value_name = "COS")]
    pub theta: Option<f64>,
    /// Stop drawing hypotheses at this RANSAC confidence.
    ///
    /// With 1 every keypoint draws `--hypotheses`.
    #[arg(long, value_name = "P", default_value_t = MethodConfig::DEFAULT_CONFIDENCE)]
    pub ransac_confidence: f64,
    /// Re-fit each voted keypoint by least squares over its voters.
    ///
    /// `--vote-refine` alone means true. Default: the network's own, where
    /// its metadata records it (`posebench.voting`), else false.
    #[arg(
        long,
        value_name = "BOOL",
        num_args = 0..=1,
        default_missing_value = "true",
        hide_possible_values = true
    )]
    pub vote_refine: Option<bool>,
    /// Refiners in order: icp, net:MODEL.onnx[,iterations=N].
    ///
    /// Stages separated by commas, applied in order: `icp` is point-to-point
    /// ICP against the observed points; `net:MODEL.onnx` is the paper's
    /// learned iterative refiner (DenseFusion's refinement network, exported
    /// by `scripts/train_refiner.py`), `iterations=N` after it sets its
    /// iterations (default 2). `net:refiner.onnx,icp` runs the network, then
    /// ICP.
    #[arg(long, value_name = "STAGES", default_value = "none")]
    pub refine: String,
    /// Predicted masks instead of the dataset's visible masks.
    ///
    /// `DIR/{scene_id:06}/{im_id:06}_{obj_id:06}.png` (non-zero = the
    /// object), or DenseFusion's `segnet_results`
    /// (`DIR/{obj_id:02}_label/{im_id:04}_label.png`, 255 = the object) when
    /// DIR holds `NN_label` folders. A missing file is a missed detection.
    #[arg(long, value_name = "DIR")]
    pub masks: Option<PathBuf>,
    /// Keypoints JSON from prepare-data keypoints.
    ///
    /// Default: 8 farthest-point keypoints and the centre of each `models/`
    /// mesh, computed now.
    #[arg(long, value_name = "FILE.json")]
    pub keypoints: Option<PathBuf>,
    /// Instances per network call (onnx backend).
    #[arg(long, value_name = "N", default_value_t = MethodConfig::DEFAULT_BATCH_SIZE)]
    pub batch_size: usize,
    /// Write -1 (unknown) in the time column of poses.csv.
    ///
    /// Reruns then give byte-identical files.
    #[arg(long)]
    pub omit_times: bool,
}

/// A flag's value parsed by the library's parser of that name, with the
/// library's message (which lists the valid names).
pub(super) fn parse_with<T>(
    parse: fn(&str) -> posebench::Result<T>,
) -> impl Fn(&str) -> Result<T, String> + Clone {
    move |s| parse(s).map_err(|e| e.to_string())
}

/// Runs `run-eval` and prints its summary.
pub fn run(args: Args) -> anyhow::Result<()> {
    let config = args.config()?;
    let (written, warnings, lines) = if args.task == Task::Detection {
        anyhow::ensure!(
            !args.resume && args.shard.is_none(),
            "--task detection scores a run whole, in about a second per 20,000 estimates: it \
             takes neither --resume nor --shard"
        );
        let results = posebench::run::execute_detection(&config, &progress_bar())?;
        let written = results.write(&args.out, args.bop_layout);
        (written, results.warnings.clone(), results.summary_lines())
    } else {
        if args.bop_layout {
            posebench::run::check_bop_layout(config.protocol).context("--bop-layout")?;
        }
        let resume = args.resume && Journalling::journal_in(&args.out);
        if args.resume && !resume {
            eprintln!(
                "note: {} has no journal to resume from: starting the run",
                args.out.display()
            );
        }
        let journalling = Journalling {
            dir: args.out.clone(),
            resume,
            shard: args.shard,
        };
        let results = posebench::run::execute_journalled(&config, &journalling, &progress_bar())?;
        let written = results.write(&args.out, args.bop_layout);
        (written, results.warnings.clone(), results.summary_lines())
    };
    written.with_context(|| format!("writing the run directory {}", args.out.display()))?;
    print_summary(&warnings, &lines);
    println!("wrote {}", args.out.display());
    Ok(())
}

impl Args {
    /// The run's config from the flags.
    pub(super) fn config(&self) -> anyhow::Result<RunConfig> {
        let backend = self.method.backend(&self.backend)?;
        Ok(RunConfig {
            dataset: self.dataset.clone(),
            protocol: self.protocol,
            dataset_kind: self.dataset_kind,
            seed: self.seed,
            scenes: self.scenes.clone(),
            targets: self.targets.clone(),
            misses: self.misses,
            models: self.models.clone(),
            backend,
        })
    }
}

impl MethodArgs {
    /// The backend named `KIND:ARG` (`--backend`), with these settings of
    /// the method when it is a direction model.
    pub(super) fn backend(&self, spec: &str) -> anyhow::Result<Backend> {
        Ok(match BackendSpec::parse(spec)? {
            BackendSpec::Poses(file) => Backend::Poses { file },
            BackendSpec::Model(model) => Backend::Method(Box::new(self.config(model)?)),
        })
    }

    /// The method's config for `model` from the flags; the voting settings
    /// left open are resolved by the library ([`VotingConfig::resolve`]).
    fn config(&self, model: ModelSpec) -> anyhow::Result<MethodConfig> {
        Ok(MethodConfig {
            points: self.points,
            voting: VotingConfig {
                hypotheses: self.hypotheses,
                theta: self.theta,
                confidence: self.ransac_confidence,
                refine: self.vote_refine,
            },
            model,
            refiners: parse_refiners(&self.refine)?,
            masks: self.masks.clone(),
            keypoints: self.keypoints.clone(),
            batch_size: self.batch_size,
            omit_times: self.omit_times,
        })
    }
}

/// Prints the summary lines of a run ([`posebench::run::RunResults::summary_lines`]), and
/// its warnings on stderr.
pub(super) fn print_summary(warnings: &[String], lines: &[String]) {
    for warning in warnings {
        eprintln!("warning: {warning}");
    }
    for line in lines {
        println!("{line}");
    }
}
