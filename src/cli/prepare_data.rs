//! `posebench prepare-data`: keypoints, rendered ground truth, training samples.

use std::path::PathBuf;

use posebench::backend::onnx::DEFAULT_CROP_SIZE;
use posebench::dataset::{DatasetKind, ModelSet, Split, open_dataset, open_dataset_split};
use posebench::keypoints::DEFAULT_KEYPOINT_COUNT;
use posebench::keypoints::KeypointsFile;
use posebench::output::write_atomic;
use posebench::prepare::render_gt::render_ground_truth;
use posebench::prepare::samples::{
    DEFAULT_POINT_COUNT, SampleSettings, manifest_path, write_samples,
};

use super::progress::progress_bar;

/// Arguments of `prepare-data`.
#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Subcommand)]
enum Command {
    /// Farthest-point keypoints (K plus the centre) of every model, as JSON.
    #[command(after_help = "Example:\n  \
        posebench prepare-data keypoints --dataset ../shared/lmo --out results/keypoints.json")]
    Keypoints(KeypointArgs),
    /// A copy of a BOP dataset with depth and masks rendered from its ground truth.
    #[command(after_help = "Example:\n  \
        posebench prepare-data render-gt --dataset ../shared/lmo --out results/lmo-rendered")]
    RenderGt(RenderGtArgs),
    /// Training targets: scene points and their unit vectors to the keypoints (.npz).
    #[command(
        after_help = "Example:\n  \
            posebench prepare-data samples --dataset results/demo/synthetic --out results/samples.npz",
        after_long_help = "Examples:\n  \
            posebench prepare-data samples --dataset results/demo/synthetic --out results/samples.npz\n  \
            posebench prepare-data samples --dataset data/synth --split train --points 1000 --crop-size 64 --out train.npz"
    )]
    Samples(SampleArgs),
}

#[derive(clap::Args)]
struct DatasetArgs {
    /// Dataset folder: BOP (lm, lmo) or Linemod_preprocessed.
    #[arg(long, value_name = "DIR")]
    dataset: PathBuf,
    /// Dataset kind (default: from the folder's name).
    ///
    /// A dataset of the BOP toolkit's catalogue (lm, lmo, tless, ycbv, ...,
    /// or custom). Without it, the kind comes from the folder's name, its
    /// posebench.json, or a models_eval/models_info.json (custom).
    #[arg(long, value_name = "KIND", value_parser = super::run_eval::parse_with(posebench::dataset::DatasetKind::parse))]
    dataset_kind: Option<DatasetKind>,
}

#[derive(clap::Args)]
struct KeypointArgs {
    #[command(flatten)]
    dataset: DatasetArgs,
    /// Output JSON file.
    #[arg(long, value_name = "FILE.json")]
    out: PathBuf,
    /// Farthest-point keypoints per model (the centre is added).
    #[arg(long, value_name = "K", default_value_t = DEFAULT_KEYPOINT_COUNT)]
    k: usize,
    /// Sample the evaluation meshes (models_eval/), not models/.
    #[arg(long)]
    models_eval: bool,
}

#[derive(clap::Args)]
struct RenderGtArgs {
    #[command(flatten)]
    dataset: DatasetArgs,
    /// Output dataset folder (must not exist).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

#[derive(clap::Args)]
struct SampleArgs {
    #[command(flatten)]
    dataset: DatasetArgs,
    /// Which split to sample: test or train.
    #[arg(long, value_name = "SPLIT", default_value = "test", value_parser = parse_split)]
    split: Split,
    /// Output .npz file (a .json manifest is written beside it).
    #[arg(long, value_name = "FILE.npz")]
    out: PathBuf,
    /// Keypoints JSON from prepare-data keypoints.
    ///
    /// Default: farthest point sampling of 8 keypoints on `models/`,
    /// computed now.
    #[arg(long, value_name = "FILE.json")]
    keypoints: Option<PathBuf>,
    /// Points per instance.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_POINT_COUNT)]
    points: usize,
    /// Seed of the point selection.
    #[arg(long, value_name = "N", default_value_t = 0)]
    seed: u64,
    /// Side of the RGB crops for the network (px).
    #[arg(long, value_name = "S", default_value_t = DEFAULT_CROP_SIZE)]
    crop_size: usize,
    /// Only these scenes, comma-separated ids (default: all).
    ///
    /// `synth --fused-images` puts its fused training images in scenes 3
    /// and 4: `--scenes 1,2` samples the plain ones, `--scenes 3,4` the
    /// fused ones (`scripts/train.py --fused` mixes two such files).
    #[arg(long, value_delimiter = ',', value_name = "IDS")]
    scenes: Vec<u32>,
}

fn parse_split(s: &str) -> Result<Split, String> {
    Split::parse(s).ok_or_else(|| format!("unknown split '{s}' (test or train)"))
}

/// Runs `prepare-data`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        Command::Keypoints(a) => {
            let dataset = open_dataset(&a.dataset.dataset, a.dataset.dataset_kind)?;
            let set = if a.models_eval {
                ModelSet::Eval
            } else {
                ModelSet::Full
            };
            let file = KeypointsFile::sample(&dataset, set, a.k)?;
            write_atomic(&a.out, &file.to_json())?;
            println!(
                "wrote {}: {} objects, {} + 1 keypoints each",
                a.out.display(),
                file.objects.len(),
                file.k
            );
        }
        Command::RenderGt(a) => {
            let dataset = open_dataset(&a.dataset.dataset, a.dataset.dataset_kind)?;
            let images = render_ground_truth(&dataset, &a.out, &progress_bar())?;
            println!(
                "wrote {}: depth and masks of {images} images rendered from the ground truth",
                a.out.display()
            );
        }
        Command::Samples(a) => {
            let mut dataset =
                open_dataset_split(&a.dataset.dataset, a.dataset.dataset_kind, a.split)?;
            if !a.scenes.is_empty() {
                dataset.retain_scenes(&a.scenes.iter().copied().collect());
                anyhow::ensure!(
                    !dataset.images.is_empty(),
                    "{}: the {} split has none of the scenes {:?} (--scenes)",
                    a.dataset.dataset.display(),
                    a.split.name(),
                    a.scenes
                );
            }
            let (keypoints, source) = match &a.keypoints {
                Some(path) => (KeypointsFile::read(path)?, path.display().to_string()),
                None => (
                    KeypointsFile::sample(&dataset, ModelSet::Full, DEFAULT_KEYPOINT_COUNT)?,
                    format!(
                        "computed: farthest point sampling of {DEFAULT_KEYPOINT_COUNT} keypoints on models/"
                    ),
                ),
            };
            let settings = SampleSettings {
                points: a.points,
                seed: a.seed,
                crop_size: a.crop_size,
            };
            let manifest = write_samples(
                &dataset,
                &keypoints,
                &source,
                &settings,
                &a.out,
                &progress_bar(),
            )?;
            println!(
                "wrote {} and {}: {} instances of {} points ({} left out)",
                a.out.display(),
                manifest_path(&a.out).display(),
                manifest.instances,
                manifest.points_per_instance,
                manifest.failures.len()
            );
        }
    }
    Ok(())
}
