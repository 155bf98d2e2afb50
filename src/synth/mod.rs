//! `posebench synth`: a complete, small BOP dataset made by the project
//! itself, with no download: procedural models (`shapes`), an `lm`-style
//! scene (`000001`: one annotated object per image, one unannotated
//! distractor) and an `lmo`-style scene (`000002`: all objects at once,
//! occluding each other), rendered RGB, noisy depth and masks, and every
//! annotation file the BOP toolkit reads.
//!
//! Depth noise (seeded per image): Gaussian along z with the Kinect-like
//! standard deviation `1.2 + 1.9 (z/1000 - 0.4)^2` mm (Nguyen et al. 2012),
//! rounded to whole millimetres; pixels whose surface is seen at more than
//! [`GRAZING_LIMIT_DEG`] from its normal have no depth, and so do a
//! [`DROPOUT`] fraction of random pixels. The ground-truth annotations
//! (`scene_gt_info.json`, masks) come from the exact renders.
//!
//! With `--fused-images`, the training split also holds fused scenes
//! (`000003`, `000004`): the same two styles in the paper's "cut and paste"
//! manner (`fused`).
//!
//! With `--style tless` or `ycbv` ([`SynthStyle`]) the dataset takes that
//! dataset's layout: its object ids, split folders, camera file, image
//! size, per-image camera, test scene ids (48 and 49 for YCB-Video) and
//! depth units, and a model for each of its object ids.
//!
//! The output is byte-identical for the same seed and image count, at any
//! thread count: every random draw comes from a generator seeded by the
//! seed and the image's scene and id.

pub(crate) mod fused;
pub(crate) mod shapes;
mod style;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::dataset::bop_write::{
    CameraFile, ModelToWrite, SceneCameraEntry, SceneGtEntry, SceneGtInfoEntry, TargetEntry,
    write_json, write_models,
};
use crate::dataset::{PROVENANCE_FILE, Provenance, TARGETS_FILE};
use crate::error::{Error, Result};
use crate::image_io::{write_mask_png, write_png_u16, write_rgb_png};
use crate::math::{Camera, Matrix3, Pose, Vector3};
use crate::progress::Progress;
use crate::render::{
    Light, RenderObject, RenderOptions, depth_to_u16, mask_bbox, render, render_depth,
};

pub use shapes::{SynthObject, synthetic_objects};
pub use style::SynthStyle;

/// Pixels seen at more than this angle from their surface normal get no depth.
pub const GRAZING_LIMIT_DEG: f64 = 80.0;
/// Fraction of pixels that lose their depth at random.
pub const DROPOUT: f64 = 0.002;
/// Default number of images per scene.
pub const DEFAULT_IMAGES_PER_SCENE: usize = 30;
/// Chance that a target of a fused lm-style image gets an occluder.
pub const FUSED_OCCLUSION_SINGLE: f64 = 0.6;
/// Chance that each instance of a fused lmo-style image gets an occluder.
pub const FUSED_OCCLUSION_CLUTTERED: f64 = 0.3;
/// Minimum visible fraction of an instance to be an evaluation target (the
/// BOP rule for valid ground truth).
pub const MIN_TARGET_VISIBILITY: f64 = 0.1;

/// What to generate.
#[derive(Clone, Debug)]
pub struct SynthConfig {
    /// Seed of every random draw.
    pub seed: u64,
    /// Images per test scene.
    pub test_images: usize,
    /// Images per training scene (`train/000001`, `train/000002`); 0 for no
    /// training split.
    pub train_images: usize,
    /// Fused ("cut and paste") images per fused training scene
    /// (`train/000003` lm-style, `train/000004` lmo-style; `fused`).
    pub fused_images: usize,
    /// The dataset it imitates.
    pub style: SynthStyle,
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            seed: 0,
            test_images: DEFAULT_IMAGES_PER_SCENE,
            train_images: 0,
            fused_images: 0,
            style: SynthStyle::default(),
        }
    }
}

impl SynthConfig {
    /// The `synth` command line of this configuration, as `posebench.json`
    /// records it after the version (without `--out`).
    pub fn command_line(&self) -> String {
        let style = match self.style {
            SynthStyle::Linemod => String::new(),
            other => format!(" --style {}", other.name()),
        };
        format!(
            "synth{style} --seed {} --images {} --train-images {} --fused-images {}",
            self.seed, self.test_images, self.train_images, self.fused_images
        )
    }
}

