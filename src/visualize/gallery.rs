//! Galleries: a run's estimates drawn over their RGB images
//! ([`crate::visualize`]), chosen per object by ADD(-S) / diameter (the
//! worst, the best, the median ones, or all), each as a full-size picture
//! and a thumbnail around the object. The pictures are PNG bytes with the
//! paths they go to, relative to the page that shows them, so that a report
//! folder works offline and can be zipped.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use rayon::prelude::*;

use crate::dataset::{Dataset, ImageId};
use crate::error::{Error, Result};
use crate::evaluation::criteria::{ADD_OR_ADDS, Criterion, criterion};
use crate::image_io::rgb_png_bytes;
use crate::mesh::{Mesh, load_mesh};
use crate::progress::Progress;
use crate::run_dir::{ERRORS_FILE, RunDirectory};
use crate::visualize::{
    Caption, EstimateFinder, OverlayScene, Selection, ShownTarget, draw_overlay,
};

/// Side of a thumbnail (px).
pub const THUMBNAIL_SIDE: u32 = 160;

/// An image to draw, as `--images` names it: `IM` (any scene) or `SCENE/IM`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImageFilter {
    /// The scene, or any.
    pub scene_id: Option<u32>,
    /// The image id.
    pub im_id: u32,
}

impl ImageFilter {
    /// Parses `IM` or `SCENE/IM`.
    pub fn parse(s: &str) -> std::result::Result<ImageFilter, String> {
        let number = |t: &str| {
            t.trim()
                .parse::<u32>()
                .map_err(|_| format!("'{s}' is not IM or SCENE/IM"))
        };
        match s.split_once('/') {
            Some((scene, im)) => Ok(ImageFilter {
                scene_id: Some(number(scene)?),
                im_id: number(im)?,
            }),
            None => Ok(ImageFilter {
                scene_id: None,
                im_id: number(s)?,
            }),
        }
    }

    fn matches(&self, image: ImageId) -> bool {
        self.im_id == image.im_id && self.scene_id.is_none_or(|s| s == image.scene_id)
    }
}

/// What to draw of a run.
#[derive(Clone, Debug)]
pub struct DrawRequest {
    /// The selections, each applied per object (a target picked twice is drawn once).
    pub selections: Vec<Selection>,
    /// Only these objects (all when `None`).
    pub objects: Option<Vec<u32>>,
    /// Only these images (all when `None`).
    pub images: Option<Vec<ImageFilter>>,
    /// The folder of the pictures, relative to the page (`""` for the page's own).
    pub folder: String,
}

/// One drawn target.
#[derive(Clone, Debug, PartialEq)]
pub struct GalleryItem {
    /// Why it was picked: the selection's word and rank (`worst 1`, `median`).
    pub selection: String,
    /// The target and the run's values of it.
    pub target: ShownTarget,
    /// The object's name.
    pub object_name: String,
    /// Whether an estimate was drawn (else the ground truth alone).
    pub estimated: bool,
    /// The full-size picture, relative to the page.
    pub picture: String,
    /// The thumbnail, relative to the page.
    pub thumbnail: String,
}

impl GalleryItem {
    /// The error in words: `ADD(-S) 0.043 x diameter`, or why there is none.
    pub fn error_text(&self) -> String {
        if !self.estimated {
            "no estimate".to_string()
        } else if self.target.error_mm.is_finite() {
            format!("ADD(-S) {:.3} x diameter", self.target.fraction())
        } else {
            "ADD(-S) not computed (far)".to_string()
        }
    }

    /// The item in words, for captions: image, visible fraction, error, verdict.
    pub fn describe(&self) -> String {
        let visib = self
            .target
            .visib_fract
            .map_or_else(String::new, |v| format!(", visible {v:.2}"));
        format!(
            "{}: scene {} image {}{visib}, {}, {}",
            self.selection,
            self.target.image.scene_id,
            self.target.image.im_id,
            self.error_text(),
            if self.target.passed { "pass" } else { "fail" }
        )
    }
}

/// A run's drawn targets.
#[derive(Clone, Debug, PartialEq)]
pub struct Gallery {
    /// The run's label.
    pub run: String,
    /// The drawn targets per object, in drawing order.
    pub items: BTreeMap<u32, Vec<GalleryItem>>,
    /// The images of the run's targets (within the request's objects and
    /// images) that the dataset has no RGB image of, skipped.
    pub skipped_images: Vec<ImageId>,
    /// The targets in them.
    pub skipped_targets: usize,
}

impl Gallery {
    /// The number of drawn targets.
    pub fn len(&self) -> usize {
        self.items.values().map(Vec::len).sum()
    }

