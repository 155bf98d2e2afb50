//! `prepare-data render-gt`: a dataset folder whose depth, `mask` and
//! `mask_visib` images are rendered from the ground-truth poses of the
//! modelled objects, for datasets shipped without depth (such as the LM-O
//! bundle beside the project). Everything else is linked to the input
//! (symbolic links; copies where links are not possible), which is never
//! written. A `posebench.json` marks the folder as rendered, and every
//! report on it repeats that.
//!
//! What rendered depth lacks: sensor noise, missing pixels, and every
//! surface that is not one of the modelled objects (table, clutter), so
//! masks and VSD on it are those of an ideal sensor in an empty scene.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use crate::dataset::{Dataset, ImageGt, ImageId, PROVENANCE_FILE, Provenance};
use crate::error::{Error, Result};
use crate::image_io::{write_mask_png, write_png_u16};
use crate::mesh::{Mesh, load_mesh};
use crate::progress::Progress;
use crate::render::{RenderObject, RenderOptions, depth_to_u16, render, render_depth};

/// What the depth of a render-gt folder is, as `posebench.json` says it.
pub const RENDERED_DEPTH: &str = "rendered from the ground-truth poses of the modelled objects (no sensor noise, no unmodelled surfaces)";

/// Links `from` at `to` (a symbolic link to the absolute path), or copies it
/// where links are not available.
fn link(from: &Path, to: &Path) -> Result<()> {
    let from = std::fs::canonicalize(from).map_err(|e| Error::read(from, e))?;
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(&from, to).map_err(|e| Error::write(to, e))
    }
    #[cfg(not(unix))]
    {
        copy_tree(&from, to)
    }
}

#[cfg(not(unix))]
fn copy_tree(from: &Path, to: &Path) -> Result<()> {
    if from.is_dir() {
        std::fs::create_dir_all(to).map_err(|e| Error::write(to, e))?;
        for entry in std::fs::read_dir(from).map_err(|e| Error::read(from, e))? {
            let entry = entry.map_err(|e| Error::read(from, e))?;
            copy_tree(&entry.path(), &to.join(entry.file_name()))?;
        }
        Ok(())
    } else {
        std::fs::copy(from, to)
            .map(|_| ())
            .map_err(|e| Error::write(to, e))
    }
}

/// Links every entry of `from` into `to` except those named in `skip`.
fn link_entries(from: &Path, to: &Path, skip: &[&str]) -> Result<()> {
    for entry in std::fs::read_dir(from).map_err(|e| Error::read(from, e))? {
        let entry = entry.map_err(|e| Error::read(from, e))?;
        let name = entry.file_name();
        if skip.iter().any(|s| name.to_str() == Some(s)) {
            continue;
        }
        link(&entry.path(), &to.join(&name))?;
    }
    Ok(())
}

/// Renders the images of one scene image into `dir`.
fn render_image(
    dir: &Path,
    im_id: u32,
    image: &ImageGt,
    meshes: &BTreeMap<u32, Mesh>,
) -> Result<()> {
    let camera = &image.camera;
    let modelled: Vec<(usize, RenderObject)> = image
        .instances
        .iter()
        .enumerate()
        .filter_map(|(gt_id, g)| {
            meshes
                .get(&g.obj_id)
                .map(|mesh| (gt_id, RenderObject { mesh, pose: g.pose }))
        })
        .collect();
    let objects: Vec<RenderObject> = modelled.iter().map(|(_, o)| *o).collect();
    let frame = render(camera, &objects, &RenderOptions::default());
    let (w, h) = (camera.width, camera.height);
    let name = format!("{im_id:06}");
    write_png_u16(
        &dir.join("depth").join(format!("{name}.png")),
        w,
        h,
        depth_to_u16(&frame.depth, camera.depth_scale),
    )?;
    for (index, (gt_id, object)) in modelled.iter().enumerate() {
        let alone = render_depth(camera, object.mesh, &object.pose);
        let full: Vec<bool> = alone.depth.iter().map(|&z| z > 0.0).collect();
        let mask_name = format!("{name}_{gt_id:06}.png");
        write_mask_png(&dir.join("mask").join(&mask_name), w, h, &full)?;
        write_mask_png(
            &dir.join("mask_visib").join(&mask_name),
            w,
            h,
            &frame.visible_mask(index),
        )?;
    }
    Ok(())
}

/// Writes the rendered copy of `dataset` (a BOP dataset) into `out`, which
/// must not exist. Returns the number of images rendered.
pub fn render_ground_truth(
    dataset: &Dataset,
    out: &Path,
    progress: &dyn Progress,
) -> Result<usize> {
    if dataset.format != "bop" {
        return Err(Error::Config(format!(
            "render-gt writes BOP folders; {} is a {} dataset",
            dataset.root.display(),
            dataset.format
        )));
    }
    let staging = crate::output::stage_folder(out)?;
    let root = staging.path();

    let meshes: BTreeMap<u32, Mesh> = dataset
        .objects
        .par_iter()
        .map(|(&id, o)| {
            let mesh = load_mesh(&o.full.path)?;
            if mesh.faces.is_empty() {
                return Err(Error::data(
                    &o.full.path,
                    "mesh has no faces, so it cannot be rendered",
                ));
            }
            Ok((id, mesh))
        })
        .collect::<Result<_>>()?;

    link_entries(&dataset.root, root, &["test", PROVENANCE_FILE])?;
    let mut by_scene: BTreeMap<u32, Vec<(ImageId, &ImageGt)>> = BTreeMap::new();
    for (id, image) in &dataset.images {
        by_scene.entry(id.scene_id).or_default().push((*id, image));
    }
    progress.begin("rendering ground truth", dataset.images.len() as u64);
    for (scene_id, images) in &by_scene {
        let name = format!("{scene_id:06}");
        let input: PathBuf = dataset.root.join("test").join(&name);
        let dir = root.join("test").join(&name);
        for sub in ["depth", "mask", "mask_visib"] {
            std::fs::create_dir_all(dir.join(sub)).map_err(|e| Error::write(dir.join(sub), e))?;
        }
        link_entries(&input, &dir, &["depth", "mask", "mask_visib"])?;
        images.par_iter().try_for_each(|(id, image)| {
            render_image(&dir, id.im_id, image, &meshes)?;
            progress.advance(1);
            Ok::<_, Error>(())
        })?;
    }
    progress.end();
    let input_provenance = dataset
        .provenance
        .as_ref()
        .map(|p| format!(" (input: {})", p.generator))
        .unwrap_or_default();
    let provenance = Provenance {
        generator: format!(
            "posebench {} prepare-data render-gt --dataset {}{input_provenance}",
            env!("CARGO_PKG_VERSION"),
            dataset.root.display()
        ),
        kind: Some(dataset.kind.name().to_string()),
        depth: RENDERED_DEPTH.to_string(),
        object_names: dataset
            .objects
            .iter()
            .filter_map(|(&id, o)| o.label.clone().map(|l| (id, l)))
            .collect(),
        scenes: BTreeMap::new(),
        unseen_objects: dataset
            .provenance
            .as_ref()
            .map(|p| p.unseen_objects.clone())
            .unwrap_or_default(),
    };
    crate::dataset::bop_write::write_json(&root.join(PROVENANCE_FILE), &provenance)?;
    crate::output::publish_folder(staging, out)?;
    Ok(dataset.images.len())
}
