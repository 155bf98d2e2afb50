//! Benchmarks of data preparation: farthest point sampling of 8 keypoints
//! over 10,000 vertices, one 640 x 480 depth render of an LM-O model, one
//! mask PNG encode, and `prepare-data samples` on the synthetic dataset
//! against decoding alone the PNGs it reads.

use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use posebench::dataset::{ModelSet, open_dataset};
use posebench::image_io::{read_depth_image, read_mask_png, read_rgb, write_mask_png};
use posebench::keypoints::KeypointsFile;
use posebench::keypoints::{bounding_box_centre, farthest_point_sampling};
use posebench::math::Point3;
use posebench::mesh::load_mesh;
use posebench::prepare::samples::{SampleSettings, write_samples};
use posebench::progress::Silent;
use posebench::render::render_depth;
use posebench::synth::{SynthConfig, generate};
use rand::{RngExt, SeedableRng};

fn shared() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared")
}

fn fps(c: &mut Criterion) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let points: Vec<Point3> = (0..10_000)
        .map(|_| {
            Point3::new(
                rng.random_range(-50.0..50.0),
                rng.random_range(-40.0..40.0),
                rng.random_range(-30.0..30.0),
            )
        })
        .collect();
    let centre = bounding_box_centre(&points);
    c.bench_function("fps_8_of_10000_vertices", |b| {
        b.iter(|| farthest_point_sampling(&points, &centre, 8))
    });
}

fn render(c: &mut Criterion) {
    let dataset = open_dataset(&shared().join("lmo"), None).expect("../shared/lmo is needed");
    let image = dataset.images.values().next().unwrap();
    let gt = image.instances.iter().find(|g| g.obj_id == 8).unwrap();
    let mesh = load_mesh(&dataset.objects[&8].model(ModelSet::Full).0.path).unwrap();
    c.bench_function("render_depth_640x480_lmo_driller", |b| {
        b.iter(|| render_depth(&image.camera, &mesh, &gt.pose))
    });
    let r = render_depth(&image.camera, &mesh, &gt.pose);
    let mask: Vec<bool> = r.depth.iter().map(|&z| z > 0.0).collect();
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("m.png");
    c.bench_function("encode_mask_png_640x480", |b| {
        b.iter(|| write_mask_png(&path, 640, 480, &mask).unwrap())
    });
}

fn samples(c: &mut Criterion) {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("synth");
    generate(&root, &SynthConfig::default(), &Silent).unwrap();
    let dataset = open_dataset(&root, None).unwrap();
    let keypoints = KeypointsFile::sample(&dataset, ModelSet::Full, 8).unwrap();
    let settings = SampleSettings {
        points: 500,
        seed: 0,
        crop_size: 64,
    };
    let out = tmp.path().join("s.npz");
    let mut group = c.benchmark_group("samples_synthetic_test_split");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(20));
    group.bench_function("prepare_data_samples", |b| {
        b.iter(|| write_samples(&dataset, &keypoints, "bench", &settings, &out, &Silent).unwrap())
    });
    group.bench_function("decode_only", |b| {
        b.iter(|| {
            use rayon::prelude::*;
            dataset.images.par_iter().for_each(|(_, image)| {
                let size = Some((image.camera.width, image.camera.height));
                read_rgb(image.files.rgb.as_deref().unwrap(), size).unwrap();
                read_depth_image(image.files.depth.as_deref().unwrap(), 1.0, size).unwrap();
                for m in image.files.visible_masks.iter().flatten() {
                    read_mask_png(m, size).unwrap();
                }
            })
        })
    });
    group.finish();
}

criterion_group!(benches, fps, render, samples);
criterion_main!(benches);
