//! `visualize` as a library call: a run's poses drawn over the dataset's
//! RGB images, `overlays.csv` (what each picture shows) and the run's own
//! page, as files in memory ([`visualize_run`]). It lives beside the
//! comparison because the run's page is drawn as the report's pages are.

use std::fmt::Write;
use std::path::PathBuf;

use super::{CompareSettings, HtmlReport, Metric, RunDirectory, Table, ablation, read_run};
use crate::dataset::open_dataset;
use crate::error::{Error, Result};
use crate::output::FileSet;
use crate::progress::Progress;
use crate::run_dir::format_number;
use crate::visualize::Selection;
use crate::visualize::gallery::{DrawRequest, Gallery, ImageFilter, draw_gallery, has_rgb};

/// What to draw of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct VisualizeConfig {
    /// The run directory (of run-eval).
    pub run: PathBuf,
    /// The dataset with the RGB images (default: the run's, from its
    /// `summary.json`).
    pub dataset: Option<PathBuf>,
    /// Which targets of each object.
    pub selection: Selection,
    /// Only these objects.
    pub objects: Option<Vec<u32>>,
    /// Only these images.
    pub images: Option<Vec<ImageFilter>>,
}

/// What [`visualize_run`] drew, and its files by relative path.
pub struct VisualizeReport {
    /// The pictures drawn, per object, and the targets skipped.
    pub gallery: Gallery,
    /// One PNG per drawn target, `thumbs/`, `overlays.csv`, `index.html`
    /// and its `plots/`.
    pub files: FileSet,
}

/// Draws the targets of the run that `config` picks, with the run's page.
pub fn visualize_run(config: &VisualizeConfig, progress: &dyn Progress) -> Result<VisualizeReport> {
    let label = config.run.file_name().map_or_else(
        || config.run.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let run = read_run(&label, &config.run)?;
    let root = config
        .dataset
        .clone()
        .or_else(|| run.dataset_root.clone())
        .ok_or_else(|| Error::NeedsSetting {
            message: format!("{}: summary.json names no dataset", config.run.display()),
            setting: "dataset",
            remedy: "DIR".into(),
        })?;
    let dataset = open_dataset(&root, Some(run.kind))?;
    if !has_rgb(&dataset) {
        return Err(Error::data(
            &root,
            "the dataset has no RGB images, so there is nothing to draw the poses on \
             (visualize needs its rgb/ folders)",
        ));
    }
    let request = DrawRequest {
        selections: vec![config.selection],
        objects: config.objects.clone(),
        images: config.images.clone(),
        folder: String::new(),
    };
    let drawn = draw_gallery(&run, &dataset, &request, progress)?;
    let gallery = drawn.gallery;
    if gallery.is_empty() {
        return Err(Error::Config(format!(
            "none of the selected targets of {} is in an image with RGB{}",
            config.run.display(),
            gallery
                .skipped_text()
                .map_or_else(String::new, |s| format!(": {s}"))
        )));
    }
    let page = HtmlReport.run_page(&run_table(&run)?, &gallery)?;
    let mut files = FileSet::new();
    for (name, bytes) in drawn.files {
        files.add(name, bytes);
    }
    for (name, svg) in page.svg_files {
        files.add(name, svg);
    }
    files.add("overlays.csv", overlays_csv(&gallery));
    files.add("index.html", page.html);
    Ok(VisualizeReport { gallery, files })
}

/// The table of one run that its page draws (accuracy against the visible
/// fraction, the error histograms): ADD(-S), without intervals, which the
/// page does not show.
fn run_table(run: &RunDirectory) -> Result<Table> {
    let settings = CompareSettings {
        metric: Some(Metric::add_or_adds()),
        resamples: 0,
        seed: 0,
        allow_mixed: false,
        strict_protocol: false,
    };
    ablation(std::slice::from_ref(run), &settings)?
        .into_iter()
        .next()
        .ok_or_else(|| Error::Internal("no table of the run".into()))
}

/// `overlays.csv`: a row per picture, what it shows.
fn overlays_csv(gallery: &Gallery) -> String {
    let mut csv = String::from(
        "picture,selection,scene_id,im_id,obj_id,gt_id,visib_fract,add_s_over_diameter,passed,estimated\n",
    );
    for item in gallery.items.values().flatten() {
        let t = &item.target;
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{}",
            item.picture,
            item.selection,
            t.image.scene_id,
            t.image.im_id,
            t.obj_id,
            t.gt_id,
            format_number(t.visib_fract),
            format_number(Some(t.fraction())),
            u8::from(t.passed),
            u8::from(item.estimated)
        );
    }
    csv
}
