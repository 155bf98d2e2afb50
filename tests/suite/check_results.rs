//! `posebench check-results` on a matrix of bad files, each made from
//! MegaPose's LM-O file with one fault, and run-eval's warning about them.

use crate::common;

use std::path::Path;

const HEADER: &str = "scene_id,im_id,obj_id,score,R,t,time";

/// MegaPose's rows (without the header).
fn megapose_rows(shared: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(common::megapose_csv(shared)).unwrap();
    text.lines().skip(1).map(str::to_string).collect()
}

/// `check-results FILE --dataset lmo EXTRA...`: exit code and stdout.
fn check(shared: &Path, file: &Path, extra: &[&str]) -> (i32, String, String) {
    let output = assert_cmd::Command::cargo_bin("posebench")
        .unwrap()
        .arg("check-results")
        .arg(file)
        .arg("--dataset")
        .arg(shared.join("lmo"))
        .args(extra)
        .output()
        .unwrap();
    (
        output.status.code().unwrap(),
        String::from_utf8_lossy(&output.stdout).into_owned(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

/// Replaces field `i` of a row.
fn with_field(row: &str, i: usize, value: &str) -> String {
    let mut fields: Vec<&str> = row.split(',').collect();
    fields[i] = value;
    fields.join(",")
}

#[test]
fn good_files_pass_with_a_summary() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    for task in ["localization", "detection"] {
        let (code, stdout, _) = check(&shared, &common::megapose_csv(&shared), &["--task", task]);
        assert_eq!(code, 0, "{stdout}");
        assert!(
            stdout.contains("good: 1645 estimates, 200 images, objects 1 5 6 8 9 10 11 12"),
            "{stdout}"
        );
        assert_eq!(stdout.lines().count(), 1);
    }
    let (code, stdout, _) = check(&shared, &common::ground_truth_csv(&shared), &[]);
    assert_eq!(
        code, 0,
        "the dataset's own rotations are not reported: {stdout}"
    );
}

/// A bad file: its case, file name, rows after the header, header, the
/// line of the problem, what stdout says, the kind counted, the task (or
/// `targets`: localization against a one-image targets file).
type Case<'a> = (
    &'a str,
    &'a str,
    Vec<String>,
    &'a str,
    Option<u64>,
    &'a str,
    &'a str,
    &'a str,
);

#[test]
fn each_bad_file_exits_2_naming_the_line_and_the_kind() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let rows = megapose_rows(&shared);
    let dir = tempfile::tempdir().unwrap();
    let r0 = &rows[0];
    let scaled_r = "0.7 -0.68 -0.22 -0.32 -0.02 -0.95 0.64 0.73 -0.23";
    let off_by_1e_2 = "1.006 0 0 0 1 0 0 0 1";
    let other_time = with_field(&rows[1], 6, "12.5");
    let cases: Vec<Case> = vec![
        (
            "name",
            "megapose.csv",
            rows[..3].to_vec(),
            HEADER,
            None,
            "does not read as METHOD_DATASET-SPLIT",
            "file name",
            "localization",
        ),
        (
            "dataset in name",
            "m_tless-test.csv",
            rows[..3].to_vec(),
            HEADER,
            None,
            "names dataset 'tless'",
            "file name",
            "localization",
        ),
        (
            "header",
            "m_lmo-test.csv",
            rows[..3].to_vec(),
            "scene,im,obj,score,R,t,time",
            Some(1),
            "the header is",
            "header",
            "localization",
        ),
        (
            "fields",
            "m_lmo-test.csv",
            vec![r0.clone(), "2,96,6,0.5,1 0 0 0 1 0 0 0 1,1 2 900".into()],
            HEADER,
            Some(3),
            "6 fields, expected 7",
            "not seven fields",
            "localization",
        ),
        (
            "number",
            "m_lmo-test.csv",
            vec![r0.clone(), with_field(&rows[1], 3, "high")],
            HEADER,
            Some(3),
            "score 'high' is not a number",
            "not a number",
            "localization",
        ),
        (
            "nine values",
            "m_lmo-test.csv",
            vec![with_field(r0, 4, "1 0 0 0 1 0 0 0")],
            HEADER,
            Some(2),
            "R has 8 values, expected 9",
            "not a number",
            "localization",
        ),
        (
            "nan",
            "m_lmo-test.csv",
            vec![with_field(r0, 5, "NaN 1 900")],
            HEADER,
            Some(2),
            "NaN",
            "not a pose",
            "localization",
        ),
        (
            "far from a rotation",
            "m_lmo-test.csv",
            vec![
                with_field(r0, 4, scaled_r),
                with_field(&rows[1], 4, "2 0 0 0 2 0 0 0 2"),
            ],
            HEADER,
            Some(3),
            "not orthonormal",
            "not a pose",
            "localization",
        ),
        (
            "off orthonormal",
            "m_lmo-test.csv",
            vec![with_field(r0, 4, off_by_1e_2)],
            HEADER,
            Some(2),
            "off orthonormal by max |R R^T - I| = 1.20e-2",
            "rotation not orthonormal",
            "localization",
        ),
        (
            "metres",
            "m_lmo-test.csv",
            vec![with_field(r0, 5, "0.34 0.09 1.29")],
            HEADER,
            Some(2),
            "looks like metres",
            "translation in metres?",
            "localization",
        ),
        (
            "timing",
            "m_lmo-test.csv",
            vec![r0.clone(), other_time],
            HEADER,
            Some(3),
            "time 12.5 differs from 37.42189549255371 on line 2",
            "times differ in an image",
            "localization",
        ),
        (
            "object",
            "m_lmo-test.csv",
            vec![with_field(r0, 2, "2")],
            HEADER,
            Some(2),
            "object 2 is not in the dataset",
            "object not in the dataset",
            "localization",
        ),
        (
            "image",
            "m_lmo-test.csv",
            vec![with_field(r0, 1, "99999")],
            HEADER,
            Some(2),
            "scene 2 image 99999 is not in the dataset",
            "image not in the dataset",
            "localization",
        ),
        (
            "not a target",
            "m_lmo-test.csv",
            vec![r0.clone(), with_field(r0, 1, "3")],
            HEADER,
            Some(3),
            "scene 2 image 3 is not in file targets.json",
            "image not a target",
            "targets",
        ),
        (
            "repeated",
            "m_lmo-test.csv",
            vec![r0.clone(), rows[1].clone(), r0.clone()],
            HEADER,
            Some(4),
            "repeats line 2",
            "repeated row",
            "detection",
        ),
        (
            "empty",
            "m_lmo-test.csv",
            vec![],
            HEADER,
            None,
            "no estimates",
            "no estimates",
            "localization",
        ),
    ];
    for (case, name, body, header, line, says, kind, task) in cases {
        let file = dir.path().join(name);
        let mut text = format!("{header}\n");
        for row in &body {
            text.push_str(row);
            text.push('\n');
        }
        std::fs::write(&file, text).unwrap();
        let targets = dir.path().join("targets.json");
        std::fs::write(
            &targets,
            r#"[{"scene_id": 2, "im_id": 96, "obj_id": 6, "inst_count": 1}]"#,
        )
        .unwrap();
        let targets_flag = format!("--targets={}", targets.display());
        let extra = match task {
            "targets" => vec![targets_flag.as_str()],
            _ => vec!["--task", task],
        };
        let (code, stdout, stderr) = check(&shared, &file, &extra);
        assert_eq!(code, 2, "{case}: {stdout}{stderr}");
        let problem = stdout
            .lines()
            .find(|l| l.contains(says))
            .unwrap_or_else(|| panic!("{case}: no line says {says:?}: {stdout}"));
        match line {
            Some(line) => assert!(
                problem.contains(&format!(": line {line}: ")),
                "{case}: {problem}"
            ),
            None => assert!(!problem.contains(": line "), "{case}: {problem}"),
        }
        let counts = stdout.lines().last().unwrap();
        assert!(counts.contains(&format!("1 {kind}")), "{case}: {counts}");
        assert!(stderr.contains("has 1 problem ("), "{case}: {stderr}");
    }
}

