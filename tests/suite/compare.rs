//! compare-methods end to end: snapshots of every format for fixed runs,
//! paired tests with known answers, protocol safety, other metrics, bad
//! input, and the HTML page rendered in headless Chromium.

use crate::common;

use std::path::{Path, PathBuf};

use assert_cmd::Command;
use serde_json::Value;

const FIXTURES: &str = "tests/fixtures/compare";
const SNAPSHOTS: &str = "tests/snapshots/compare";
const FILES: [&str; 8] = [
    "linemod.md",
    "linemod.csv",
    "linemod.tex",
    "occlusion.md",
    "occlusion.csv",
    "occlusion.tex",
    "report.json",
    "index.html",
];

fn posebench() -> Command {
    Command::cargo_bin("posebench").unwrap()
}

fn fixture(name: &str) -> String {
    format!("{FIXTURES}/{name}")
}

/// Runs compare-methods with `args` into a new folder; returns it.
fn compare(tmp: &Path, args: &[String]) -> PathBuf {
    let out = tmp.join("report");
    posebench()
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .arg("compare-methods")
        .args(args)
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    out
}

/// Runs compare-methods with `args` into `out`, expects exit 2 with no
/// panic, and returns its stderr.
fn compare_fails(args: &[String], out: &Path) -> String {
    let assert = posebench()
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .arg("compare-methods")
        .args(args)
        .arg("--out")
        .arg(out)
        .assert()
        .code(2);
    let stderr = String::from_utf8(assert.get_output().stderr.clone()).unwrap();
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

fn fixed_report(tmp: &Path) -> PathBuf {
    let args: Vec<String> = [
        format!("--run=A={}", fixture("lm-a")),
        format!("--run=B={}", fixture("lm-b")),
        format!("--run=O={}", fixture("lmo-a")),
        "--resamples=200".to_string(),
        "--seed=1".to_string(),
    ]
    .to_vec();
    compare(tmp, &args)
}

#[test]
fn every_format_matches_its_snapshot() {
    let tmp = tempfile::tempdir().unwrap();
    let out = fixed_report(tmp.path());
    let update = std::env::var("UPDATE_SNAPSHOTS").is_ok_and(|v| v == "1");
    let snapshots = Path::new(env!("CARGO_MANIFEST_DIR")).join(SNAPSHOTS);
    for file in FILES {
        let got = std::fs::read_to_string(out.join(file)).unwrap();
        let path = snapshots.join(file);
        if update {
            std::fs::create_dir_all(&snapshots).unwrap();
            std::fs::write(&path, &got).unwrap();
            continue;
        }
        let expected = std::fs::read_to_string(&path).unwrap_or_else(|_| {
            panic!(
                "{} is missing (UPDATE_SNAPSHOTS=1 writes it)",
                path.display()
            )
        });
        assert!(got == expected, "{file} differs from {}", path.display());
    }
}

/// Compares `actual` with the snapshot `dir/file` (UPDATE_SNAPSHOTS=1 writes it).
fn assert_snapshot(dir: &str, file: &str, got: &str) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(dir).join(file);
    if std::env::var("UPDATE_SNAPSHOTS").is_ok_and(|v| v == "1") {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, got).unwrap();
        return;
    }
    let expected = std::fs::read_to_string(&path).unwrap_or_else(|_| {
        panic!(
            "{} is missing (UPDATE_SNAPSHOTS=1 writes it)",
            path.display()
        )
    });
    assert!(got == expected, "{file} differs from {}", path.display());
}

#[test]
fn a_run_under_the_columns_protocol_leaves_it_unmarked_in_every_format() {
    // A pvnet run on every annotated frame beside table III: the PVNet
    // column (pvnet, every frame) is like for like, the others are not.
    let tmp = tempfile::tempdir().unwrap();
    let out = compare(
        tmp.path(),
        &[
            format!("--run=P={}", fixture("lmo-pvnet")),
            "--resamples=200".to_string(),
            "--seed=1".to_string(),
        ],
    );
    for file in [
        "occlusion.md",
        "occlusion.csv",
        "occlusion.tex",
        "report.json",
        "index.html",
    ] {
        let got = std::fs::read_to_string(out.join(file)).unwrap();
        assert_snapshot("tests/snapshots/compare-protocols", file, &got);
    }
    let md = std::fs::read_to_string(out.join("occlusion.md")).unwrap();
    assert!(
        md.contains("| PoseCNN ‡ | Pix2Pose ‡ | PVNet | DPOD ‡ | Paper ‡ | P |"),
        "{md}"
    );
    assert!(!md.contains("- PVNet (cells marked ‡)"), "{md}");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    let occlusion = &json["tables"][1];
    assert_eq!(occlusion["mixes_protocols"], true);
    let pvnet = occlusion["columns"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["label"] == "PVNet")
        .unwrap();
    assert_eq!(pvnet["like_for_like"], true);
}

