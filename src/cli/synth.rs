//! `posebench synth`: write the synthetic BOP dataset.

use std::path::PathBuf;

use posebench::synth::{DEFAULT_IMAGES_PER_SCENE, SynthConfig, SynthStyle, generate};

use super::progress::progress_bar;

/// Arguments of `synth`.
#[derive(clap::Args)]
pub struct Args {
    /// Output dataset folder (must not exist).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Seed of every random draw.
    ///
    /// The same seed gives identical files, at any thread count.
    #[arg(long, value_name = "N", default_value_t = 0)]
    seed: u64,
    /// Images per test scene.
    ///
    /// Scene 1 is lm-style (one annotated object per image), scene 2
    /// lmo-style (every object, occluding each other).
    #[arg(long, value_name = "N", default_value_t = DEFAULT_IMAGES_PER_SCENE)]
    images: usize,
    /// Images per training scene (0: no train/ split).
    ///
    /// The training split (`train/`) has the same two scenes.
    #[arg(long, value_name = "N", default_value_t = 0)]
    train_images: usize,
    /// Fused ("cut and paste") images per fused training scene.
    ///
    /// Training scenes 3 (lm-style) and 4 (lmo-style): the objects over
    /// procedural backgrounds (noise, stripes or checks, with a clutter of
    /// shapes), under random light, partly hidden by pasted occluders; the
    /// paper's fused training data. `prepare-data samples --scenes 1,2`
    /// leaves them out, `--scenes 3,4` takes them alone.
    #[arg(long, value_name = "N", default_value_t = 0)]
    fused_images: usize,
    /// The dataset the files imitate: lm, tless or ycbv.
    ///
    /// Each style has that dataset's object ids, split folder
    /// (test_primesense/ for tless), camera file, image size, test scene ids
    /// (48 and 49 for ycbv) and depth units, so that the official BOP toolkit
    /// reads it under that name (name the folder after it). The shapes and
    /// their symmetries are the same in every style.
    #[arg(long, value_name = "STYLE", default_value = "lm", value_parser = super::run_eval::parse_with(SynthStyle::parse))]
    style: SynthStyle,
}

/// Runs `synth`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let config = SynthConfig {
        seed: args.seed,
        test_images: args.images,
        train_images: args.train_images,
        fused_images: args.fused_images,
        style: args.style,
    };
    let summary = generate(&args.out, &config, &progress_bar())?;
    println!(
        "wrote {}: {} images, {} annotated instances, {} test targets",
        args.out.display(),
        summary.images,
        summary.instances,
        summary.targets
    );
    Ok(())
}