/// The two scene styles.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum SceneStyle {
    /// One annotated object per image (cycling through the objects) and one
    /// unannotated distractor beside it.
    Single,
    /// Every object in every image, close together, occluding each other.
    Cluttered,
}

/// What one image shows.
struct ImagePlan {
    im_id: u32,
    /// Annotated instances: (object index, pose).
    instances: Vec<(usize, Pose)>,
    /// Unannotated objects.
    distractors: Vec<(usize, Pose)>,
    table: Pose,
    noise_seed: u64,
}

/// What was generated.
#[derive(Clone, Debug)]
pub struct SynthSummary {
    /// Images written, all splits.
    pub images: usize,
    /// Annotated instances, all splits.
    pub instances: usize,
    /// Test targets.
    pub targets: usize,
}

/// A uniformly random rotation (Shoemake's method).
fn random_rotation(rng: &mut ChaCha8Rng) -> Matrix3 {
    let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let tau = std::f64::consts::TAU;
    let q = nalgebra::Quaternion::new(
        b * (tau * u3).cos(),
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
    );
    nalgebra::UnitQuaternion::from_quaternion(q)
        .to_rotation_matrix()
        .into_inner()
}

/// A standard normal draw (Box-Muller).
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A table behind an object cluster centred at `centre`, tilted towards the
/// camera, `gap` mm behind the centre.
fn table_pose(rng: &mut ChaCha8Rng, centre: Vector3, gap: f64) -> Pose {
    let tilt = nalgebra::Rotation3::from_euler_angles(
        rng.random_range(-0.5..0.5),
        rng.random_range(-0.3..0.3),
        0.0,
    );
    Pose {
        rotation: tilt.into_inner(),
        translation: centre + Vector3::new(0.0, 0.0, gap),
    }
}

fn plan_scene(
    style: SceneStyle,
    images: usize,
    objects: &[SynthObject],
    rng: &mut ChaCha8Rng,
) -> Vec<ImagePlan> {
    (0..images)
        .map(|i| {
            let im_id = i as u32;
            let noise_seed = rng.random();
            match style {
                SceneStyle::Single => {
                    let object = i % objects.len();
                    let centre = Vector3::new(
                        rng.random_range(-60.0..60.0),
                        rng.random_range(-45.0..45.0),
                        rng.random_range(650.0..950.0),
                    );
                    let pose = Pose {
                        rotation: random_rotation(rng),
                        translation: centre,
                    };
                    let other =
                        (object + 1 + rng.random_range(0..objects.len() - 1)) % objects.len();
                    let side = if rng.random::<bool>() { 1.0 } else { -1.0 };
                    let distractor = Pose {
                        rotation: random_rotation(rng),
                        translation: centre
                            + Vector3::new(
                                side * rng.random_range(150.0..190.0),
                                rng.random_range(-60.0..60.0),
                                rng.random_range(-40.0..40.0),
                            ),
                    };
                    let table = table_pose(rng, centre, 120.0);
                    ImagePlan {
                        im_id,
                        instances: vec![(object, pose)],
                        distractors: vec![(other, distractor)],
                        table,
                        noise_seed,
                    }
                }
                SceneStyle::Cluttered => {
                    let centre = Vector3::new(
                        rng.random_range(-30.0..30.0),
                        rng.random_range(-20.0..20.0),
                        rng.random_range(800.0..950.0),
                    );
                    let start: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                    let instances = (0..objects.len())
                        .map(|k| {
                            let angle = start
                                + std::f64::consts::TAU * k as f64 / objects.len() as f64
                                + rng.random_range(-0.3..0.3);
                            let radius = rng.random_range(45.0..85.0);
                            let offset = Vector3::new(
                                radius * angle.cos(),
                                0.8 * radius * angle.sin(),
                                rng.random_range(-90.0..90.0),
                            );
                            (
                                k,
                                Pose {
                                    rotation: random_rotation(rng),
                                    translation: centre + offset,
                                },
                            )
                        })
                        .collect();
                    let table = table_pose(rng, centre, 200.0);
                    ImagePlan {
                        im_id,
                        instances,
                        distractors: Vec::new(),
                        table,
                        noise_seed,
                    }
                }
            }
        })
        .collect()
}

/// The files of one rendered image.
struct ImageOutput {
    gt: Vec<SceneGtEntry>,
    info: Vec<SceneGtInfoEntry>,
}