#[test]
fn strict_protocol_refuses_a_table_that_is_not_like_for_like() {
    let tmp = tempfile::tempdir().unwrap();
    let stderr = compare_fails(
        &[
            format!("--run=O={}", fixture("lmo-a")),
            "--strict-protocol".to_string(),
        ],
        &tmp.path().join("refused"),
    );
    assert!(
        stderr.contains("the occlusion table is not like for like, and strict protocol refuses it: run O: bop, BOP'19 targets; PoseCNN column: protocol unknown"),
        "{stderr}"
    );
    assert!(!tmp.path().join("refused").exists());
}

#[test]
fn a_bop_run_beside_table_iii_is_marked_and_rescored_under_pvnet_it_is_not() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("megapose");
    posebench()
        .args(["run-eval", "--dataset"])
        .arg(shared.join("lmo"))
        .arg(format!(
            "--backend=poses:{}",
            common::megapose_csv(&shared).display()
        ))
        .arg("--out")
        .arg(&run)
        .assert()
        .success();
    let marked = compare(
        &tmp.path().join("bop"),
        &[
            format!("--run=M={}", run.display()),
            "--resamples=20".to_string(),
        ],
    );
    let md = std::fs::read_to_string(marked.join("occlusion.md")).unwrap();
    assert!(
        md.contains("| PoseCNN ‡ | Pix2Pose ‡ | PVNet ‡ | DPOD ‡ | Paper ‡ | M |"),
        "{md}"
    );
    assert!(md.contains("| 15.8 ‡ |"), "{md}");
    assert!(
        md.contains("- PVNet (cells marked ‡): run M: bop, BOP'19 targets; PVNet column: pvnet, every annotated frame"),
        "{md}"
    );
    assert!(
        md.contains("Mixes protocols: cells marked ‡ (published columns)"),
        "{md}"
    );
    for (file, needle) in [
        ("occlusion.csv", "Caption,\"Mixes protocols"),
        (
            "occlusion.tex",
            "\\caption{Occlusion LINEMOD: ADD(-S) accuracy (\\%). Mixes protocols",
        ),
        (
            "report.json",
            "\"unlike\": \"run M: bop, BOP'19 targets; PVNet column",
        ),
        ("index.html", "Mixes protocols: cells marked"),
    ] {
        let text = std::fs::read_to_string(marked.join(file)).unwrap();
        assert!(text.contains(needle), "{file}: {needle}");
    }

    let rescored = compare(
        &tmp.path().join("pvnet"),
        &[
            format!("--run=M={}", run.display()),
            "--rescore".to_string(),
            "--protocol=pvnet".to_string(),
            "--resamples=20".to_string(),
        ],
    );
    let md = std::fs::read_to_string(rescored.join("occlusion.md")).unwrap();
    assert!(
        md.contains("| PoseCNN ‡ | Pix2Pose ‡ | PVNet | DPOD ‡ | Paper ‡ | M |"),
        "{md}"
    );
    assert!(md.contains("| 15.8 |"), "{md}");
    assert!(!md.contains("- PVNet (cells marked ‡)"), "{md}");
    assert!(md.contains("pvnet, every annotated frame"), "{md}");

    // Another miss rule than PVNet's own is another protocol.
    let other_rule = compare(
        &tmp.path().join("pvnet-left-out"),
        &[
            format!("--run=M={}", run.display()),
            "--rescore".to_string(),
            "--protocol=pvnet".to_string(),
            "--misses=left-out".to_string(),
            "--resamples=20".to_string(),
        ],
    );
    let md = std::fs::read_to_string(other_rule.join("occlusion.md")).unwrap();
    assert!(
        md.contains("- PVNet (cells marked ‡): run M: pvnet with misses left-out, every annotated frame; PVNet column: pvnet, every annotated frame"),
        "{md}"
    );
}

