//! Pictures of poses: the overlays' contours against the rendered masks,
//! `visualize` on a real run (and on a dataset without RGB), and the
//! report's galleries, visibility plots and error histograms in headless
//! Chromium.

use std::path::{Path, PathBuf};

use assert_cmd::Command;
use posebench::dataset::{ImageId, open_dataset};
use posebench::mesh::load_mesh;
use posebench::render::render_depth;
use posebench::visualize::{CAPTION_HEIGHT, Caption, OverlayScene, TRUTH_COLOUR, draw_overlay};

use crate::common;

fn posebench() -> Command {
    Command::cargo_bin("posebench").unwrap()
}

/// `run-eval` of the MegaPose estimates on LM-O into `out`.
fn megapose_run(shared: &Path, out: &Path) -> PathBuf {
    common::run_eval_poses(&shared.join("lmo"), &common::megapose_csv(shared), out, &[]);
    out.to_path_buf()
}

/// The pixels of a mask's edge: its pixels with a 4-neighbour in the image outside it.
fn mask_edge(mask: &[bool], w: usize, h: usize) -> Vec<bool> {
    (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            mask[i]
                && ((x > 0 && !mask[i - 1])
                    || (x + 1 < w && !mask[i + 1])
                    || (y > 0 && !mask[i - w])
                    || (y + 1 < h && !mask[i + w]))
        })
        .collect()
}

/// Whether pixel `i` is within 1 px (in x and y) of a pixel of `set`.
fn near(set: &[bool], i: usize, w: usize, h: usize) -> bool {
    let (x, y) = ((i % w) as i64, (i / w) as i64);
    (-1..=1).any(|dy| {
        (-1..=1).any(|dx| {
            let (nx, ny) = (x + dx, y + dy);
            nx >= 0
                && ny >= 0
                && nx < w as i64
                && ny < h as i64
                && set[ny as usize * w + nx as usize]
        })
    })
}

#[test]
fn the_drawn_truth_contour_lies_on_the_edge_of_the_rendered_truth_mask() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let dataset = open_dataset(&shared.join("lmo"), None).unwrap();
    let id = ImageId {
        scene_id: 2,
        im_id: 3,
    };
    let image = &dataset.images[&id];
    let rgb = image.read_rgb(id).unwrap();
    let (w, h) = (image.camera.width as usize, image.camera.height as usize);
    let caption = Caption {
        title: "t".into(),
        detail: "d".into(),
        passed: true,
    };
    for instance in &image.instances {
        let mesh = load_mesh(&dataset.objects[&instance.obj_id].full.path).unwrap();
        let scene = OverlayScene {
            rgb: &rgb,
            camera: &image.camera,
            mesh: &mesh,
            truth: instance.pose,
            estimate: None,
        };
        let overlay = draw_overlay(&scene, &caption);
        assert_eq!(
            (overlay.image.width, overlay.image.height),
            (w as u32, h as u32 + CAPTION_HEIGHT)
        );
        // The mask rendered on its own, the whole image.
        let mask: Vec<bool> = render_depth(&image.camera, &mesh, &instance.pose)
            .depth
            .iter()
            .map(|&z| z > 0.0)
            .collect();
        let edge = mask_edge(&mask, w, h);
        let drawn: Vec<bool> = (0..w * h)
            .map(|i| overlay.image.pixels[i] == TRUTH_COLOUR && rgb.pixels[i] != TRUTH_COLOUR)
            .collect();
        let obj = instance.obj_id;
        assert!(edge.iter().any(|&e| e), "object {obj}: no edge");
        for i in 0..w * h {
            assert!(
                !drawn[i] || near(&edge, i, w, h),
                "object {obj}: pixel {i} is drawn off the edge"
            );
            assert!(
                !edge[i] || drawn[i],
                "object {obj}: edge pixel {i} is not drawn"
            );
        }
        // At the ground-truth pose the estimate's contour is the ground
        // truth's, drawn under it, and its fill covers the mask.
        let at_truth = draw_overlay(
            &OverlayScene {
                estimate: Some(instance.pose),
                ..scene
            },
            &caption,
        );
        assert_eq!(
            at_truth.estimate_contour.as_ref(),
            Some(&at_truth.truth_contour)
        );
        assert_eq!(at_truth.truth_contour, overlay.truth_contour);
        for i in 0..w * h {
            let truth_coloured =
                at_truth.image.pixels[i] == TRUTH_COLOUR && rgb.pixels[i] != TRUTH_COLOUR;
            assert_eq!(truth_coloured, drawn[i], "object {obj}: pixel {i}");
            if mask[i] && !at_truth.truth_contour[i] {
                assert_ne!(
                    at_truth.image.pixels[i], rgb.pixels[i],
                    "object {obj}: pixel {i} is not filled"
                );
            }
        }
    }
}