    /// Whether nothing was drawn.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The skipped images in words (at most ten named), or `None` when
    /// none was skipped.
    pub fn skipped_text(&self) -> Option<String> {
        if self.skipped_images.is_empty() {
            return None;
        }
        let named: Vec<String> = self
            .skipped_images
            .iter()
            .take(10)
            .map(|i| format!("{}/{}", i.scene_id, i.im_id))
            .collect();
        let more = self.skipped_images.len().saturating_sub(named.len());
        let more = if more > 0 {
            format!(" and {more} more")
        } else {
            String::new()
        };
        Some(format!(
            "{} targets in {} images skipped, the dataset has no RGB image of them (scene/image {}{more})",
            self.skipped_targets,
            self.skipped_images.len(),
            named.join(", ")
        ))
    }
}

/// A gallery and its files (path relative to the page, PNG bytes).
pub struct DrawnGallery {
    /// What was drawn.
    pub gallery: Gallery,
    /// The pictures and thumbnails.
    pub files: Vec<(String, Vec<u8>)>,
}

/// Whether `dataset` has an RGB image of any of its images.
pub fn has_rgb(dataset: &Dataset) -> bool {
    dataset.images.values().any(|i| i.files.rgb.is_some())
}

/// The targets of `run` as [`ShownTarget`]s, per object.
pub fn shown_targets(run: &RunDirectory) -> Result<BTreeMap<u32, Vec<ShownTarget>>> {
    let errors =
        criterion("auc_ad").ok_or_else(|| Error::Internal("no criterion auc_ad".into()))?;
    let outcomes: &dyn Criterion = &ADD_OR_ADDS;
    let mut out = BTreeMap::new();
    for (&id, list) in &run.outcomes {
        let diameter = *run.diameters.get(&id).ok_or_else(|| {
            Error::data(
                run.dir.join("summary.json"),
                format!("models lists no diameter_mm of object {id}: a run of an older posebench; run it again"),
            )
        })?;
        let error_mm = run.scores(id, list, errors)?;
        let passed = run.scores(id, list, outcomes)?;
        let targets = list
            .iter()
            .zip(error_mm.iter().zip(&passed))
            .map(|(o, (&error_mm, &passed))| ShownTarget {
                image: ImageId {
                    scene_id: o.target.0,
                    im_id: o.target.1,
                },
                obj_id: id,
                gt_id: o.target.2,
                visib_fract: o.visib_fract,
                error_mm,
                diameter,
                passed: passed == 1.0,
            })
            .collect();
        out.insert(id, targets);
    }
    Ok(out)
}

/// A drawn picture of the `index`-th pick of object `obj_id`.
struct DrawnPicture {
    obj_id: u32,
    index: usize,
    estimated: bool,
    full: Vec<u8>,
    thumb: Vec<u8>,
}

/// A picked target before it is drawn.
struct Pick {
    selection: String,
    target: ShownTarget,
}

/// The file name of a target's picture.
fn picture_name(t: &ShownTarget) -> String {
    format!(
        "scene{:06}_im{:06}_obj{:06}_gt{}.png",
        t.image.scene_id, t.image.im_id, t.obj_id, t.gt_id
    )
}

/// `folder/name`, or `name` for the page's own folder.
fn join(folder: &str, name: &str) -> String {
    if folder.is_empty() {
        name.to_string()
    } else {
        format!("{folder}/{name}")
    }
}