#[test]
fn tables_hold_the_published_columns_the_runs_and_known_paired_tests() {
    let tmp = tempfile::tempdir().unwrap();
    let out = fixed_report(tmp.path());
    let report: Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    let tables = report["tables"].as_array().unwrap();
    let linemod = &tables[0];
    let labels: Vec<&str> = linemod["columns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["label"].as_str().unwrap())
        .collect();
    assert_eq!(
        labels,
        // Every published LINEMOD column differs from the bop runs on BOP'19
        // targets, so each is marked (‡).
        [
            "BB8 ‡",
            "Pix2Pose ‡",
            "PVNet ‡",
            "PoseCNN ‡",
            "DenseFusion ‡",
            "DPOD ‡",
            "Paper ‡",
            "DenseFusion (own table) ‡",
            "PVN3D ‡",
            "A",
            "B"
        ]
    );
    let a = &linemod["columns"][9];
    assert_eq!(a["values"]["1"], 80.0);
    assert_eq!(a["values"]["10"], 80.0);
    assert_eq!(a["mean"], 80.0);
    let ape = &a["intervals_95"]["1"];
    assert!(ape[0].as_f64().unwrap() < 80.0 && ape[1].as_f64().unwrap() > 80.0);
    // A misses ape images 0, 5, 10, 15; B misses image 19:
    // 1 / 4 discordant, p = 2 (1 + 5) / 32.
    let test = &linemod["paired_tests"][0]["per_object"]["1"];
    assert_eq!(
        (test["only_first"].as_u64(), test["only_second"].as_u64()),
        (Some(1), Some(4))
    );
    assert!((test["p_value"].as_f64().unwrap() - 0.375).abs() < 1e-12);
    assert_eq!(linemod["published_checks"].as_array().unwrap().len(), 2);
    // The lmo run goes to the Occlusion table, beside its published columns.
    let occlusion = &tables[1];
    assert_eq!(occlusion["columns"].as_array().unwrap().len(), 6);
    assert_eq!(occlusion["columns"][5]["label"], "O");
    let md = std::fs::read_to_string(out.join("occlusion.md")).unwrap();
    assert!(md.contains("O has no targets of 6 of the table's 8 objects"));
    // Best per row in bold, symmetric objects marked.
    let linemod_md = std::fs::read_to_string(out.join("linemod.md")).unwrap();
    assert!(linemod_md.contains("| eggbox* |"));
    assert!(linemod_md.contains("**100.0**"));
    let tex = std::fs::read_to_string(out.join("linemod.tex")).unwrap();
    assert!(tex.contains("\\toprule") && tex.contains("\\textbf{99.4 \\textdaggerdbl{}}"));
}

#[test]
fn mixed_protocols_are_refused_or_marked() {
    let tmp = tempfile::tempdir().unwrap();
    let run_args = [
        format!("--run=A={}", fixture("lm-a")),
        format!("--run=D={}", fixture("lm-densefusion")),
    ];
    let stderr = compare_fails(&run_args, &tmp.path().join("refused"));
    assert!(
        stderr.contains("differ in protocol (bop vs densefusion)")
            && stderr.contains("--allow-mixed"),
        "{stderr}"
    );
    assert!(!tmp.path().join("refused").exists());
    let mut args = run_args.to_vec();
    args.push("--allow-mixed".to_string());
    let out = compare(tmp.path(), &args);
    let md = std::fs::read_to_string(out.join("linemod.md")).unwrap();
    assert!(md.contains("| D † |") || md.contains(" D † |"), "{md}");
    assert!(md.contains("D (marked †) differs from A in protocol (bop vs densefusion)"));
}

/// A copy of fixture `name` whose `summary.json` says its dataset names
/// its objects (as a synthetic dataset's does).
fn with_object_names(tmp: &Path, name: &str, names: Value) -> PathBuf {
    let dir = tmp.join(format!("{name}-named"));
    std::fs::create_dir_all(&dir).unwrap();
    for file in ["targets.csv", "summary.json"] {
        std::fs::copy(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join(fixture(name))
                .join(file),
            dir.join(file),
        )
        .unwrap();
    }
    let path = dir.join("summary.json");
    let mut summary: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    summary["dataset"]["object_names"] = names;
    std::fs::write(&path, serde_json::to_vec(&summary).unwrap()).unwrap();
    dir
}

#[test]
fn a_dataset_of_other_objects_labels_the_rows_and_marks_the_published_columns() {
    let tmp = tempfile::tempdir().unwrap();
    let named = with_object_names(
        tmp.path(),
        "lm-a",
        serde_json::json!({"1": "lblock", "2": "benchvise"}),
    );
    let out = compare(tmp.path(), &[format!("--run=S={}", named.display())]);
    let md = std::fs::read_to_string(out.join("linemod.md")).unwrap();
    // The dataset's own name labels its row; an id it names as LINEMOD does keeps it.
    assert!(md.contains("| lblock |") && !md.contains("| ape |"), "{md}");
    assert!(md.contains("| benchvise |"), "{md}");
    assert!(
        md.contains("the rows are the objects of S's dataset (1 lblock), not LINEMOD's"),
        "{md}"
    );
    // Every published column is of LINEMOD's objects: unlike, marked.
    assert!(md.contains("PVN3D ‡"), "{md}");
    assert!(
        md.contains("its dataset's objects are not LINEMOD's (1 lblock)"),
        "{md}"
    );
    // Beside a run on LINEMOD's objects: not like for like.
    let stderr = compare_fails(
        &[
            format!("--run=A={}", fixture("lm-a")),
            format!("--run=S={}", named.display()),
        ],
        &tmp.path().join("refused"),
    );
    assert!(
        stderr.contains("differ in objects (LINEMOD's vs 1 lblock)"),
        "{stderr}"
    );
}

#[test]
fn other_metrics_have_no_published_columns() {
    let tmp = tempfile::tempdir().unwrap();
    let out = compare(
        tmp.path(),
        &[
            format!("--run=A={}", fixture("lm-a")),
            "--metric=proj".to_string(),
        ],
    );
    let md = std::fs::read_to_string(out.join("linemod.md")).unwrap();
    assert!(md.starts_with("# LINEMOD: 2D projection accuracy (%)"));
    assert!(md.contains("| Object | A |"));
    // Projection hits on odd images only: ape 8 of 20.
    assert!(md.contains("| ape | **40.0** |"), "{md}");
    assert!(!md.contains("symmetric (ADD-S)"));
}

#[test]
fn average_recalls_are_compared_per_object_without_paired_tests() {
    let tmp = tempfile::tempdir().unwrap();
    let out = compare(
        tmp.path(),
        &[
            format!("--run=A={}", fixture("lm-a")),
            format!("--run=B={}", fixture("lm-b")),
            "--metric=ar_mssd".to_string(),
        ],
    );
    let md = std::fs::read_to_string(out.join("linemod.md")).unwrap();
    assert!(
        md.starts_with("# LINEMOD: MSSD average recall score (%)"),
        "{md}"
    );
    // A: 16 of 20 ape targets at 0.8, 4 at 0.1: (16 * 0.8 + 4 * 0.1) / 20 = 66 %.
    assert!(md.contains("| ape | 66.0 | **76.5** |"), "{md}");
    assert!(md.contains("paired tests need right-or-wrong outcomes"));
    assert!(!md.contains("McNemar"));
}

#[test]
fn bad_input_names_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    for (args, message) in [
        (
            vec!["--run=X=no/such/dir".to_string()],
            "no/such/dir/summary.json",
        ),
        (vec!["--run=X".to_string()], "is not NAME=DIR"),
        (
            vec![format!("--run=X={}/lm-a/targets.csv", FIXTURES)],
            "is a results file: a dataset is needed to score it (pass --dataset DIR)",
        ),
        (
            vec![
                format!("--run=A={}", fixture("lm-a")),
                format!("--run=A={}", fixture("lm-b")),
            ],
            "given twice",
        ),
        (
            vec![
                format!("--run=A={}", fixture("lm-a")),
                "--metric=vsd".to_string(),
            ],
            "metric 'vsd' is unknown: the metrics are ad, add, adi",
        ),
    ] {
        let stderr = compare_fails(&args, &tmp.path().join("r"));
        assert!(stderr.contains(message), "{args:?}: {stderr}");
    }
}