#[test]
fn visualize_draws_a_runs_worst_targets_and_names_the_images_it_skipped() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let run = megapose_run(&shared, &tmp.path().join("run"));
    let draw = |threads: &str, out: &Path| {
        let output = posebench()
            .args([
                "--threads",
                threads,
                "visualize",
                "--select",
                "worst:3",
                "--objects",
                "5,8",
            ])
            .arg("--run")
            .arg(&run)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap();
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        String::from_utf8(output.stdout).unwrap()
    };
    let out = tmp.path().join("pictures");
    let stdout = draw("2", &out);
    assert!(
        stdout.contains("drew 6 targets of 2 objects (worst:3 per object)"),
        "{stdout}"
    );
    // LM-O has the RGB of 20 of its 200 images.
    assert!(
        stdout.contains("targets in 180 images skipped, the dataset has no RGB image of them"),
        "{stdout}"
    );
    let overlays = std::fs::read_to_string(out.join("overlays.csv")).unwrap();
    let rows: Vec<Vec<&str>> = overlays
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 6);
    for row in &rows {
        let picture = image::open(out.join(row[0])).unwrap();
        assert_eq!(
            (picture.width(), picture.height()),
            (640, 480 + CAPTION_HEIGHT)
        );
        let thumb = image::open(out.join("thumbs").join(row[0])).unwrap();
        assert_eq!((thumb.width(), thumb.height()), (160, 160));
    }
    // Worst first within each object: the errors fall.
    for obj in ["5", "8"] {
        let errors: Vec<f64> = rows
            .iter()
            .filter(|r| r[4] == obj)
            .map(|r| r[7].parse::<f64>().unwrap())
            .collect();
        assert_eq!(errors.len(), 3);
        assert!(errors.windows(2).all(|p| p[0] >= p[1]), "{errors:?}");
    }
    let page = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(page.contains("Gallery: run") && page.contains("thumbs/scene000002_"));
    // A run's page has no Markdown report beside it: it gives each bin's
    // targets itself, under the plots.
    let plots = page.find("Accuracy against the visible fraction").unwrap();
    let counts = page
        .find("<h3>ADD(-S) accuracy against the visible fraction</h3>")
        .unwrap();
    assert!(plots < counts && page[counts..].contains("<th>Object</th>"));
    // The pictures do not depend on the thread count.
    let single = tmp.path().join("single");
    draw("1", &single);
    for row in &rows {
        assert_eq!(
            std::fs::read(out.join(row[0])).unwrap(),
            std::fs::read(single.join(row[0])).unwrap()
        );
    }
}

#[test]
fn visualize_on_a_dataset_without_rgb_exits_2_with_one_line() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let dataset = tmp.path().join("lmo");
    common::copy_tree(&shared.join("lmo"), &dataset);
    std::fs::remove_dir_all(dataset.join("test/000002/rgb")).unwrap();
    let run = tmp.path().join("run");
    common::run_eval_poses(&dataset, &common::ground_truth_csv(&shared), &run, &[]);
    let output = posebench()
        .arg("visualize")
        .arg("--run")
        .arg(&run)
        .arg("--out")
        .arg(tmp.path().join("pictures"))
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8(output.stderr).unwrap();
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("the dataset has no RGB images"), "{stderr}");
    assert!(!tmp.path().join("pictures").exists());
}

#[test]
fn the_report_shows_galleries_visibility_plots_and_histograms_in_headless_chromium() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let run = megapose_run(&shared, &tmp.path().join("run"));
    let report = tmp.path().join("report");
    posebench()
        .arg("compare-methods")
        .arg(format!("--run=MegaPose={}", run.display()))
        .arg("--out")
        .arg(&report)
        .assert()
        .success();
    let Some(dom) = common::chromium_dom(&report.join("index.html"), &tmp.path().join("profile"))
    else {
        return;
    };
    // A gallery: per object the best, median and worst target, each a
    // thumbnail that opens the full-size picture, both beside the page.
    assert!(dom.contains("<h3>Gallery: MegaPose</h3>"), "gallery");
    for object in [
        "ape (object 1)",
        "driller (object 8)",
        "holepuncher (object 12)",
    ] {
        assert!(dom.contains(&format!("<h4>{object}</h4>")), "{object}");
    }
    let thumbs: Vec<&str> = dom
        .match_indices("<img src=\"")
        .map(|(i, _)| {
            let rest = &dom[i + 10..];
            &rest[..rest.find('"').unwrap()]
        })
        .collect();
    assert!(thumbs.len() >= 16, "{} thumbnails", thumbs.len());
    for thumb in &thumbs {
        assert!(thumb.starts_with("gallery/0-MegaPose/thumbs/"), "{thumb}");
        assert!(report.join(thumb).is_file(), "{thumb}");
        assert!(
            report.join(thumb.replace("/thumbs", "")).is_file(),
            "{thumb}"
        );
    }
    assert!(dom.contains("best: scene 2 image"));
    assert!(dom.contains("worst: scene 2 image"));
    // Accuracy against the visible fraction: all objects under ADD(-S) and
    // both ARs, and ADD(-S) per object, with labelled axes and a legend.
    assert!(dom.contains("<h3>Accuracy against the visible fraction</h3>"));
    // (plotters writes each SVG text on a line of its own.)
    let label = |text: &str| format!("\n{text}\n");
    assert_eq!(
        dom.matches(&label("visible fraction of the object"))
            .count(),
        3 + 8
    );
    assert!(dom.contains(&label("ADD(-S) accuracy (%)")));
    assert!(dom.contains(&label("AR_MSSD (0 to 1)")) && dom.contains(&label("AR_MSPD (0 to 1)")));
    // The error histograms, one per object, with the threshold line's label.
    assert!(dom.contains("<h3>Error distributions: ADD(-S) / diameter</h3>"));
    assert_eq!(dom.matches(&label("ADD(-S) / diameter")).count(), 8);
    assert_eq!(dom.matches(&label("0.1 x diameter")).count(), 8);
    assert!(dom.contains("MegaPose (44 over 0.5 or none)"));
    // Each plot is an SVG file beside the page too, and the bins a CSV.
    assert!(
        report
            .join("plots/occlusion_visibility_ad_all.svg")
            .is_file()
    );
    assert!(report.join("plots/occlusion_errors_8.svg").is_file());
    let csv = std::fs::read_to_string(report.join("occlusion_visibility.csv")).unwrap();
    assert!(csv.starts_with("run,obj_id,bin_low,bin_high,targets,ad,ar_mssd,ar_mspd\n"));
    let markdown = std::fs::read_to_string(report.join("occlusion.md")).unwrap();
    assert!(markdown.contains("## ADD(-S) accuracy against the visible fraction"));
}
