//! `posebench synth`: write the synthetic BOP dataset.

use std::path::PathBuf;

use posebench::synth::{DEFAULT_IMAGES_PER_SCENE, SynthConfig, generate};

use super::progress::progress_bar;

/// Arguments of `synth`.
#[derive(clap::Args)]
pub struct Args {
    /// Output dataset folder (must not exist).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Seed of every random draw; the same seed gives identical files.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Images per test scene (scene 1 is lm-style, scene 2 lmo-style).
    #[arg(long, default_value_t = DEFAULT_IMAGES_PER_SCENE)]
    images: usize,
    /// Images per training scene (`train/`); 0 writes no training split.
    #[arg(long, default_value_t = 0)]
    train_images: usize,
}

/// Runs `synth`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let config = SynthConfig {
        seed: args.seed,
        test_images: args.images,
        train_images: args.train_images,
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