#[test]
fn the_html_page_renders_in_headless_chromium_with_its_tables_and_plots() {
    let tmp = tempfile::tempdir().unwrap();
    let out = fixed_report(tmp.path());
    let Some(dom) = common::chromium_dom(&out.join("index.html"), &tmp.path().join("profile"))
    else {
        return;
    };
    // The rendered DOM (after parsing) has both tables, their rows and the plots.
    assert!(dom.contains("<h2>LINEMOD: ADD(-S) accuracy (%)</h2>"));
    assert!(dom.contains("<h2>Occlusion LINEMOD: ADD(-S) accuracy (%)</h2>"));
    assert!(dom.matches("<table>").count() >= 5, "tables");
    assert!(dom.contains("<td>holepuncher</td>"));
    assert!(dom.contains("<b>99.4 ‡</b>"));
    // Two bar charts and one threshold plot per object with a run.
    let svgs = dom.matches("<svg").count();
    assert!(svgs >= 2 + 2 + 2, "{svgs} plots");
    assert!(dom.contains("threshold (x diameter)"));
}

#[test]
fn areas_under_the_accuracy_curves_are_compared_and_older_runs_lack_them() {
    use posebench::compare::{RunDirectory, parse_run};
    use posebench::dataset::open_dataset;
    use posebench::estimates::read_bop_results;
    use posebench::evaluation::evaluate;
    use posebench::protocol::Protocol;
    use posebench::report::{RunContext, RunReport, SummaryJson, TargetsCsv};

    let Some(shared) = common::shared_dir() else {
        return;
    };
    let csv = common::megapose_csv(&shared);
    let dataset = open_dataset(&shared.join("lmo"), None).unwrap();
    let settings = Protocol::BOP.settings(&dataset, 0);
    let estimates = read_bop_results(&csv).unwrap();
    let ev = evaluate(
        &dataset,
        &estimates,
        &csv,
        &settings,
        &posebench::progress::Silent,
    )
    .unwrap();

    // A results file scored in memory is the run directory it would write.
    let context = RunContext {
        evaluation: &ev,
        dataset: &dataset,
        backend: format!("poses:{}", csv.display()),
        poses_file: Some(posebench::run_dir::PosesFile::ResultsFile(csv.clone())),
        shard: None,
        pipeline: None,
        warnings: &[],
    };
    let parsed = parse_run(
        "M",
        &csv,
        &SummaryJson.render(&context).unwrap(),
        &TargetsCsv.render(&context).unwrap(),
    )
    .unwrap();
    let in_memory = RunDirectory::from_evaluation("M", &csv, &ev, &dataset).unwrap();
    assert_eq!(format!("{parsed:?}"), format!("{in_memory:?}"));

    let tmp = tempfile::tempdir().unwrap();
    let out = compare(
        tmp.path(),
        &[
            format!("--run=M={}", csv.display()),
            format!("--dataset={}", shared.join("lmo").display()),
            "--metric=auc_adi".to_string(),
            "--resamples=50".to_string(),
        ],
    );
    let md = std::fs::read_to_string(out.join("occlusion.md")).unwrap();
    assert!(
        md.starts_with("# Occlusion LINEMOD: ADD-S AUC score (%)"),
        "{md}"
    );
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let table = &report["tables"][1];
    assert_eq!(table["metric"], "auc_adi");
    let column = &table["columns"][0];
    assert_eq!(column["label"], "M");
    let auc = &ev.scores["auc_adi"];
    for (id, value) in column["values"].as_object().unwrap() {
        let id: u32 = id.parse().unwrap();
        assert_eq!(
            value.as_f64().unwrap(),
            100.0 * auc.per_object[&id],
            "object {id}"
        );
    }
    assert_eq!(column["values"].as_object().unwrap().len(), 8);
    assert_eq!(
        column["frame_weighted"].as_f64().unwrap(),
        100.0 * auc.overall
    );
    let interval = &column["intervals_95"]["1"];
    let ape = 100.0 * auc.per_object[&1];
    let (low, high) = (interval[0].as_f64().unwrap(), interval[1].as_f64().unwrap());
    assert!(
        low <= ape && ape <= high && low < high,
        "{low} {ape} {high}"
    );

    // A run directory of an older posebench has no AUC column.
    let e = compare_fails(
        &[
            format!("--run=A={}", fixture("lm-a")),
            "--metric=auc_ad".to_string(),
        ],
        &tmp.path().join("old"),
    );
    assert!(
        e.contains("lm-a/targets.csv") && e.contains("has no column auc_ad"),
        "{e}"
    );
}

