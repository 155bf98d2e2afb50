//! The `posebench` binary: run-eval end to end on real LM-O data,
//! determinism across thread counts, and one-line errors for bad input.

use crate::common;

use std::path::{Path, PathBuf};

use assert_cmd::Command;
use serde_json::Value;

fn posebench() -> Command {
    Command::cargo_bin("posebench").unwrap()
}

/// Runs `posebench [global] run-eval --dataset .. --backend poses:CSV --out .. [local]`.
fn run_eval_with(
    dataset: &Path,
    csv: &Path,
    out: &Path,
    global: &[&str],
    local: &[&str],
) -> assert_cmd::assert::Assert {
    posebench()
        .args(global)
        .arg("run-eval")
        .args(local)
        .arg("--dataset")
        .arg(dataset)
        .arg("--backend")
        .arg(format!("poses:{}", csv.display()))
        .arg("--out")
        .arg(out)
        .assert()
}

fn run_eval(dataset: &Path, csv: &Path, out: &Path, global: &[&str]) -> assert_cmd::assert::Assert {
    run_eval_with(dataset, csv, out, global, &[])
}

#[test]
fn run_eval_writes_errors_summary_and_table_that_name_the_protocol() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    run_eval(
        &shared.join("lmo"),
        &common::megapose_csv(&shared),
        &out,
        &[],
    )
    .success();
    let summary: Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["protocol"], "bop");
    assert_eq!(summary["targets"], 1445);
    assert_eq!(summary["evaluated"], 1205);
    assert_eq!(summary["missed"], 240);
    assert_eq!(summary["bop19"]["ar_mssd"], 0.49411764705882344);
    assert_eq!(summary["bop19"]["ar_mspd"], 0.6067128027681661);
    assert!(summary["bop19"]["ar_vsd"].is_null());
    assert_eq!(summary["ad"]["per_object"]["12"], 0.08);
    for key in ["ad", "add", "adi", "proj", "rete"] {
        assert!(
            summary[key]["mean_object"].is_f64() && summary[key]["overall"].is_f64(),
            "{key}"
        );
    }
    let errors = std::fs::read_to_string(out.join("errors.csv")).unwrap();
    let mut lines = errors.lines();
    assert_eq!(
        lines.next().unwrap(),
        "scene_id,im_id,obj_id,gt_id,est_score,visib_fract,diameter_mm,add_mm,adds_mm,ad_mm,mssd_mm,mspd_px,re_deg,te_mm,proj_px,vsd"
    );
    assert_eq!(lines.count(), 1205);
    let table = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert!(table.contains("protocol bop"));
    assert!(table.contains("| ape (1) | 38.3 | 175 |"));
    assert!(table.contains("| eggbox* (10) | 62.8 |"));
    assert!(table.contains("| **Mean over objects** | **44.9** |"));
    assert!(table.contains("| Mean over frames (weighted) | 44.5 | 1445 | 240 |"));
}

#[test]
fn outputs_are_byte_identical_at_any_thread_count() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let csv = common::megapose_csv(&shared);
    let lmo = shared.join("lmo");
    for protocol in ["bop", "densefusion", "pvn3d", "pvnet"] {
        let local = ["--protocol", protocol, "--seed", "0"];
        let one = tmp.path().join(format!("{protocol}-1"));
        let two = tmp.path().join(format!("{protocol}-2"));
        run_eval_with(&lmo, &csv, &one, &["--threads", "1"], &local).success();
        run_eval_with(&lmo, &csv, &two, &["--threads", "2"], &local).success();
        let mut files = vec!["errors.csv", "summary.json", "table.md"];
        if ["densefusion", "pvn3d"].contains(&protocol) {
            files.push("vertex_draws.csv");
        }
        for file in files {
            assert_eq!(
                std::fs::read(one.join(file)).unwrap(),
                std::fs::read(two.join(file)).unwrap(),
                "{protocol} {file}"
            );
        }
        let summary = std::fs::read_to_string(two.join("summary.json")).unwrap();
        assert!(summary.contains(&format!("\"protocol\": \"{protocol}\"")));
    }
    let summary = std::fs::read_to_string(tmp.path().join("densefusion-1/summary.json")).unwrap();
    assert!(summary.contains("500 seeded random vertices per frame and object"));
}

