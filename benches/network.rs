//! Inference of the shipped network (`data/models/pkvnet-synth.onnx`)
//! through ONNX Runtime: per instance at batch 1 and at batch 32, on the
//! instances of the synthetic lmo-style scene, with every thread of the
//! machine and with ONNX Runtime's sessions as run-eval builds them (one
//! intra-op thread per session, calls spread over rayon's workers).
//!
//! Needs the project's Python environment (`bash scripts/setup_python.sh`),
//! which provides the ONNX Runtime library.

use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use posebench::backend::DirectionModel;
use posebench::backend::onnx::OnnxModel;
use posebench::dataset::{ModelSet, open_dataset};
use posebench::keypoints::KeypointsFile;
use posebench::observation::Observation;
use posebench::pipeline::voting::VotingSettings;
use posebench::pipeline::{MaskSource, PipelineSettings, observe};
use posebench::progress::Silent;
use posebench::synth::{SynthConfig, generate};
use rayon::prelude::*;

const POINTS: usize = 500;

fn inference(c: &mut Criterion) {
    let model_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/models/pkvnet-synth.onnx");
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("synth");
    generate(&root, &SynthConfig::default(), &Silent).unwrap();
    let dataset = open_dataset(&root, None).unwrap();
    let keypoints = KeypointsFile::sample(&dataset, ModelSet::Full, 8).unwrap();
    let model = OnnxModel::load(&model_path, 9, POINTS, 32)
        .unwrap_or_else(|e| panic!("{e} (the benchmark needs bash scripts/setup_python.sh)"));
    let settings = PipelineSettings {
        points: POINTS,
        seed: 0,
        voting: VotingSettings::default(),
        refiners: Vec::new(),
        masks: MaskSource::Dataset,
    };
    let observations: Vec<Observation> = dataset
        .images
        .keys()
        .filter(|id| id.scene_id == 2)
        .flat_map(|&id| observe(&dataset, id, &keypoints, model.crop_size(), &settings).unwrap())
        .take(64)
        .collect();
    let all: Vec<&Observation> = observations.iter().collect();
    let mut group = c.benchmark_group("shipped_network_inference");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(10))
        .throughput(Throughput::Elements(all.len() as u64));
    for batch in [1usize, 32] {
        group.bench_function(format!("{}_instances_batch_{batch}", all.len()), |b| {
            b.iter(|| {
                all.par_chunks(batch)
                    .map(|chunk| model.predict(chunk).unwrap().len())
                    .sum::<usize>()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, inference);
criterion_main!(benches);
