//! `prepare-data samples`: training targets for the paper's network.
//!
//! For each target instance (the `inst_count` most visible instances of
//! each target object; every instance at least 10 % visible in a training
//! split): the pixels of its visible mask that have depth are back-projected
//! with the intrinsics (`X = (u - cx) Z / fx`, `Y = (v - cy) Z / fy`), N of
//! them are drawn without replacement (seeded per instance, kept in image
//! order; when there are fewer, the list is repeated from its start, as
//! DenseFusion's `np.pad(..., 'wrap')` does), and for each point `p` and
//! keypoint `x_k` (in the camera frame at the ground-truth pose) the unit
//! vector `(x_k - p) / |x_k - p|` is written: the vector points from the
//! point to the keypoint, as the paper's voting rule needs.
//!
//! For a symmetric object the pose is first made canonical
//! ([`canonical_pose`]): of the poses that look the same (BOP's symmetry
//! transformations of its models-info), the one whose rotation is closest
//! to the camera's axes. The object looks identical at each of them, so the
//! annotated one is an arbitrary choice that a network could not learn;
//! the canonical one depends only on what the image shows.
//!
//! Arrays of the `.npz` (uncompressed, as `np.savez` writes it; C order,
//! little-endian):
//! `points` `[M,N,3]` f32 (m, camera frame), `colors` `[M,N,3]` f32 (RGB / 255),
//! `choose` `[M,N]` i64 (`row * width + column`), `directions` `[M,N,K+1,3]`
//! f32, `obj_id` `[M]` i64, `obj_index` `[M]` i64 (row of `keypoints`),
//! `scene_id`, `im_id`, `gt_id` `[M]` i64, `crop` `[M,4]` i64 (`x, y, w, h` of
//! the visible mask's box, px), `R` `[M,3,3]` f32, `t` `[M,3]` f32 (m),
//! `keypoints` `[objects,K+1,3]` f32 (m, model frame, the centre last),
//! `keypoint_obj_ids` `[objects]` i64, `model_points` `[objects,Q,3]` f32 (m,
//! model frame: [`MODEL_POINT_COUNT`] farthest-point vertices of each full
//! model, what a refiner's loss measures poses on), `symmetric` `[objects]`
//! i64 (1 where the models-info lists symmetries), `rgb` `[M,3,S,S]` u8 (the square RGB
//! crop around the mask that the ONNX backend gives a network, planar, 0
//! outside the image) and `crop_choose` `[M,N]` i64 (each point's cell in
//! it, `row * S + column`): the network's `rgb` and `choose` inputs.
//!
//! Each image is decoded once (RGB, depth, then its masks) for all of its
//! targets; images are processed in parallel and the output does not depend
//! on the thread count. An instance whose mask is empty or has no depth is
//! recorded as a failure in the manifest, not written.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use npyz::WriterBuilder;
use rayon::prelude::*;
use serde::Serialize;

use crate::dataset::{Dataset, ImageGt, ImageId};
use crate::error::{Error, Result};
use crate::keypoints::{KeypointsFile, bounding_box_centre, farthest_point_sampling};
use crate::math::{Point3, Pose, Vector3};
use crate::mesh::load_mesh;
use crate::metrics::symmetry::{BOP_MAX_SYM_DISC_STEP, symmetry_transformations};
use crate::observation::{SquareCrop, instance_seed, sample_points};
use crate::progress::Progress;

/// Default number of points per instance (the paper's N).
pub const DEFAULT_POINT_COUNT: usize = 500;

/// Model points per object in `model_points` (DenseFusion's refiner loss
/// uses 500 model points).
pub const MODEL_POINT_COUNT: usize = 500;

/// Settings of a samples run.
#[derive(Clone, Debug)]
pub struct SampleSettings {
    /// Points per instance.
    pub points: usize,
    /// Seed of the point selection.
    pub seed: u64,
    /// Side of the RGB crop (px), as the network reads it.
    pub crop_size: usize,
}

/// One written instance.
struct InstanceSample {
    image: ImageId,
    gt_id: usize,
    obj_id: u32,
    points: Vec<[f32; 3]>,
    colors: Vec<[f32; 3]>,
    choose: Vec<i64>,
    directions: Vec<[f32; 3]>,
    crop: [i64; 4],
    rgb: Vec<u8>,
    crop_choose: Vec<i64>,
    rotation: [f32; 9],
    translation: [f32; 3],
}