#[test]
fn a_comparison_without_runs_or_of_a_folder_without_a_run_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let e = compare_fails(&[], &tmp.path().join("none"));
    assert!(
        e.contains("no runs to compare") && e.contains("--run NAME=DIR"),
        "{e}"
    );
    assert!(!tmp.path().join("none").exists());
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let e = compare_fails(
        &[format!("--run=X={}", empty.display())],
        &tmp.path().join("r"),
    );
    assert!(
        e.contains("empty/summary.json: missing")
            && e.contains("is not a run directory (run-eval --out makes one)"),
        "{e}"
    );
    assert_eq!(e.lines().count(), 1, "{e}");
}

#[test]
fn the_plots_keep_a_colour_per_method_mark_mean_only_columns_and_name_coinciding_lines() {
    let tmp = tempfile::tempdir().unwrap();
    let out = compare(
        tmp.path(),
        &[
            format!("--run=First={}", fixture("lm-a")),
            format!("--run=Again={}", fixture("lm-a")),
            format!("--run=O={}", fixture("lmo-a")),
            "--resamples=20".to_string(),
        ],
    );
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    let colour_of = |section: &str, label: &str| -> String {
        let start = html.find(&format!("<section id=\"{section}\">")).unwrap();
        let part = &html[start..];
        let at = part
            .find(&format!("</i>{label}"))
            .unwrap_or_else(|| panic!("{label} in {section}"));
        let before = &part[..at];
        let colour = before.rfind("background:").unwrap() + "background:".len();
        before[colour..colour + 7].to_string()
    };
    // PVNet is the 3rd column of table I and the 3rd of table III, PoseCNN
    // the 4th and the 1st: each keeps its colour.
    for method in ["PVNet ‡", "PoseCNN ‡", "Pix2Pose ‡", "Paper ‡"] {
        assert_eq!(
            colour_of("linemod", method),
            colour_of("occlusion", method),
            "{method}"
        );
    }
    assert_ne!(colour_of("linemod", "First"), colour_of("linemod", "Again"));
    // Table III gives DPOD a mean only: the legend says so, and its bar is
    // in the group of the means.
    assert!(html.contains("DPOD ‡ (mean only)"), "DPOD");
    assert!(html.contains(">\nmean\n</text>"), "the means' group");
    // Two runs with the same curves: each plot says their lines coincide.
    assert!(
        html.contains("the lines of First and Again coincide"),
        "coinciding lines"
    );
}

