//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The `shared/` folder beside the project, or `None` (with a note) when it
/// is absent outside CI. In CI (`CI=true`) its absence fails the test.
pub fn shared_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("shared");
    if dir.join("lmo").is_dir() && dir.join("peer").is_dir() {
        return Some(dir);
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!(
            "../shared (with lmo/ and peer/) is required in CI but was not found at {}",
            dir.display()
        );
    }
    eprintln!("skipping: ../shared not found beside the project");
    None
}

/// The MegaPose estimates of the peer data.
pub fn megapose_csv(shared: &Path) -> PathBuf {
    shared.join("peer/bop_toolkit_lmo/cnos-fastsammegapose_lmo-test_16ab01bd-f020-4194-9750-d42fc7f875d2.csv")
}

/// The ground truth written as a results file.
pub fn ground_truth_csv(shared: &Path) -> PathBuf {
    shared.join("peer/bop_toolkit_lmo/gt-pbrreal-rgb-mmodel_lmo-test_lmo.csv")
}

/// Copies a folder tree (files are copied, not linked, and made writable).
pub fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_tree(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).unwrap();
            let mut perms = std::fs::metadata(&target).unwrap().permissions();
            #[allow(clippy::permissions_set_readonly_false)]
            perms.set_readonly(false);
            std::fs::set_permissions(&target, perms).unwrap();
        }
    }
}

/// Writes the synthetic dataset with `posebench synth ARGS --out TMP/synth`;
/// returns the temporary folder (keep it alive) and the dataset's path.
pub fn generate_synth(args: &[&str]) -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("synth");
    assert_cmd::Command::cargo_bin("posebench")
        .unwrap()
        .arg("synth")
        .args(args)
        .arg("--out")
        .arg(&root)
        .assert()
        .success();
    (tmp, root)
}

/// The Python of the project's environment (`.venv`, made by
/// `scripts/setup_python.sh`), or `None` (with a note) where it is missing
/// outside CI; in CI its absence fails the test. With `module`, the
/// environment must also import it (`torch` needs `setup_python.sh --train`).
pub fn project_python(module: Option<&str>) -> Option<PathBuf> {
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    let usable = python.is_file()
        && module.is_none_or(|m| {
            std::process::Command::new(&python)
                .args(["-c", &format!("import {m}")])
                .status()
                .is_ok_and(|s| s.success())
        });
    if usable {
        return Some(python);
    }
    let setup = match module {
        Some("torch") => "bash scripts/setup_python.sh --train",
        _ => "bash scripts/setup_python.sh",
    };
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("CI needs the project's Python environment: run {setup}");
    }
    eprintln!("skipping: the project's Python environment is missing (run {setup})");
    None
}

/// A JSON array of numbers as a YAML flow list (`[1, 0.5]`), as
/// `Linemod_preprocessed`'s YAML files write them.
pub fn json_list(v: &serde_json::Value) -> String {
    let items: Vec<String> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap().to_string())
        .collect();
    format!("[{}]", items.join(", "))
}

/// A JSON file, parsed.
pub fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// A BOP `models_info.json` as `Linemod_preprocessed`'s `models_info.yml`:
/// each object's diameter and discrete symmetries.
pub fn models_info_yml(info: &serde_json::Value) -> String {
    use std::fmt::Write as _;
    let mut yml = String::new();
    for (id, record) in info.as_object().unwrap() {
        let _ = writeln!(yml, "{id}:\n  diameter: {}", record["diameter"]);
        if let Some(syms) = record.get("symmetries_discrete") {
            let _ = writeln!(yml, "  symmetries_discrete:");
            for s in syms.as_array().unwrap() {
                let _ = writeln!(yml, "  - {}", json_list(s));
            }
        }
    }
    yml
}

/// A pair of the toolkit's error files: scene, image, object, ground-truth
/// id and the estimate's score (its bits: the score tells estimates apart).
pub type PairKey = (u64, u64, u64, usize, u64);