/// An instance that could not be sampled, and why.
#[derive(Clone, Debug, Serialize)]
pub struct SampleFailure {
    /// Scene id.
    pub scene_id: u32,
    /// Image id.
    pub im_id: u32,
    /// Object id.
    pub obj_id: u32,
    /// Index of the instance in the image's ground truth.
    pub gt_id: usize,
    /// What is wrong.
    pub reason: String,
}

/// The JSON manifest written beside the `.npz`.
#[derive(Clone, Debug, Serialize)]
pub struct SamplesManifest {
    /// The `.npz` file.
    pub file: String,
    /// The dataset read.
    pub dataset: String,
    /// The split read.
    pub split: String,
    /// The scenes sampled.
    pub scenes: Vec<u32>,
    /// Where the dataset's depth comes from, when posebench made it.
    pub depth: Option<String>,
    /// Instances written (M).
    pub instances: usize,
    /// Points per instance (N).
    pub points_per_instance: usize,
    /// Seed of the point selection.
    pub seed: u64,
    /// Side of the RGB crops (px).
    pub crop_size: usize,
    /// Farthest-point keypoints per object (K; the centre is keypoint K).
    pub k: usize,
    /// The keypoints used: a file, or how they were computed.
    pub keypoints: String,
    /// Image size.
    pub image_width: u32,
    /// Image size.
    pub image_height: u32,
    /// Units and conventions of each array.
    pub units: BTreeMap<&'static str, &'static str>,
    /// Instances left out, with the reason.
    pub failures: Vec<SampleFailure>,
}

/// Samples the instances of one image.
fn sample_image(
    id: ImageId,
    image: &ImageGt,
    wanted: &[(usize, u32)],
    keypoints: &KeypointsFile,
    symmetries: &BTreeMap<u32, Vec<Pose>>,
    settings: &SampleSettings,
) -> Result<(Vec<InstanceSample>, Vec<SampleFailure>)> {
    let camera = &image.camera;
    let rgb = image.read_rgb(id)?;
    let depth = image.read_depth(id)?;
    let mut samples = Vec::new();
    let mut failures = Vec::new();
    for &(gt_id, obj_id) in wanted {
        let fail = |reason: &str| SampleFailure {
            scene_id: id.scene_id,
            im_id: id.im_id,
            obj_id,
            gt_id,
            reason: reason.to_string(),
        };
        let mask = image.read_visible_mask(id, gt_id)?;
        let sampled = match sample_points(
            camera,
            &depth,
            Some(&rgb),
            &mask,
            settings.points,
            instance_seed(settings.seed, id, gt_id),
        ) {
            Ok(sampled) => sampled,
            Err(none) => {
                failures.push(fail(none.reason()));
                continue;
            }
        };
        let Some(entry) = keypoints.objects.get(&obj_id) else {
            return Err(Error::Config(format!(
                "the keypoints have no object {obj_id}"
            )));
        };
        let pose = canonical_pose(&image.instances[gt_id].pose, &symmetries[&obj_id]);
        let keypoints_cam: Vec<Point3> = entry
            .keypoints
            .iter()
            .map(|&k| pose.transform_point(&Point3::from(k)))
            .collect();
        let square = SquareCrop::around(sampled.mask_box);
        let size = settings.crop_size;
        let mut s = InstanceSample {
            image: id,
            gt_id,
            obj_id,
            points: Vec::with_capacity(sampled.points.len()),
            colors: sampled.colors,
            choose: sampled.pixels.iter().map(|&p| p as i64).collect(),
            directions: Vec::with_capacity(sampled.points.len() * keypoints_cam.len()),
            crop: sampled.mask_box,
            rgb: square.resample_bytes(&rgb, size, size),
            crop_choose: sampled
                .pixels
                .iter()
                .map(|&p| square.cell_of(p, camera.width as usize, size, size))
                .collect(),
            rotation: pose.rotation_row_major().map(|v| v as f32),
            translation: [0, 1, 2].map(|i| (pose.translation[i] / 1000.0) as f32),
        };
        for p in &sampled.points {
            s.points.push([p.x, p.y, p.z].map(|c| (c / 1000.0) as f32));
            for k in &keypoints_cam {
                s.directions.push(unit_towards(p, k));
            }
        }
        samples.push(s);
    }
    Ok((samples, failures))
}