#[test]
fn many_problems_print_twenty_lines_and_count_the_rest() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let rows = megapose_rows(&shared);
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("m_lmo-test.csv");
    // 30 rows in metres; an image over 100 estimates.
    let mut text = format!("{HEADER}\n");
    let metres: Vec<String> = rows[..30]
        .iter()
        .map(|r| with_field(r, 5, "0.3 0.1 1.2"))
        .collect();
    for row in &metres {
        text.push_str(row);
        text.push('\n');
    }
    for k in 0..101 {
        text.push_str(&with_field(
            &with_field(&rows[0], 1, "3"),
            3,
            &format!("0.{k:03}"),
        ));
        text.push('\n');
    }
    std::fs::write(&file, &text).unwrap();
    let (code, stdout, _) = check(&shared, &file, &["--task", "detection"]);
    assert_eq!(code, 2);
    let lines: Vec<&str> = stdout.lines().collect();
    let problems = metres.len() + 1;
    assert!(problems > 20, "{problems}");
    assert_eq!(lines.len(), 22, "{stdout}");
    assert_eq!(
        lines[20],
        format!("... and {} more problems", problems - 20)
    );
    assert!(
        lines[21].starts_with(&format!(
            "{problems} problems ({} translation in metres?, 1 over the per-image limit)",
            metres.len()
        )),
        "{}",
        lines[21]
    );
    // The localization task has no per-image limit.
    let (_, stdout, _) = check(&shared, &file, &[]);
    assert!(!stdout.contains("per-image limit"), "{stdout}");
}

#[test]
fn run_eval_warns_of_the_problems_that_do_not_stop_it() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let rows = megapose_rows(&shared);
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("m_lmo-test.csv");
    let mut text = format!("{HEADER}\n");
    for row in &rows {
        text.push_str(row);
        text.push('\n');
    }
    text.push_str(&with_field(&rows[0], 5, "0.34 0.09 1.29"));
    text.push('\n');
    std::fs::write(&file, &text).unwrap();
    for task in ["localization", "detection"] {
        let out = dir.path().join(task);
        let output = assert_cmd::Command::cargo_bin("posebench")
            .unwrap()
            .args(["run-eval", "--task", task, "--dataset"])
            .arg(shared.join("lmo"))
            .arg(format!("--backend=poses:{}", file.display()))
            .arg("--out")
            .arg(&out)
            .assert()
            .success();
        let stderr = String::from_utf8_lossy(&output.get_output().stderr).into_owned();
        assert!(
            stderr.contains("has 1 problem that does not stop scoring (1 translation in metres?); the first, line 1647: t is 1.337 mm from the camera"),
            "{task}: {stderr}"
        );
        let summary = common::json(&out.join("summary.json"));
        let warnings = summary["warnings"].to_string();
        assert!(warnings.contains("line 1647: t is 1.337 mm"), "{warnings}");
    }
}
