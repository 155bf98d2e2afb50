//! `posebench visualize`: a run's poses drawn over the dataset's RGB
//! images, and the run's own page.

use std::fmt::Write;
use std::path::PathBuf;

use anyhow::Context;
use posebench::compare::gallery::{DrawRequest, ImageFilter, draw_gallery, has_rgb};
use posebench::compare::{CompareSettings, HtmlReport, Metric, ablation, read_run};
use posebench::dataset::open_dataset;
use posebench::output::{publish_folder, stage_folder};
use posebench::visualize::Selection;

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
    let label = args.run.file_name().map_or_else(
        || args.run.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let run = read_run(&label, &args.run)?;
    let root = args
        .dataset
        .clone()
        .or_else(|| run.dataset_root.clone())
        .with_context(|| {
            format!(
                "{}: summary.json names no dataset; pass --dataset",
                args.run.display()
            )
        })?;
    let dataset = open_dataset(&root, Some(run.kind))?;
    anyhow::ensure!(
        has_rgb(&dataset),
        "{}: the dataset has no RGB images, so there is nothing to draw the poses on (visualize needs its rgb/ folders)",
        root.display()
    );
    let request = DrawRequest {
        selections: vec![args.select],
        objects: args.objects.clone(),
        images: args.images.clone(),
        folder: String::new(),
    };
    let drawn = draw_gallery(&run, &dataset, &request, &progress_bar())?;
    let gallery = &drawn.gallery;
    if gallery.is_empty() {
        anyhow::bail!(
            "none of the selected targets of {} is in an image with RGB{}",
            args.run.display(),
            gallery
                .skipped_text()
                .map_or_else(String::new, |s| format!(": {s}"))
        );
    }
    let settings = CompareSettings {
        metric: Metric::add_or_adds(),
        resamples: 1000,
        seed: 0,
        allow_mixed: false,
        strict_protocol: false,
    };
    let table = ablation(std::slice::from_ref(&run), &settings)?
        .into_iter()
        .next()
        .context("internal: no table of the run")?;
    let page = HtmlReport.run_page(&table, gallery)?;
    let mut overlays = String::from(
        "picture,selection,scene_id,im_id,obj_id,gt_id,visib_fract,add_s_over_diameter,passed,estimated\n",
    );
    for item in gallery.items.values().flatten() {
        let t = &item.target;
        let _ = writeln!(
            overlays,
            "{},{},{},{},{},{},{},{},{},{}",
            item.picture,
            item.selection,
            t.image.scene_id,
            t.image.im_id,
            t.obj_id,
            t.gt_id,
            t.visib_fract.map_or_else(String::new, |v| v.to_string()),
            if t.fraction().is_finite() {
                t.fraction().to_string()
            } else {
                "inf".to_string()
            },
            u8::from(t.passed),
            u8::from(item.estimated)
        );
    }
    let staging = stage_folder(&args.out)?;
    let write = |name: &str, bytes: &[u8]| -> anyhow::Result<()> {
        let path = staging.path().join(name);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("cannot create {}", parent.display()))?;
        }
        std::fs::write(&path, bytes)
            .with_context(|| format!("cannot write {}", args.out.join(name).display()))
    };
    for (name, bytes) in &drawn.files {
        write(name, bytes)?;
    }
    for (name, svg) in &page.svg_files {
        write(name, svg.as_bytes())?;
    }
    write("overlays.csv", overlays.as_bytes())?;
    write("index.html", page.html.as_bytes())?;
    publish_folder(staging, &args.out)?;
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