/// [`MODEL_POINT_COUNT`] farthest-point vertices (m, f32) of the full model
/// of each object of `obj_ids`, started from the bounding-box centre as the
/// keypoints are; a model with fewer vertices repeats its list from the
/// start.
fn model_points(dataset: &Dataset, obj_ids: &[u32]) -> Result<Vec<Vec<[f32; 3]>>> {
    obj_ids
        .par_iter()
        .map(|id| {
            let object = dataset.objects.get(id).ok_or_else(|| {
                Error::Config(format!(
                    "the keypoints name object {id}, which the dataset lacks"
                ))
            })?;
            let mesh = load_mesh(&object.full.path)?;
            let centre = bounding_box_centre(&mesh.vertices);
            let chosen = farthest_point_sampling(&mesh.vertices, &centre, MODEL_POINT_COUNT);
            if chosen.is_empty() {
                return Err(Error::data(&object.full.path, "the model has no vertices"));
            }
            Ok((0..MODEL_POINT_COUNT)
                .map(|i| {
                    let v = mesh.vertices[chosen[i % chosen.len()]];
                    [v.x, v.y, v.z].map(|c| (c / 1000.0) as f32)
                })
                .collect())
        })
        .collect()
}

/// Of the poses `pose ∘ S` for the symmetry transformations `S` (the
/// identity among them), the one whose rotation has the largest trace:
/// the closest to the camera's axes (the first such, on ties).
pub fn canonical_pose(pose: &Pose, symmetries: &[Pose]) -> Pose {
    symmetries
        .iter()
        .map(|s| pose.compose(s))
        .fold(*pose, |best, candidate| {
            if candidate.rotation.trace() > best.rotation.trace() + 1e-12 {
                candidate
            } else {
                best
            }
        })
}

/// The unit vector from `p` towards `k` (zero when they coincide), as f32.
fn unit_towards(p: &Point3, k: &Point3) -> [f32; 3] {
    let d: Vector3 = k - p;
    let n = d.norm();
    let unit = if n > 0.0 { d / n } else { Vector3::zeros() };
    [unit.x as f32, unit.y as f32, unit.z as f32]
}

/// An element type of the arrays: its numpy dtype and little-endian bytes.
trait Element: npyz::AutoSerialize + Copy {
    fn put(self, out: &mut Vec<u8>);
}

