//! Bounded memory: scoring a results file of 100,000 estimates on the
//! synthetic dataset stays under 300 MB of peak resident memory. Scoring
//! reads the file one row at a time and keeps, per target, only the
//! estimates it scores.

use crate::common;

use std::fmt::Write as _;
use std::process::{Command, Stdio};

/// Peak resident memory allowed (bytes).
const LIMIT: u64 = 300 * 1024 * 1024;

/// Estimates in the file.
const ESTIMATES: usize = 100_000;

/// Runs `command` to its end and returns its peak resident set size (bytes),
/// as the kernel counts it for that one child (`wait4`).
// The child is waited for by `wait4`, which clippy cannot see.
#[allow(clippy::zombie_processes)]
fn peak_rss_of(command: &mut Command) -> u64 {
    let child = command.stdout(Stdio::null()).spawn().unwrap();
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: `rusage` is plain data that `wait4` fills in; the child is ours
    // and not waited for elsewhere.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let waited = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    assert_eq!(waited, pid, "wait4 failed");
    assert!(
        libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0,
        "{command:?} failed (status {status})"
    );
    // Linux reports ru_maxrss in kilobytes.
    usage.ru_maxrss as u64 * 1024
}

#[test]
fn scoring_100k_estimates_stays_under_300_mb() {
    let (tmp, dataset) = common::generate_synth(&[]);
    // The ground truth of every target, perturbed: a translation offset that
    // grows along the file, with distinct scores, 100,000 rows over the
    // targets (a few thousand per target object).
    let out = tmp.path().join("run");
    let gt_run = tmp.path().join("gt");
    let status = Command::new(env!("CARGO_BIN_EXE_posebench"))
        .args([
            "run-eval",
            "--backend",
            "oracle",
            "--omit-times",
            "--dataset",
        ])
        .arg(&dataset)
        .arg("--out")
        .arg(&gt_run)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    let poses = std::fs::read_to_string(gt_run.join("poses.csv")).unwrap();
    let rows: Vec<Vec<&str>> = poses
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let mut csv = String::from("scene_id,im_id,obj_id,score,R,t,time\n");
    for i in 0..ESTIMATES {
        let row = &rows[i % rows.len()];
        let t: Vec<f64> = row[5].split(' ').map(|v| v.parse().unwrap()).collect();
        let offset = (i / rows.len()) as f64 * 0.01;
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{} {} {},-1",
            row[0],
            row[1],
            row[2],
            1.0 - i as f64 / ESTIMATES as f64,
            row[4],
            t[0] + offset,
            t[1],
            t[2]
        );
    }
    let results = tmp.path().join("est100k.csv");
    std::fs::write(&results, csv).unwrap();

    let peak = peak_rss_of(
        Command::new(env!("CARGO_BIN_EXE_posebench"))
            .args(["run-eval", "--dataset"])
            .arg(&dataset)
            .arg("--backend")
            .arg(format!("poses:{}", results.display()))
            .arg("--out")
            .arg(&out),
    );
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(
        summary.contains(&format!("\"estimates\": {ESTIMATES}")),
        "{summary}"
    );
    eprintln!(
        "peak RSS scoring {ESTIMATES} estimates: {} MB",
        peak / (1024 * 1024)
    );
    assert!(peak < LIMIT, "peak RSS {} MB", peak / (1024 * 1024));
}