/// What is behind the objects of an image.
#[derive(Clone, Copy)]
enum Backdrop<'a> {
    /// The table mesh, rendered with the objects under the default light.
    Table(&'a crate::mesh::Mesh),
    /// A fused image ([`fused`]): a procedural background, random light and
    /// pasted occluders.
    Fused,
}

/// Renders and writes one image; returns its annotations.
fn write_image(
    dir: &Path,
    camera: &Camera,
    objects: &[SynthObject],
    backdrop: Backdrop<'_>,
    plan: &ImagePlan,
) -> Result<ImageOutput> {
    let mut scene: Vec<RenderObject> = plan
        .instances
        .iter()
        .chain(&plan.distractors)
        .map(|&(k, pose)| RenderObject {
            mesh: &objects[k].mesh,
            pose,
        })
        .collect();
    let (w, h) = (camera.width, camera.height);
    // The composition's draws come from their own stream, so the sensor
    // noise below is drawn as for a plain image.
    let mut composition = ChaCha8Rng::seed_from_u64(plan.noise_seed ^ 0x9e37_79b9_7f4a_7c15);
    let frame_of = |scene: &[RenderObject], light| {
        let options = RenderOptions {
            shade: true,
            light,
            ..RenderOptions::default()
        };
        render(camera, scene, &options)
    };
    let (frame, composite) = match backdrop {
        Backdrop::Table(table) => {
            scene.push(RenderObject {
                mesh: table,
                pose: plan.table,
            });
            let mut frame = frame_of(&scene, Light::default());
            // The frame's images move into the composite; the masks below
            // read only `frame.object`.
            let composite = fused::Composite {
                rgb: frame.rgb.take().unwrap_or_default(),
                occluded: vec![false; frame.depth.len()],
                depth: std::mem::take(&mut frame.depth),
                incidence: std::mem::take(&mut frame.incidence),
            };
            (frame, composite)
        }
        Backdrop::Fused => {
            let lighting = fused::Lighting::random(&mut composition);
            let frame = frame_of(&scene, lighting.light);
            let (wu, hu) = (w as usize, h as usize);
            let background = fused::background(&mut composition, wu, hu);
            let farthest = frame.depth.iter().copied().fold(0.0f32, f32::max);
            let z0 = farthest + composition.random_range(100.0..500.0f32);
            let plane = fused::background_depth(&mut composition, wu, hu, z0);
            let rendered = frame.rgb.as_deref().unwrap_or_default();
            let mut composite = fused::Composite {
                rgb: (0..wu * hu)
                    .map(|i| {
                        if frame.object[i] != 0 {
                            lighting.apply(rendered[i], i % wu, i / wu, wu, hu)
                        } else {
                            background[i].map(|c| c.round().clamp(0.0, 255.0) as u8)
                        }
                    })
                    .collect(),
                depth: (0..wu * hu)
                    .map(|i| {
                        if frame.object[i] != 0 {
                            frame.depth[i]
                        } else {
                            plane[i]
                        }
                    })
                    .collect(),
                incidence: (0..wu * hu)
                    .map(|i| {
                        if frame.object[i] != 0 {
                            frame.incidence[i]
                        } else {
                            1.0
                        }
                    })
                    .collect(),
                occluded: vec![false; wu * hu],
            };
            // The annotated instances come first in the scene: object ids
            // 1..=instances.
            let mut instance_pixels = vec![Vec::new(); plan.instances.len()];
            for (i, &o) in frame.object.iter().enumerate() {
                if let Some(pixels) = instance_pixels.get_mut(usize::from(o).wrapping_sub(1)) {
                    pixels.push(i);
                }
            }
            let chance = if plan.instances.len() == 1 {
                FUSED_OCCLUSION_SINGLE
            } else {
                FUSED_OCCLUSION_CLUTTERED
            };
            fused::paste_occluders(
                &mut composition,
                &mut composite,
                wu,
                hu,
                &instance_pixels,
                chance,
            );
            (frame, composite)
        }
    };

    // Sensor model.
    let mut rng = ChaCha8Rng::seed_from_u64(plan.noise_seed);
    let grazing = GRAZING_LIMIT_DEG.to_radians().cos() as f32;
    let noisy: Vec<f32> = composite
        .depth
        .iter()
        .zip(&composite.incidence)
        .map(|(&z, &cos)| {
            // Draws only where a surface is seen: the stream stays seeded
            // and ordered, without two draws per background pixel.
            if z <= 0.0 || cos < grazing || rng.random::<f64>() < DROPOUT {
                return 0.0;
            }
            let n = normal(&mut rng);
            let zm = f64::from(z) / 1000.0;
            let sigma = 1.2 + 1.9 * (zm - 0.4).powi(2);
            (f64::from(z) + sigma * n).round().max(0.0) as f32
        })
        .collect();

    let name = format!("{:06}", plan.im_id);
    write_rgb_png(
        &dir.join("rgb").join(format!("{name}.png")),
        w,
        h,
        &composite.rgb,
    )?;
    write_png_u16(
        &dir.join("depth").join(format!("{name}.png")),
        w,
        h,
        depth_to_u16(&noisy, camera.depth_scale),
    )?;

    let mut gt = Vec::new();
    let mut info = Vec::new();
    for (gt_id, &(k, pose)) in plan.instances.iter().enumerate() {
        let alone = render_depth(camera, &objects[k].mesh, &pose);
        let full: Vec<bool> = alone.depth.iter().map(|&z| z > 0.0).collect();
        let mut visible = frame.visible_mask(gt_id);
        for (v, &hidden) in visible.iter_mut().zip(&composite.occluded) {
            *v &= !hidden;
        }
        let all = full.iter().filter(|&&m| m).count() as u64;
        let visib = visible.iter().filter(|&&m| m).count() as u64;
        let valid = full
            .iter()
            .zip(&noisy)
            .filter(|&(&m, &z)| m && z > 0.0)
            .count() as u64;
        let mask_name = format!("{name}_{gt_id:06}.png");
        write_mask_png(&dir.join("mask").join(&mask_name), w, h, &full)?;
        write_mask_png(&dir.join("mask_visib").join(&mask_name), w, h, &visible)?;
        gt.push(SceneGtEntry::new(objects[k].id, &pose));
        info.push(SceneGtInfoEntry {
            bbox_obj: mask_bbox(&full, w),
            bbox_visib: mask_bbox(&visible, w),
            px_count_all: all,
            px_count_valid: valid,
            px_count_visib: visib,
            visib_fract: if all > 0 {
                visib as f64 / all as f64
            } else {
                0.0
            },
        });
    }
    Ok(ImageOutput { gt, info })
}