#[test]
fn ablation_variants_make_their_own_tables_with_intervals_and_paired_tests() {
    let tmp = tempfile::tempdir().unwrap();
    let args: Vec<String> = [
        format!("--ablation=w/o refine={}", fixture("lm-a")),
        format!("--ablation=with both={}", fixture("lm-b")),
        "--resamples=200".to_string(),
        "--seed=1".to_string(),
    ]
    .to_vec();
    let out = compare(tmp.path(), &args);
    for file in [
        "ablation_linemod.md",
        "ablation_linemod.csv",
        "ablation_linemod.tex",
    ] {
        assert!(out.join(file).is_file(), "{file}");
    }
    // Both variants are LINEMOD runs: no Occlusion ablation.
    assert!(!out.join("ablation_occlusion.md").exists());
    let report: Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    let ablation: Vec<&Value> = report["tables"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["kind"] == "ablation")
        .collect();
    assert_eq!(ablation.len(), 1);
    let table = ablation[0];
    assert_eq!(table["file"], "ablation_linemod");
    let labels: Vec<&str> = table["columns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["label"].as_str().unwrap())
        .collect();
    // No published columns, the variants in the given order.
    assert_eq!(labels, ["w/o refine", "with both"]);
    // Only the variants' objects have rows.
    let rows = table["rows"].as_array().unwrap();
    let a = &table["columns"][0];
    assert_eq!(rows.len(), a["values"].as_object().unwrap().len());
    assert!(a["intervals_95"]["1"].is_array());
    // The same known test as the comparison table's (A misses ape images
    // 0, 5, 10, 15; B misses image 19).
    let test = &table["paired_tests"][0]["per_object"]["1"];
    assert_eq!(
        (test["only_first"].as_u64(), test["only_second"].as_u64()),
        (Some(1), Some(4))
    );
    let md = std::fs::read_to_string(out.join("ablation_linemod.md")).unwrap();
    assert!(md.starts_with("# Ablation, LINEMOD: ADD(-S) accuracy (%) of each variant"));
    assert!(md.contains("| Object | w/o refine | with both |"));
    assert!(md.contains("## 95 % bootstrap intervals") && md.contains("w/o refine vs with both"));
    assert!(!md.contains("has no targets of"), "{md}");
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(html.contains("<section id=\"ablation_linemod\">"));
    assert!(html.contains("Ablation, LINEMOD"));
    // The comparison tables are still there, with their published columns.
    assert!(out.join("linemod.md").is_file());
}

#[test]
fn names_that_a_spreadsheet_would_evaluate_are_written_as_text() {
    let tmp = tempfile::tempdir().unwrap();
    let formula = "=HYPERLINK(\"http://example.invalid\",\"x\")";
    let named = with_object_names(tmp.path(), "lm-a", serde_json::json!({"1": formula}));
    let out = compare(
        tmp.path(),
        &[
            format!("--run=@SUM(A1:A9)={}", named.display()),
            "--resamples=10".to_string(),
        ],
    );
    let csv = std::fs::read_to_string(out.join("linemod.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.ends_with(",'@SUM(A1:A9)"), "{header}");
    let row = csv.lines().find(|l| l.contains("HYPERLINK")).unwrap();
    assert!(
        row.starts_with("\"'=HYPERLINK(\"\"http://example.invalid\"\",\"\"x\"\")\","),
        "{row}"
    );
    // The numbers of the row stay numbers.
    let last = row.rsplit(',').next().unwrap();
    assert!(last.parse::<f64>().is_ok(), "{row}");
}

#[test]
fn a_report_replaces_its_files_and_keeps_the_folders_others() {
    let tmp = tempfile::tempdir().unwrap();
    let out = fixed_report(tmp.path());
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    std::fs::write(out.join("linemod.md"), "stale").unwrap();
    let again = fixed_report(tmp.path());
    assert_eq!(again, out);
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
    assert!(
        std::fs::read_to_string(out.join("linemod.md"))
            .unwrap()
            .starts_with("#")
    );
    let beside: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        beside,
        vec![std::ffi::OsString::from("report")],
        "no staging folder is left"
    );
}

#[test]
fn a_rescore_keeps_the_runs_scenes_and_seed() {
    // The oracle on the lm-style scene only, seed 5: re-scored under
    // densefusion (vertices drawn with the seed), the poses are scored on
    // that scene with that seed, exactly as run-eval scores them.
    let (_data, synth) = common::generate_synth(&["--images", "4"]);
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("oracle");
    let run_eval = |out: &Path, backend: &str, protocol: &str| {
        posebench()
            .args(["run-eval", "--dataset"])
            .arg(&synth)
            .args(["--backend", backend, "--scenes", "1", "--seed", "5"])
            .args([
                "--dataset-kind",
                "lm",
                "--protocol",
                protocol,
                "--omit-times",
                "--out",
            ])
            .arg(out)
            .assert()
            .success();
    };
    run_eval(&run, "oracle:sigma_deg=3,seed=2", "bop");
    let direct = tmp.path().join("direct");
    let poses = format!("poses:{}", run.join("poses.csv").display());
    run_eval(&direct, &poses, "densefusion");
    let out = compare(
        tmp.path(),
        &[
            format!("--run=oracle={}", run.display()),
            "--rescore".to_string(),
            "--protocol=densefusion".to_string(),
            "--resamples=10".to_string(),
        ],
    );
    let report: Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    let summary: Value =
        serde_json::from_slice(&std::fs::read(direct.join("summary.json")).unwrap()).unwrap();
    let table = report["tables"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["benchmark"] == "linemod")
        .unwrap();
    let column = table["columns"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["label"] == "oracle")
        .unwrap();
    for (obj, accuracy) in summary["ad"]["per_object"].as_object().unwrap() {
        let percent = 100.0 * accuracy.as_f64().unwrap();
        assert_eq!(
            column["values"][obj].as_f64(),
            Some(percent),
            "object {obj}"
        );
        assert_eq!(
            column["targets"][obj], summary["per_object_targets"][obj],
            "object {obj}"
        );
    }
}

#[test]
fn a_run_of_a_newer_format_is_refused_naming_both_versions() {
    let tmp = tempfile::tempdir().unwrap();
    let newer = with_object_names(tmp.path(), "lm-a", serde_json::json!({}));
    let path = newer.join("summary.json");
    let mut summary: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    summary["format_version"] = 99.into();
    std::fs::write(&path, serde_json::to_vec(&summary).unwrap()).unwrap();
    let e = compare_fails(
        &[format!("--run=N={}", newer.display())],
        &tmp.path().join("r"),
    );
    assert!(
        e.contains("summary.json: a run directory of format 99")
            && e.contains("reads formats 1 to 2"),
        "{e}"
    );
    assert!(!tmp.path().join("r").exists());
}

#[test]
fn a_ycb_video_run_gets_both_auc_tables_with_the_papers_columns_in_every_format() {
    let tmp = tempfile::tempdir().unwrap();
    let dataset = tmp.path().join("ycbv");
    common::synth(&dataset, "ycbv", 3, 6);
    let poses = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/styles/ycbv/synth_ycbv-test.csv");
    let run = tmp.path().join("run");
    common::run_eval_poses(&dataset, &poses, &run, &["--protocol", "posecnn"]);
    let out = compare(tmp.path(), &[format!("--run=Y={}", run.display())]);
    let summary = common::json(&run.join("summary.json"));

    for (stem, metric, title, bowl, all) in [
        (
            "ycbv_auc_adi",
            "auc_adi",
            "ADD-S AUC",
            "| 024_bowl | 78.3 ‡ | 81.0 ‡ | 81.0 ‡ |",
            "93.0 ‡",
        ),
        (
            "ycbv_auc_ad",
            "auc_ad",
            "ADD(-S) AUC",
            "| 024_bowl* | 81.0 ‡ | 89.5 ‡ |",
            "85.4 ‡",
        ),
    ] {
        let md = std::fs::read_to_string(out.join(format!("{stem}.md"))).unwrap();
        assert!(
            md.starts_with(&format!("# YCB-Video: {title} score (%)")),
            "{md}"
        );
        // Per object with its source's value; the run's cells are its
        // summary's AUCs.
        assert!(md.contains(bowl), "{md}");
        let can = summary[metric]["per_object"]["1"].as_f64().unwrap() * 100.0;
        assert!(md.contains(&format!("| {can:.1} |")), "{can} {md}");
        // The papers' ALL rows sit in the frame-weighted row; FFB6D+ICP
        // gives nothing else.
        let weighted = md
            .lines()
            .find(|l| l.starts_with("| Mean over frames"))
            .unwrap();
        assert!(
            weighted.starts_with(&format!("| Mean over frames (weighted) | {all} |")),
            "{weighted}"
        );
        assert!(md.contains("the ALL row of the YCB-Video papers"), "{md}");
        // Unlike: the run's synthetic objects and targets are not the papers'.
        assert!(
            md.contains("its dataset's objects are not YCB-Video's"),
            "{md}"
        );
        assert!(
            md.contains("PVN3D ‡: PVN3D paper table 1 (CVPR 2020; arXiv 1911.04231); posecnn, YCB-Video's 2,949 test keyframes"),
            "{md}"
        );
        let csv = std::fs::read_to_string(out.join(format!("{stem}.csv"))).unwrap();
        let rows = csv
            .lines()
            .skip(1)
            .take_while(|l| !l.starts_with("Mean over objects"));
        assert_eq!(rows.count(), 21, "{csv}");
        assert!(
            csv.lines()
                .any(|l| l.starts_with("024_bowl") && l.contains(",81.0,")),
            "{csv}"
        );
        let tex = std::fs::read_to_string(out.join(format!("{stem}.tex"))).unwrap();
        assert!(tex.contains("024\\_bowl"), "{tex}");
    }
    // The ADD-S table carries the checks of the ADD-S columns.
    let adi = std::fs::read_to_string(out.join("ycbv_auc_adi.md")).unwrap();
    assert!(
        adi.contains("- DenseFusion (iterative), all targets: 93.1 in DenseFusion paper"),
        "{adi}"
    );
    let report = common::json(&out.join("report.json"));
    let tables = report["tables"].as_array().unwrap();
    let ycb: Vec<&Value> = tables.iter().filter(|t| t["benchmark"] == "ycbv").collect();
    assert_eq!(ycb.len(), 2);
    assert_eq!(
        (ycb[0]["file"].as_str(), ycb[0]["metric"].as_str()),
        (Some("ycbv_auc_adi"), Some("auc_adi"))
    );
    assert_eq!(ycb[0]["published_checks"].as_array().unwrap().len(), 47);
    let ffb6d_icp = ycb[0]["columns"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["label"] == "FFB6D+ICP ‡")
        .unwrap();
    assert_eq!(ffb6d_icp["all_targets"], 97.0);
    assert_eq!(ffb6d_icp["values"], serde_json::json!({}));
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(
        html.contains("YCB-Video: ADD-S AUC score (%)")
            && html.contains("YCB-Video: ADD(-S) AUC score (%)")
    );
    // The two tables share their runs' visibility bins: one file.
    assert!(out.join("ycbv_visibility.csv").is_file());
    assert!(!out.join("ycbv_auc_adi_visibility.csv").exists());
}