/// A one-object copy of the LM-O data (ape) under `tmp/lmo`, and its estimates.
fn mini_lmo(shared: &Path, tmp: &Path) -> (PathBuf, PathBuf) {
    let lmo = shared.join("lmo");
    let root = tmp.join("lmo");
    for set in ["models", "models_eval"] {
        std::fs::create_dir_all(root.join(set)).unwrap();
        std::fs::copy(
            lmo.join(set).join("obj_000001.ply"),
            root.join(set).join("obj_000001.ply"),
        )
        .unwrap();
        std::fs::write(
            root.join(set).join("models_info.json"),
            r#"{"1": {"diameter": 102.099, "min_x": -37.9343, "min_y": -38.7996, "min_z": -45.8845, "size_x": 75.8686, "size_y": 77.5992, "size_z": 91.769}}"#,
        )
        .unwrap();
    }
    std::fs::copy(lmo.join("camera.json"), root.join("camera.json")).unwrap();
    let targets: Vec<Value> =
        serde_json::from_slice(&std::fs::read(lmo.join("test_targets_bop19.json")).unwrap())
            .unwrap();
    let ape: Vec<&Value> = targets.iter().filter(|t| t["obj_id"] == 1).collect();
    std::fs::write(
        root.join("test_targets_bop19.json"),
        serde_json::to_vec(&ape).unwrap(),
    )
    .unwrap();
    std::fs::create_dir_all(root.join("test/000002")).unwrap();
    for f in ["scene_gt.json", "scene_gt_info.json", "scene_camera.json"] {
        std::fs::copy(
            lmo.join("test/000002").join(f),
            root.join("test/000002").join(f),
        )
        .unwrap();
    }
    let csv = std::fs::read_to_string(common::megapose_csv(shared)).unwrap();
    let mut lines = csv.lines();
    let mut mini = format!("{}\n", lines.next().unwrap());
    for line in lines.filter(|l| l.split(',').nth(2) == Some("1")) {
        mini.push_str(line);
        mini.push('\n');
    }
    let est = tmp.join("ape_lmo-test.csv");
    std::fs::write(&est, mini).unwrap();
    (root, est)
}

/// Runs run-eval and checks the bad-input contract: exit code 2, one line on
/// stderr that starts with `error:` and contains every `needle`, no panic,
/// and no output folder.
fn assert_bad_input(dataset: &Path, csv: &Path, out: &Path, needles: &[&str]) {
    let output = run_eval(dataset, csv, out, &[])
        .code(2)
        .get_output()
        .clone();
    let stderr = String::from_utf8(output.stderr).unwrap();
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
    assert!(stderr.starts_with("error: "), "{stderr}");
    for needle in needles {
        assert!(stderr.contains(needle), "'{needle}' missing from: {stderr}");
    }
    assert!(!out.exists(), "no partial output for: {stderr}");
}

