//! Speed of the pictures: `visualize`'s drawing of 100 overlays of the
//! MegaPose estimates on the RGB images of LM-O (each: the RGB decoded once
//! per image, both silhouettes rendered, the overlay, its caption and its
//! thumbnail composed, both encoded as PNG), on every core.

use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use posebench::compare::read_run;
use posebench::dataset::open_dataset;
use posebench::progress::Silent;
use posebench::run::{Backend, RunConfig, execute};
use posebench::visualize::Selection;
use posebench::visualize::gallery::{DrawRequest, draw_gallery};

fn overlays(c: &mut Criterion) {
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared");
    let csv = shared.join("peer/bop_toolkit_lmo/cnos-fastsammegapose_lmo-test_16ab01bd-f020-4194-9750-d42fc7f875d2.csv");
    if !csv.is_file() {
        eprintln!("skipping the pictures benchmark: ../shared not found");
        return;
    }
    let out = std::env::temp_dir().join(format!("posebench-bench-pictures-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let config = RunConfig::new(shared.join("lmo"), Backend::Poses { file: csv });
    execute(&config, &Silent)
        .unwrap()
        .write(&out, false)
        .unwrap();
    let run = read_run("MegaPose", &out).unwrap();
    let dataset = open_dataset(&shared.join("lmo"), Some(run.kind)).unwrap();
    // 100 targets: the 20 with RGB of each of five objects.
    let request = DrawRequest {
        selections: vec![Selection::All(Some(20))],
        objects: Some(vec![5, 8, 9, 11, 12]),
        images: None,
        folder: String::new(),
    };
    let drawn = draw_gallery(&run, &dataset, &request, &Silent).unwrap();
    println!("overlays per iteration: {}", drawn.gallery.len());
    let mut group = c.benchmark_group("pictures");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(15));
    group.bench_function("visualize_overlays", |b| {
        b.iter(|| {
            draw_gallery(&run, &dataset, &request, &Silent)
                .unwrap()
                .files
                .len()
        })
    });
    group.finish();
    let _ = std::fs::remove_dir_all(&out);
}

criterion_group!(benches, overlays);
criterion_main!(benches);
