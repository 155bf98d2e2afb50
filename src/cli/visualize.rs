//! `posebench visualize`: a run's poses drawn over the dataset's RGB
//! images, and the run's own page.

use std::path::PathBuf;

use posebench::compare::{VisualizeConfig, visualize_run};
use posebench::output::{Existing, publish};
use posebench::visualize::Selection;
use posebench::visualize::gallery::ImageFilter;

use super::progress::progress_bar;

/// Arguments of `visualize`.
#[derive(clap::Args)]
pub struct Args {
    /// The run directory to draw (of run-eval).
    #[arg(long = "run", value_name = "RUN_DIR")]
    run: PathBuf,
    /// The dataset with the RGB images (default: the run's, from its summary.json).
    #[arg(long, value_name = "DIR")]
    dataset: Option<PathBuf>,
    /// Only these objects: ids, comma-separated.
    #[arg(long, value_name = "ID,...", value_delimiter = ',')]
    objects: Option<Vec<u32>>,
    /// Only these images: IM or SCENE/IM, comma-separated.
    ///
    /// `3` is image 3 of any scene, `2/3` image 3 of scene 2.
    #[arg(long, value_name = "IM,...", value_delimiter = ',', value_parser = ImageFilter::parse)]
    images: Option<Vec<ImageFilter>>,
    /// Targets drawn per object: worst, best, median (each :N), or all [default: worst:5].
    ///
    /// By ADD(-S) / diameter: `worst:N` the N largest errors (targets
    /// without an estimate first), `best:N` the smallest, `median:N` the N
    /// around the median, `all` every target (`all:N` the first N).
    /// Without `:N`, 5.
    #[arg(long, value_name = "WHICH", default_value = "worst:5", hide_default_value = true, value_parser = Selection::parse)]
    select: Selection,
    /// Output folder (must not exist).
    ///
    /// It gets one PNG per drawn target (the overlay and its caption),
    /// thumbs/ (thumbnails), overlays.csv (what each picture shows),
    /// index.html (the run's page: the pictures, accuracy against the
    /// visible fraction, the error histograms) and plots/ (its plots as SVG).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

/// Runs `visualize`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let config = VisualizeConfig {
        run: args.run.clone(),
        dataset: args.dataset,
        selection: args.select,
        objects: args.objects,
        images: args.images,
    };
    let report = visualize_run(&config, &progress_bar())?;
    publish(&report.files, &args.out, Existing::Refuse)?;
    let gallery = &report.gallery;
    let objects = gallery.items.len();
    println!(
        "drew {} targets of {objects} object{} ({} per object) of run {}",
        gallery.len(),
        if objects == 1 { "" } else { "s" },
        args.select.name(),
        args.run.display()
    );
    if let Some(skipped) = gallery.skipped_text() {
        println!("{skipped}");
    }
    println!("wrote {}", args.out.display());
    Ok(())
}