#[test]
fn bad_input_gives_a_one_line_error_naming_the_file_and_no_output() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let (dataset, csv) = mini_lmo(&shared, tmp.path());
    let out = tmp.path().join("out");
    run_eval(&dataset, &csv, &out, &[]).success();
    std::fs::remove_dir_all(&out).unwrap();

    let good = std::fs::read_to_string(&csv).unwrap();
    let header = good.lines().next().unwrap().to_string();
    let first = good.lines().nth(1).unwrap().to_string();
    let fields: Vec<&str> = first.split(',').collect();
    let with = |i: usize, value: &str| {
        let mut f = fields.clone();
        f[i] = value;
        format!("{header}\n{}\n", f.join(","))
    };
    let bad_csv = |name: &str, text: &str| {
        let path = tmp.path().join(name);
        std::fs::write(&path, text).unwrap();
        path
    };
    let cases: Vec<(PathBuf, Vec<&str>)> = vec![
        (
            tmp.path().join("missing.csv"),
            vec!["cannot read", "missing.csv", "No such file"],
        ),
        (bad_csv("empty.csv", ""), vec!["empty.csv", "is empty"]),
        (
            bad_csv("header.csv", "a,b,c\n1,2,3\n"),
            vec!["header.csv", "line 1: header"],
        ),
        (
            bad_csv("short.csv", &format!("{header}\n2,3,1\n")),
            vec!["short.csv", "line 2", "3 fields, expected 7"],
        ),
        (
            bad_csv("scaled.csv", &with(4, "2 0 0 0 2 0 0 0 2")),
            vec!["scaled.csv", "line 2", "not orthonormal"],
        ),
        (
            bad_csv("nan.csv", &with(4, "NaN 0 0 0 1 0 0 0 1")),
            vec!["nan.csv", "line 2", "NaN"],
        ),
        (
            bad_csv("eight.csv", &with(4, "1 0 0 0 1 0 0 0")),
            vec!["eight.csv", "line 2", "R has 8 values"],
        ),
        (
            bad_csv("unknown.csv", &with(2, "99")),
            vec![
                "unknown.csv",
                "line 2",
                "object id 99 is not in the dataset",
            ],
        ),
        (
            bad_csv("score.csv", &with(3, "high")),
            vec!["score.csv", "line 2", "score 'high' is not a number"],
        ),
    ];
    for (path, needles) in &cases {
        assert_bad_input(&dataset, path, &out, needles);
    }

    // Broken dataset files, each in a fresh copy.
    let broken = |name: &str, damage: &dyn Fn(&Path)| {
        let copy = tmp.path().join(name).join("lmo");
        common::copy_tree(&dataset, &copy);
        damage(&copy);
        copy
    };
    let truncate = |path: PathBuf, keep: usize| {
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..keep.min(bytes.len())]).unwrap();
    };
    let d = broken("ply", &|d| {
        truncate(d.join("models_eval/obj_000001.ply"), 5000)
    });
    assert_bad_input(&d, &csv, &out, &["obj_000001.ply"]);
    let d = broken("json", &|d| {
        truncate(d.join("test/000002/scene_gt.json"), 3000)
    });
    assert_bad_input(&d, &csv, &out, &["scene_gt.json", "malformed JSON"]);
    let d = broken("camera", &|d| {
        std::fs::remove_file(d.join("test/000002/scene_camera.json")).unwrap()
    });
    assert_bad_input(&d, &csv, &out, &["scene_camera.json", "cannot read"]);
    let d = broken("info", &|d| {
        std::fs::write(
            d.join("models_eval/models_info.json"),
            r#"{"1": {"diameter": -1}}"#,
        )
        .unwrap()
    });
    assert_bad_input(
        &d,
        &csv,
        &out,
        &["models_info.json", "object 1", "diameter"],
    );
    let d = broken("targets", &|d| {
        std::fs::write(
            d.join("test_targets_bop19.json"),
            r#"[{"scene_id": 2, "im_id": 99999, "obj_id": 1, "inst_count": 1}]"#,
        )
        .unwrap()
    });
    assert_bad_input(&d, &csv, &out, &["test_targets_bop19.json", "image 99999"]);
    let d = broken("gt", &|d| {
        let path = d.join("test/000002/scene_gt.json");
        let text =
            std::fs::read_to_string(&path)
                .unwrap()
                .replacen("[0.87547542, ", "[8.7547542, ", 1);
        std::fs::write(&path, text).unwrap();
    });
    assert_bad_input(
        &d,
        &csv,
        &out,
        &["scene_gt.json", "image 3, instance 0", "not orthonormal"],
    );
    assert_bad_input(&tmp.path().join("nowhere"), &csv, &out, &["nowhere"]);
    let unnamed = broken("kind", &|_| {}).parent().unwrap().join("unnamed");
    std::fs::rename(tmp.path().join("kind/lmo"), &unnamed).unwrap();
    // Without models_eval/ nothing says which objects are symmetric.
    std::fs::remove_dir_all(unnamed.join("models_eval")).unwrap();
    assert_bad_input(&unnamed, &csv, &out, &["--dataset-kind", "models_eval"]);
}

#[test]
fn usage_errors_exit_with_code_two() {
    posebench()
        .args(["run-eval", "--dataset", "x"])
        .assert()
        .code(2);
    for (backend, protocol, message) in [
        ("pvnet:m.onnx", "bop", "unknown backend 'pvnet:m.onnx'"),
        (
            "poses:a.csv",
            "pvnet3d",
            "protocol 'pvnet3d' is unknown: the protocols are bop, densefusion, pvn3d, pvnet, posecnn",
        ),
        ("est.csv", "bop", "a results file is poses:est.csv"),
    ] {
        posebench()
            .args([
                "run-eval",
                "--dataset",
                "x",
                "--backend",
                backend,
                "--out",
                "o",
                "--protocol",
                protocol,
            ])
            .assert()
            .code(2)
            .stderr(predicates::str::contains(message));
    }
}