impl Element for f32 {
    fn put(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}

impl Element for u8 {
    fn put(self, out: &mut Vec<u8>) {
        out.push(self);
    }
}

impl Element for i64 {
    fn put(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}

/// Writes one array into the zip archive as `NAME.npy`: the header through
/// `npyz`, then the values as raw little-endian bytes.
fn put_array<T: Element, W: Write + std::io::Seek>(
    zip: &mut zip::ZipWriter<W>,
    path: &Path,
    name: &str,
    shape: &[u64],
    values: impl IntoIterator<Item = T>,
) -> Result<()> {
    let options = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Stored)
        .large_file(true);
    zip.start_file(format!("{name}.npy"), options)
        .map_err(|e| Error::write(path, std::io::Error::other(e)))?;
    npyz::WriteOptions::new_header_only()
        .dtype(T::default_dtype())
        .shape(shape)
        .writer(&mut *zip)
        .write_header_only()
        .map_err(|e| Error::write(path, e))?;
    let count: u64 = shape.iter().product();
    let mut bytes = Vec::with_capacity(count as usize * std::mem::size_of::<T>());
    let mut written = 0u64;
    for v in values {
        v.put(&mut bytes);
        written += 1;
    }
    if written != count {
        return Err(Error::Internal(format!(
            "array {name} has {written} values for shape {shape:?}"
        )));
    }
    zip.write_all(&bytes).map_err(|e| Error::write(path, e))
}

/// Samples `dataset` and writes `out` (`.npz`) and its manifest
/// (`out` with the extension `.json`). Returns the manifest.
pub fn write_samples(
    dataset: &Dataset,
    keypoints: &KeypointsFile,
    keypoints_source: &str,
    settings: &SampleSettings,
    out: &Path,
    progress: &dyn Progress,
) -> Result<SamplesManifest> {
    if settings.points == 0 {
        return Err(Error::setting("points", 0, "must be at least 1"));
    }
    if settings.crop_size == 0 {
        return Err(Error::setting("crop size", 0, "must be at least 1"));
    }
    let wanted = dataset.target_instances();
    let symmetries: BTreeMap<u32, Vec<Pose>> = dataset
        .objects
        .iter()
        .map(|(&id, object)| {
            (
                id,
                symmetry_transformations(&object.full.info, BOP_MAX_SYM_DISC_STEP),
            )
        })
        .collect();
    progress.begin("sampling instances", wanted.len() as u64);
    let per_image: Vec<(Vec<InstanceSample>, Vec<SampleFailure>)> = wanted
        .par_iter()
        .map(|(id, list)| {
            let r = sample_image(
                *id,
                &dataset.images[id],
                list,
                keypoints,
                &symmetries,
                settings,
            );
            progress.advance(1);
            r
        })
        .collect::<Result<_>>()?;
    progress.end();
    let (samples, failures): (Vec<_>, Vec<_>) = per_image.into_iter().unzip();
    let samples: Vec<InstanceSample> = samples.into_iter().flatten().collect();
    let failures: Vec<SampleFailure> = failures.into_iter().flatten().collect();

    let kp_ids: Vec<u32> = keypoints.objects.keys().copied().collect();
    let kp_count = keypoints.k + 1;
    let (m, n) = (samples.len() as u64, settings.points as u64);
    let obj_index = |obj: u32| kp_ids.iter().position(|&o| o == obj).unwrap_or(0) as i64;

    let tmp_dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(tmp_dir).map_err(|e| Error::write(tmp_dir, e))?;
    let tmp = crate::output::readable_temp_file(tmp_dir).map_err(|e| Error::write(out, e))?;
    let mut zip = zip::ZipWriter::new(std::io::BufWriter::new(
        tmp.reopen().map_err(|e| Error::write(out, e))?,
    ));
    let flat3 = |f: fn(&InstanceSample) -> &Vec<[f32; 3]>| {
        samples
            .iter()
            .flat_map(move |s| f(s).iter().flatten().copied())
    };
    put_array(&mut zip, out, "points", &[m, n, 3], flat3(|s| &s.points))?;
    put_array(&mut zip, out, "colors", &[m, n, 3], flat3(|s| &s.colors))?;
    put_array(
        &mut zip,
        out,
        "choose",
        &[m, n],
        samples.iter().flat_map(|s| s.choose.iter().copied()),
    )?;
    put_array(
        &mut zip,
        out,
        "directions",
        &[m, n, kp_count as u64, 3],
        flat3(|s| &s.directions),
    )?;
    put_array(
        &mut zip,
        out,
        "obj_id",
        &[m],
        samples.iter().map(|s| i64::from(s.obj_id)),
    )?;
    put_array(
        &mut zip,
        out,
        "obj_index",
        &[m],
        samples.iter().map(|s| obj_index(s.obj_id)),
    )?;
    put_array(
        &mut zip,
        out,
        "scene_id",
        &[m],
        samples.iter().map(|s| i64::from(s.image.scene_id)),
    )?;
    put_array(
        &mut zip,
        out,
        "im_id",
        &[m],
        samples.iter().map(|s| i64::from(s.image.im_id)),
    )?;
    put_array(
        &mut zip,
        out,
        "gt_id",
        &[m],
        samples.iter().map(|s| s.gt_id as i64),
    )?;
    put_array(
        &mut zip,
        out,
        "crop",
        &[m, 4],
        samples.iter().flat_map(|s| s.crop),
    )?;
    let side = settings.crop_size as u64;
    put_array(
        &mut zip,
        out,
        "rgb",
        &[m, 3, side, side],
        samples.iter().flat_map(|s| s.rgb.iter().copied()),
    )?;
    put_array(
        &mut zip,
        out,
        "crop_choose",
        &[m, n],
        samples.iter().flat_map(|s| s.crop_choose.iter().copied()),
    )?;
    put_array(
        &mut zip,
        out,
        "R",
        &[m, 3, 3],
        samples.iter().flat_map(|s| s.rotation),
    )?;
    put_array(
        &mut zip,
        out,
        "t",
        &[m, 3],
        samples.iter().flat_map(|s| s.translation),
    )?;
    put_array(
        &mut zip,
        out,
        "keypoints",
        &[kp_ids.len() as u64, kp_count as u64, 3],
        keypoints
            .objects
            .values()
            .flat_map(|e| e.keypoints.iter().flatten().map(|&v| (v / 1000.0) as f32)),
    )?;
    put_array(
        &mut zip,
        out,
        "keypoint_obj_ids",
        &[kp_ids.len() as u64],
        kp_ids.iter().map(|&i| i64::from(i)),
    )?;
    let model_points = model_points(dataset, &kp_ids)?;
    put_array(
        &mut zip,
        out,
        "model_points",
        &[kp_ids.len() as u64, MODEL_POINT_COUNT as u64, 3],
        model_points.iter().flatten().flatten().copied(),
    )?;
    put_array(
        &mut zip,
        out,
        "symmetric",
        &[kp_ids.len() as u64],
        kp_ids.iter().map(|id| {
            let info = &dataset.objects[id].full.info;
            i64::from(
                !info.symmetries_discrete.is_empty() || !info.symmetries_continuous.is_empty(),
            )
        }),
    )?;
    let writer = zip
        .finish()
        .map_err(|e| Error::write(out, std::io::Error::other(e)))?;
    writer
        .into_inner()
        .map_err(|e| Error::write(out, e.into_error()))?
        .sync_all()
        .map_err(|e| Error::write(out, e))?;

    let (width, height) = dataset
        .images
        .values()
        .next()
        .map_or((0, 0), |i| (i.camera.width, i.camera.height));
    let manifest = SamplesManifest {
        file: out
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default(),
        dataset: dataset.root.display().to_string(),
        split: dataset.split.name().to_string(),
        scenes: {
            let mut scenes: Vec<u32> = dataset.images.keys().map(|id| id.scene_id).collect();
            scenes.dedup();
            scenes
        },
        depth: dataset.provenance.as_ref().map(|p| p.depth.clone()),
        instances: samples.len(),
        points_per_instance: settings.points,
        seed: settings.seed,
        crop_size: settings.crop_size,
        k: keypoints.k,
        keypoints: keypoints_source.to_string(),
        image_width: width,
        image_height: height,
        units: BTreeMap::from([
            (
                "points",
                "m, camera frame (X = (u - cx) Z / fx, Y = (v - cy) Z / fy)",
            ),
            ("colors", "RGB / 255 at the sampled pixels"),
            (
                "choose",
                "pixel index row * width + column in the full image",
            ),
            (
                "directions",
                "unit vectors (x_k - p) / |x_k - p| from each point to each keypoint (camera frame); keypoint K is the centre",
            ),
            ("crop", "[x, y, w, h] px of the visible mask's bounding box"),
            (
                "rgb",
                "RGB bytes of the square crop of side max(w, h) centred on the mask's box, resampled to crop_size x crop_size by nearest neighbour, planar, 0 outside the image",
            ),
            (
                "crop_choose",
                "cell of each point in the crop, row * crop_size + column",
            ),
            (
                "R",
                "ground-truth rotation, model to camera; for a symmetric object the canonical one of its symmetric equivalents (largest trace), which the directions use",
            ),
            ("t", "ground-truth translation (m), of the same pose as R"),
            (
                "keypoints",
                "m, model frame, per object in keypoint_obj_ids order; the centre last",
            ),
            ("obj_index", "row of keypoints for each instance"),
            (
                "model_points",
                "m, model frame, per object in keypoint_obj_ids order: farthest-point vertices of the full model, from the bounding-box centre",
            ),
            (
                "symmetric",
                "1 where the object's models-info lists symmetries (a refiner's loss is ADD-S there)",
            ),
        ]),
        failures,
    };
    let manifest_path = manifest_path(out);
    let mut json = serde_json::to_vec_pretty(&manifest)
        .map_err(|e| Error::data(&manifest_path, e.to_string()))?;
    json.push(b'\n');
    tmp.persist(out).map_err(|e| Error::write(out, e.error))?;
    crate::output::write_atomic(&manifest_path, &json)?;
    Ok(manifest)
}

/// The manifest path of a samples file: the same name with `.json`.
pub fn manifest_path(out: &Path) -> PathBuf {
    out.with_extension("json")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Matrix3;

    fn half_turn_z() -> Pose {
        Pose {
            rotation: Matrix3::from_diagonal(&Vector3::new(-1.0, -1.0, 1.0)),
            translation: Vector3::new(4.0, 0.0, 0.0), // about the axis through x = 2
        }
    }

    #[test]
    fn the_canonical_pose_is_the_equivalent_closest_to_the_camera_axes() {
        let symmetries = [Pose::identity(), half_turn_z()];
        let near = Pose {
            rotation: *nalgebra::Rotation3::from_euler_angles(0.1, 0.2, 0.3).matrix(),
            translation: Vector3::new(1.0, 2.0, 300.0),
        };
        // Already the closer of the two: unchanged.
        assert_eq!(canonical_pose(&near, &symmetries), near);
        // Its half-turned twin maps back onto it, translation included.
        let twin = near.compose(&half_turn_z());
        let back = canonical_pose(&twin, &symmetries);
        assert!((back.rotation - near.rotation).norm() < 1e-12);
        assert!((back.translation - near.translation).norm() < 1e-9);
        // Without symmetries, the pose itself.
        assert_eq!(canonical_pose(&twin, &[Pose::identity()]), twin);
    }
}