/// Writes one scene folder (fused images when `fused`); returns its
/// targets and its instance count.
#[allow(clippy::too_many_arguments)]
fn write_scene(
    root: &Path,
    split: &str,
    scene_id: u32,
    (dataset, style): (SynthStyle, SceneStyle),
    fused: bool,
    images: usize,
    objects: &[SynthObject],
    rng: &mut ChaCha8Rng,
    progress: &dyn Progress,
) -> Result<(Vec<TargetEntry>, usize)> {
    let dir = root.join(split).join(format!("{scene_id:06}"));
    for sub in ["rgb", "depth", "mask", "mask_visib"] {
        let d = dir.join(sub);
        std::fs::create_dir_all(&d).map_err(|e| Error::write(&d, e))?;
    }
    let plans = plan_scene(style, images, objects, rng);
    let table = shapes::table(600.0);
    let backdrop = if fused {
        Backdrop::Fused
    } else {
        Backdrop::Table(&table)
    };
    let outputs: Vec<ImageOutput> = plans
        .par_iter()
        .map(|plan| {
            let camera = dataset.camera(plan.im_id);
            let out = write_image(&dir, &camera, objects, backdrop, plan);
            progress.advance(1);
            out
        })
        .collect::<Result<_>>()?;
    let mut scene_gt = BTreeMap::new();
    let mut scene_info = BTreeMap::new();
    let mut scene_camera = BTreeMap::new();
    let mut targets = Vec::new();
    let mut instances = 0;
    for (plan, out) in plans.iter().zip(outputs) {
        for (g, i) in out.gt.iter().zip(&out.info) {
            if i.visib_fract >= MIN_TARGET_VISIBILITY {
                targets.push(TargetEntry {
                    scene_id,
                    im_id: plan.im_id,
                    obj_id: g.obj_id,
                    inst_count: 1,
                });
            }
        }
        instances += out.gt.len();
        scene_gt.insert(plan.im_id, out.gt);
        scene_info.insert(plan.im_id, out.info);
        scene_camera.insert(
            plan.im_id,
            SceneCameraEntry::new(&dataset.camera(plan.im_id)),
        );
    }
    write_json(&dir.join("scene_gt.json"), &scene_gt)?;
    write_json(&dir.join("scene_gt_info.json"), &scene_info)?;
    write_json(&dir.join("scene_camera.json"), &scene_camera)?;
    Ok((targets, instances))
}