/// Writes `csv` with every translation divided by `divisor` and the scene
/// ids replaced by `scene` (when given); returns the new file.
fn rewritten_results(csv: &Path, out: &Path, divisor: f64, scene: Option<u32>) -> PathBuf {
    let text = std::fs::read_to_string(csv).unwrap();
    let mut lines = text.lines();
    let mut written = format!("{}\n", lines.next().unwrap());
    for line in lines {
        let mut cells: Vec<String> = line.split(',').map(str::to_string).collect();
        let t: Vec<String> = cells[5]
            .split(' ')
            .map(|v| (v.parse::<f64>().unwrap() / divisor).to_string())
            .collect();
        cells[5] = t.join(" ");
        if let Some(scene) = scene {
            cells[0] = scene.to_string();
        }
        written.push_str(&cells.join(","));
        written.push('\n');
    }
    std::fs::write(out, written).unwrap();
    out.to_path_buf()
}

#[test]
fn results_that_are_likely_wrong_warn_and_record_the_warning() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let csv = common::megapose_csv(&shared);
    let lmo = shared.join("lmo");
    for (name, divisor, scene, warning) in [
        ("metres", 1000.0, None, "translations look like metres"),
        (
            "other-scene",
            1.0,
            Some(7),
            "only 0 of the 1645 estimates are of a target",
        ),
    ] {
        let results = rewritten_results(
            &csv,
            &tmp.path().join(format!("{name}.csv")),
            divisor,
            scene,
        );
        let out = tmp.path().join(name);
        let assert = run_eval_with(&lmo, &results, &out, &[], &[]).success();
        let stderr = String::from_utf8_lossy(&assert.get_output().stderr).into_owned();
        assert!(
            stderr.contains(&format!("warning: {warning}")) || stderr.contains(warning),
            "{name}: {stderr}"
        );
        let summary: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
        let recorded = summary["warnings"].as_array().unwrap();
        assert!(
            recorded
                .iter()
                .any(|w| w.as_str().unwrap().contains(warning)),
            "{name}: {recorded:?}"
        );
    }
    // Estimates in millimetres of this dataset: no warning.
    let out = tmp.path().join("fine");
    let assert = run_eval_with(&lmo, &csv, &out, &[], &[]).success();
    assert!(!String::from_utf8_lossy(&assert.get_output().stderr).contains("warning"));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["warnings"], serde_json::json!([]));
}

/// The subcommands, nested ones with their parent.
const SUBCOMMANDS: &[&[&str]] = &[
    &[],
    &["run-eval"],
    &["merge"],
    &["compare-methods"],
    &["demo"],
    &["prepare-data"],
    &["prepare-data", "keypoints"],
    &["prepare-data", "render-gt"],
    &["prepare-data", "samples"],
    &["synth"],
    &["cache"],
];

#[test]
fn the_cache_command_lists_the_entries_runs_wrote_and_clears_them() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let (lmo, csv) = mini_lmo(&shared, tmp.path());
    let cache = tmp.path().join("cache");
    let in_cache = |args: &[&str]| {
        let output = posebench()
            .env("POSEBENCH_CACHE", &cache)
            .args(args)
            .output()
            .unwrap();
        assert!(output.status.success(), "{args:?}: {output:?}");
        String::from_utf8(output.stdout).unwrap()
    };
    // Each kind's line (and the total's): its name and how many entries.
    let counts = |listing: &str| -> Vec<(String, usize)> {
        listing
            .lines()
            .filter(|line| line.starts_with("  "))
            .map(|line| {
                let words: Vec<&str> = line.split_whitespace().collect();
                (words[0].to_string(), words[1].parse().unwrap())
            })
            .collect()
    };
    let total = |count: usize| vec![("total".to_string(), count)];
    let empty = in_cache(&["cache"]);
    assert!(empty.contains(&cache.display().to_string()), "{empty}");
    assert_eq!(counts(&empty), total(0), "{empty}");
    let out = tmp.path().join("run");
    in_cache(&[
        "run-eval",
        "--dataset",
        lmo.to_str().unwrap(),
        "--backend",
        &format!("poses:{}", csv.display()),
        "--out",
        out.to_str().unwrap(),
    ]);
    // The ape's graph and grid.
    let listed = in_cache(&["cache"]);
    let kinds = [("delaunay", 1), ("voronoi-grid", 1), ("total", 2)];
    let expected: Vec<(String, usize)> = kinds.iter().map(|&(k, n)| (k.to_string(), n)).collect();
    assert_eq!(counts(&listed), expected, "{listed}");
    let cleared = in_cache(&["cache", "--clear"]);
    assert_eq!(counts(&cleared), expected, "{cleared}");
    assert!(cleared.contains("deleted 2 entries"), "{cleared}");
    assert_eq!(counts(&in_cache(&["cache"])), total(0));
    // Off, there is nothing to list; a cache folder that is a file is an
    // error that names it.
    let off = posebench()
        .env("POSEBENCH_CACHE", "off")
        .arg("cache")
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&off.stdout).contains("no cache"));
    let file = tmp.path().join("a file");
    std::fs::write(&file, "").unwrap();
    let output = posebench()
        .env("POSEBENCH_CACHE", &file)
        .arg("cache")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("a file") && stderr.lines().count() == 1,
        "{stderr}"
    );
}