/// Draws the targets of `run` that `request` picks, on `dataset` (the run's
/// dataset, with RGB). Targets in images without RGB are skipped and
/// counted; a run directory without its `errors.csv` or poses is an error.
pub fn draw_gallery(
    run: &RunDirectory,
    dataset: &Dataset,
    request: &DrawRequest,
    progress: &dyn Progress,
) -> Result<DrawnGallery> {
    let targets = shown_targets(run)?;
    let mut skipped_images = BTreeSet::new();
    let mut skipped_targets = 0;
    let mut picks: BTreeMap<u32, Vec<Pick>> = BTreeMap::new();
    for (&id, list) in &targets {
        if request.objects.as_ref().is_some_and(|o| !o.contains(&id)) {
            continue;
        }
        let mut drawable = Vec::new();
        for t in list {
            if request
                .images
                .as_ref()
                .is_some_and(|f| !f.iter().any(|f| f.matches(t.image)))
            {
                continue;
            }
            let image = dataset.images.get(&t.image).ok_or_else(|| {
                Error::Config(format!(
                    "run {}: scene {} image {} is not in the dataset {} (is it the run's dataset?)",
                    run.name,
                    t.image.scene_id,
                    t.image.im_id,
                    dataset.root.display()
                ))
            })?;
            if image.files.rgb.is_some() {
                drawable.push(*t);
            } else {
                skipped_images.insert(t.image);
                skipped_targets += 1;
            }
        }
        let values: Vec<f64> = drawable.iter().map(ShownTarget::fraction).collect();
        let mut chosen: Vec<Pick> = Vec::new();
        for selection in &request.selections {
            let picked = selection.pick(&values);
            let word = selection.name();
            let word = word.split(':').next().unwrap_or_default().to_string();
            let ranked = picked.len() > 1;
            for (rank, i) in picked.into_iter().enumerate() {
                let t = drawable[i];
                if chosen
                    .iter()
                    .any(|p| p.target.image == t.image && p.target.gt_id == t.gt_id)
                {
                    continue;
                }
                chosen.push(Pick {
                    selection: if ranked {
                        format!("{word} {}", rank + 1)
                    } else {
                        word.clone()
                    },
                    target: t,
                });
            }
        }
        if !chosen.is_empty() {
            picks.insert(id, chosen);
        }
    }
    let gallery = |items| Gallery {
        run: run.name.clone(),
        items,
        skipped_images: skipped_images.iter().copied().collect(),
        skipped_targets,
    };
    if picks.is_empty() {
        return Ok(DrawnGallery {
            gallery: gallery(BTreeMap::new()),
            files: Vec::new(),
        });
    }
    let finder = EstimateFinder::read(&run.dir.join(ERRORS_FILE), &run.poses_file)?;
    let meshes: BTreeMap<u32, Mesh> = picks
        .keys()
        .collect::<Vec<_>>()
        .into_par_iter()
        .map(|&id| {
            let object = dataset.objects.get(&id).ok_or_else(|| {
                Error::Config(format!(
                    "run {}: object {id} is not in the dataset {}",
                    run.name,
                    dataset.root.display()
                ))
            })?;
            Ok((id, load_mesh(&object.full.path)?))
        })
        .collect::<Result<_>>()?;
    // One job per image: its RGB decoded once for all its targets.
    let mut by_image: BTreeMap<ImageId, Vec<(u32, usize)>> = BTreeMap::new();
    for (&id, list) in &picks {
        for (k, p) in list.iter().enumerate() {
            by_image.entry(p.target.image).or_default().push((id, k));
        }
    }
    let jobs: Vec<(ImageId, Vec<(u32, usize)>)> = by_image.into_iter().collect();
    progress.begin(
        "drawing poses",
        picks.values().map(Vec::len).sum::<usize>() as u64,
    );
    let drawn: Vec<Vec<DrawnPicture>> = jobs
        .par_iter()
        .map(|(image_id, list)| {
            let image = &dataset.images[image_id];
            let rgb = image.read_rgb(*image_id)?;
            list.iter()
                .map(|&(id, k)| {
                    let pick = &picks[&id][k];
                    let t = &pick.target;
                    let estimate = finder.estimate_of(t);
                    let scene = OverlayScene {
                        rgb: &rgb,
                        camera: &image.camera,
                        mesh: &meshes[&id],
                        truth: image.instances[t.gt_id].pose,
                        estimate,
                    };
                    let name = dataset.objects[&id].name();
                    let item = GalleryItem {
                        selection: pick.selection.clone(),
                        target: *t,
                        object_name: name.clone(),
                        estimated: estimate.is_some(),
                        picture: String::new(),
                        thumbnail: String::new(),
                    };
                    let visib = t
                        .visib_fract
                        .map_or_else(String::new, |v| format!(", vis {v:.2}"));
                    let caption = Caption {
                        title: format!(
                            "{name} (obj {id}), scene {} image {}",
                            t.image.scene_id, t.image.im_id
                        ),
                        detail: format!(
                            "{}{visib}",
                            item.error_text().replace(" x diameter", " d")
                        ),
                        passed: t.passed,
                    };
                    let overlay = draw_overlay(&scene, &caption);
                    let file = Path::new(&picture_name(t)).to_path_buf();
                    let full = rgb_png_bytes(&file, &overlay.image)?;
                    let thumb = rgb_png_bytes(&file, &overlay.thumbnail(THUMBNAIL_SIDE))?;
                    progress.advance(1);
                    Ok(DrawnPicture {
                        obj_id: id,
                        index: k,
                        estimated: estimate.is_some(),
                        full,
                        thumb,
                    })
                })
                .collect::<Result<Vec<_>>>()
        })
        .collect::<Result<_>>()?;
    progress.end();
    let mut items: BTreeMap<u32, Vec<GalleryItem>> = BTreeMap::new();
    let mut files = Vec::new();
    let mut by_pick: BTreeMap<(u32, usize), DrawnPicture> = drawn
        .into_iter()
        .flatten()
        .map(|d| ((d.obj_id, d.index), d))
        .collect();
    for (id, list) in picks {
        for (k, pick) in list.into_iter().enumerate() {
            let Some(DrawnPicture {
                estimated,
                full,
                thumb,
                ..
            }) = by_pick.remove(&(id, k))
            else {
                continue;
            };
            let name = picture_name(&pick.target);
            let picture = join(&request.folder, &name);
            let thumbnail = join(&request.folder, &format!("thumbs/{name}"));
            files.push((picture.clone(), full));
            files.push((thumbnail.clone(), thumb));
            items.entry(id).or_default().push(GalleryItem {
                selection: pick.selection,
                target: pick.target,
                object_name: dataset.objects[&id].name(),
                estimated,
                picture,
                thumbnail,
            });
        }
    }
    Ok(DrawnGallery {
        gallery: gallery(items),
        files,
    })
}