/// Every evaluated pair's errors, by the key of the toolkit's error files.
pub fn evaluated_pairs(
    ev: &posebench::evaluation::Evaluation,
) -> std::collections::BTreeMap<PairKey, posebench::evaluation::errors::ErrorSet> {
    ev.evaluated
        .iter()
        .flat_map(|e| {
            e.errors.iter().map(move |(gt_id, errors)| {
                (
                    (
                        u64::from(e.image.scene_id),
                        u64::from(e.image.im_id),
                        u64::from(e.obj_id),
                        *gt_id,
                        e.score.to_bits(),
                    ),
                    *errors,
                )
            })
        })
        .collect()
}

/// The key of ground truth `gt` of an entry of a toolkit error file.
pub fn official_pair_key(entry: &serde_json::Value, gt: &str) -> PairKey {
    (
        entry["scene_id"].as_u64().unwrap(),
        entry["im_id"].as_u64().unwrap(),
        entry["obj_id"].as_u64().unwrap(),
        gt.parse().unwrap(),
        entry["score"].as_f64().unwrap().to_bits(),
    )
}

/// The models and reference outputs of `scripts/make_test_onnx.py`, made
/// once with the project's Python environment; `None` (with a note) where
/// it is missing outside CI.
pub fn onnx_models() -> Option<&'static Path> {
    static DIR: OnceLock<Option<(tempfile::TempDir, PathBuf)>> = OnceLock::new();
    DIR.get_or_init(|| {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let python = project_python(None)?;
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("onnx");
        let status = std::process::Command::new(python)
            .arg(root.join("scripts/make_test_onnx.py"))
            .arg("--out")
            .arg(&out)
            .status()
            .unwrap();
        assert!(status.success(), "scripts/make_test_onnx.py failed");
        Some((tmp, out))
    })
    .as_ref()
    .map(|(_, p)| p.as_path())
}

/// Runs the project's Python script `script` (relative to the checkout)
/// with `args` and `--out out`, and returns what it printed.
pub fn run_script(python: &Path, script: &str, args: &[&str], out: &Path) -> std::process::Output {
    std::process::Command::new(python)
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join(script))
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// Debian's Chromium, or `None` (with a note) outside CI when it is missing.
pub fn chromium() -> Option<PathBuf> {
    let path = Path::new("/usr/bin/chromium");
    if path.is_file() {
        return Some(path.to_path_buf());
    }
    let in_ci = std::env::var("CI").is_ok_and(|v| v == "true");
    assert!(
        !in_ci,
        "chromium is required in CI (.ci/run installs Debian's package)"
    );
    eprintln!("skipping: no /usr/bin/chromium (apt-get install chromium)");
    None
}

/// The DOM of `page` as headless Chromium renders it (its profile in
/// `profile`), or `None` where Chromium is missing outside CI.
pub fn chromium_dom(page: &Path, profile: &Path) -> Option<String> {
    let chromium = chromium()?;
    let page = page.canonicalize().unwrap();
    let output = std::process::Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg("--dump-dom")
        .arg(format!("file://{}", page.display()))
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    Some(String::from_utf8(output.stdout).unwrap())
}

/// `posebench run-eval --dataset DATASET --backend poses:CSV EXTRA... --out OUT`, which must succeed.
pub fn run_eval_poses(dataset: &Path, csv: &Path, out: &Path, extra: &[&str]) {
    assert_cmd::Command::cargo_bin("posebench")
        .unwrap()
        .arg("run-eval")
        .arg("--dataset")
        .arg(dataset)
        .arg(format!("--backend=poses:{}", csv.display()))
        .args(extra)
        .arg("--out")
        .arg(out)
        .assert()
        .success();
}

/// `posebench synth --style STYLE --seed SEED --images IMAGES --out OUT`, which must succeed.
pub fn synth(out: &Path, style: &str, seed: u64, images: usize) {
    assert_cmd::Command::cargo_bin("posebench")
        .unwrap()
        .args(["synth", "--style", style, "--seed", &seed.to_string()])
        .args(["--images", &images.to_string(), "--out"])
        .arg(out)
        .assert()
        .success();
}