/// Generates the dataset into `out`, which must not exist yet. Everything is
/// written into a temporary folder beside it, renamed to `out` at the end,
/// so an interrupted run leaves no half-written dataset.
pub fn generate(out: &Path, config: &SynthConfig, progress: &dyn Progress) -> Result<SynthSummary> {
    if config.test_images == 0 {
        return Err(Error::setting("images per scene", 0, "must be at least 1"));
    }
    let staging = crate::output::stage_folder(out)?;
    let root: PathBuf = staging.path().to_path_buf();

    let style = config.style;
    let mut objects = synthetic_objects();
    for (object, id) in objects.iter_mut().zip(style.object_ids()) {
        object.id = id;
    }
    let unseen = style.unseen_objects(&objects);
    let mut all: Vec<&SynthObject> = objects.iter().chain(&unseen).collect();
    all.sort_by_key(|o| o.id);
    let models: Vec<ModelToWrite> = all
        .iter()
        .map(|o| ModelToWrite {
            id: o.id,
            mesh: &o.mesh,
            symmetries_discrete: &o.symmetries_discrete,
            symmetries_continuous: &o.symmetries_continuous,
        })
        .collect();
    write_models(&root.join("models"), &models)?;
    write_models(&root.join("models_eval"), &models)?;
    let params = style.kind().params();
    write_json(
        &root.join(params.camera_file),
        &CameraFile::new(&style.camera(0)),
    )?;

    let total = 2 * (config.test_images + config.train_images + config.fused_images);
    progress.begin("rendering images", total as u64);
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut targets = Vec::new();
    let mut instances = 0;
    let (test, train) = (params.test_split, params.train_split);
    let [single, cluttered] = style.test_scene_ids();
    let scenes = [
        (test, single, SceneStyle::Single, false, config.test_images),
        (
            test,
            cluttered,
            SceneStyle::Cluttered,
            false,
            config.test_images,
        ),
        (train, 1, SceneStyle::Single, false, config.train_images),
        (train, 2, SceneStyle::Cluttered, false, config.train_images),
        (train, 3, SceneStyle::Single, true, config.fused_images),
        (train, 4, SceneStyle::Cluttered, true, config.fused_images),
    ];
    for (split, scene_id, scene_style, fused, images) in scenes {
        if images == 0 {
            continue;
        }
        let (t, n) = write_scene(
            &root,
            split,
            scene_id,
            (style, scene_style),
            fused,
            images,
            &objects,
            &mut rng,
            progress,
        )?;
        instances += n;
        if split == test {
            targets.extend(t);
        }
    }
    progress.end();
    targets.sort();
    write_json(&root.join(TARGETS_FILE), &targets)?;
    let provenance = Provenance {
        generator: format!(
            "posebench {} {}",
            env!("CARGO_PKG_VERSION"),
            config.command_line()
        ),
        kind: Some(style.name().to_string()),
        depth: "synthetic: rendered from the ground truth with a seeded sensor-noise model"
            .to_string(),
        object_names: objects.iter().map(|o| (o.id, o.name.to_string())).collect(),
        scenes: BTreeMap::from([
            (
                format!("{single:06}"),
                "lm-style: one annotated object per image and an unannotated distractor"
                    .to_string(),
            ),
            (
                format!("{cluttered:06}"),
                "lmo-style: all six objects in every image, occluding each other".to_string(),
            ),
        ])
        .into_iter()
        .chain((config.fused_images > 0).then(|| [
            (
                "000003".to_string(),
                "train only, fused (cut and paste): scene 1's style over procedural backgrounds, random light, pasted occluders".to_string(),
            ),
            (
                "000004".to_string(),
                "train only, fused (cut and paste): scene 2's style over procedural backgrounds, random light, pasted occluders".to_string(),
            ),
        ]).into_iter().flatten())
        .collect(),
        unseen_objects: unseen.iter().map(|o| o.id).collect(),
    };
    write_json(&root.join(PROVENANCE_FILE), &provenance)?;

    crate::output::publish_folder(staging, out)?;
    Ok(SynthSummary {
        images: total,
        instances,
        targets: targets.len(),
    })
}