/// The help that `posebench SUBCOMMAND FLAG` prints.
fn help(subcommand: &[&str], flag: &str) -> String {
    let output = posebench()
        .args(subcommand)
        .arg(flag)
        .env("COLUMNS", "100")
        .output()
        .unwrap();
    assert!(output.status.success(), "{subcommand:?} {flag}");
    String::from_utf8(output.stdout).unwrap()
}

#[test]
fn every_subcommand_shows_an_example_in_its_help() {
    for subcommand in SUBCOMMANDS {
        let call = format!("{} ", [&["posebench"], *subcommand].concat().join(" "));
        for flag in ["-h", "--help"] {
            let help = help(subcommand, flag);
            assert!(
                help.contains("Example") && help.contains(&call),
                "{subcommand:?} {flag}: {help}"
            );
        }
    }
}

#[test]
fn short_help_gives_one_line_per_option_and_long_help_the_details() {
    for subcommand in SUBCOMMANDS {
        let short = help(subcommand, "-h");
        let long = help(subcommand, "--help");
        // An entry of a list (option, argument, subcommand) starts at most 6
        // columns in; a deeper line continues the entry above it.
        let mut in_list = false;
        for line in short.lines() {
            if line.ends_with(':') && !line.starts_with(' ') {
                in_list = ["Options:", "Arguments:", "Commands:"].contains(&line);
                continue;
            }
            let indent = line.len() - line.trim_start().len();
            assert!(
                !in_list || line.is_empty() || indent <= 6,
                "{subcommand:?} -h wraps an entry onto a second line: {line:?}\n{short}"
            );
        }
        assert!(
            short.lines().all(|line| line.chars().count() <= 120),
            "{subcommand:?} -h has a line over 120 characters:\n{short}"
        );
        assert!(long.len() >= short.len(), "{subcommand:?}");
    }
    // Where the details are: --help of run-eval says what each backend is.
    let short = help(&["run-eval"], "-h");
    let long = help(&["run-eval"], "--help");
    assert!(
        !short.contains("sigma_deg=S") && long.contains("sigma_deg=S"),
        "{long}"
    );
    assert!(long.lines().count() > short.lines().count() + 20);
}

#[test]
fn the_method_on_a_dataset_without_depth_says_how_to_render_it() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let assert = posebench()
        .args(["run-eval", "--backend", "oracle", "--dataset"])
        .arg(shared.join("lmo"))
        .arg("--out")
        .arg(tmp.path().join("oracle"))
        .assert()
        .code(2);
    let stderr = String::from_utf8_lossy(&assert.get_output().stderr).into_owned();
    assert!(
        stderr.contains("has no depth image") && stderr.contains("prepare-data render-gt"),
        "{stderr}"
    );
}

#[test]
fn the_installed_command_runs_the_demo_from_any_folder() {
    // What scripts/install.sh puts on PATH finds ONNX Runtime (.venv) and
    // the shipped network (data/models/) from another folder.
    if common::project_python(Some("onnxruntime")).is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let prefix = tmp.path().join("prefix");
    let install = std::process::Command::new("bash")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/install.sh"))
        .arg("--prefix")
        .arg(&prefix)
        .arg("--binary")
        .arg(env!("CARGO_BIN_EXE_posebench"))
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&install.stderr);
    assert!(install.status.success(), "{said}");
    assert!(said.contains("is not on PATH; add it"), "{said}");
    let elsewhere = tmp.path().join("elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap();
    let output = std::process::Command::new(prefix.join("bin/posebench"))
        .current_dir(&elsewhere)
        .args(["demo", "--images", "10", "--out", "demo"])
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains("Mean over objects"), "{stdout}");
    assert!(elsewhere.join("demo/lmo/summary.json").is_file());
}
