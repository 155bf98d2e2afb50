//! Resumable and sharded runs: a run killed (SIGKILL) in the middle and
//! resumed, and a run split into shards and merged, give the files of the
//! run made at once, byte for byte (but `timings.json`, which measures the
//! run, and the journal itself).

use crate::common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use posebench::job::journal::{JOURNAL_FILE, read_journal};

/// Files of a run that are its results (all but the journal and the timings).
fn result_files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap())
        .map(|e| e.file_name().into_string().unwrap())
        .filter(|name| name != JOURNAL_FILE && name != "timings.json")
        .map(|name| {
            let bytes = std::fs::read(dir.join(&name)).unwrap();
            (name, bytes)
        })
        .collect()
}

fn assert_same_files(expected: &Path, actual: &Path) {
    let (a, b) = (result_files(expected), result_files(actual));
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        b.keys().collect::<Vec<_>>(),
        "{} and {} hold different files",
        expected.display(),
        actual.display()
    );
    assert!(a.contains_key("summary.json") && a.contains_key("errors.csv"));
    for (name, bytes) in &a {
        assert!(
            bytes == &b[name],
            "{name} differs between {} and {}",
            expected.display(),
            actual.display()
        );
    }
}

fn posebench() -> Command {
    Command::new(env!("CARGO_BIN_EXE_posebench"))
}

fn run(command: &mut Command) -> Output {
    let output = command.output().unwrap();
    assert!(
        output.status.success(),
        "{command:?} failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

/// `run-eval` of the method with the noisy oracle on `dataset` into `out`.
fn oracle_run(dataset: &Path, out: &Path) -> Command {
    let mut command = posebench();
    command
        .args([
            "run-eval",
            "--backend",
            "oracle:sigma_deg=5,outliers=0.2,seed=3",
        ])
        .args(["--refine", "icp", "--omit-times", "--dataset"])
        .arg(dataset)
        .arg("--out")
        .arg(out);
    command
}

#[test]
fn a_killed_run_resumes_to_the_files_of_an_uninterrupted_one() {
    let (tmp, dataset) = common::generate_synth(&[]);
    let whole = tmp.path().join("whole");
    run(oracle_run(&dataset, &whole).args(["--threads", "2"]));

    let killed = tmp.path().join("killed");
    let mut child = oracle_run(&dataset, &killed)
        .args(["--threads", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let journal = killed.join(JOURNAL_FILE);
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let waves = read_journal(&journal).map_or(0, |c| c.waves.len());
        if waves >= 1 {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "no wave in the journal after 120 s"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(
        !killed.join("summary.json").exists(),
        "the run finished before it was killed: the test needs a longer run"
    );
    let before = read_journal(&journal).unwrap();
    let blocks_before: usize = before.waves.iter().map(|w| w.blocks.len()).sum();
    let block_count = before.header.block_count;
    assert!(blocks_before >= 1 && blocks_before < block_count);

    let resumed = run(oracle_run(&dataset, &killed).args(["--resume", "--threads", "2"]));
    assert!(String::from_utf8_lossy(&resumed.stdout).contains("ADD(-S)"));
    assert_same_files(&whole, &killed);
    let after = read_journal(&journal).unwrap();
    let blocks_after: usize = after.waves.iter().map(|w| w.blocks.len()).sum();
    assert_eq!(blocks_after, block_count, "every block once");
    assert_eq!(&after.waves[..before.waves.len()], &before.waves[..]);

    // Resuming a finished run computes nothing and writes the same files.
    run(oracle_run(&dataset, &killed).arg("--resume"));
    assert_same_files(&whole, &killed);
    assert_eq!(read_journal(&journal).unwrap().waves, after.waves);

    // A resume with other settings is refused and names the setting.
    let refused = oracle_run(&dataset, &killed)
        .args(["--resume", "--seed", "7"])
        .output()
        .unwrap();
    assert_eq!(refused.status.code(), Some(2));
    let message = String::from_utf8_lossy(&refused.stderr);
    assert!(
        message.contains("run.journal: cannot resume: the run there has seed 0, not 7"),
        "{message}"
    );
}

#[test]
fn shards_merge_into_the_files_of_the_whole_run() {
    let (tmp, dataset) = common::generate_synth(&[]);
    let dir = tmp.path();

    // The method (oracle backend): three shards, at different thread counts.
    let whole = dir.join("whole");
    run(&mut oracle_run(&dataset, &whole));
    for (i, threads) in [(1, "2"), (2, "1"), (3, "2")] {
        let shard = dir.join(format!("shard{i}"));
        run(oracle_run(&dataset, &shard).args([
            "--shard",
            &format!("{i}/3"),
            "--threads",
            threads,
        ]));
        let summary = std::fs::read_to_string(shard.join("summary.json")).unwrap();
        assert!(
            summary.contains(&format!("\"shard\": \"{i}/3\"")),
            "{summary}"
        );
    }
    let merged = dir.join("merged");
    // In any order.
    run(posebench()
        .arg("merge")
        .args([dir.join("shard3"), dir.join("shard1"), dir.join("shard2")])
        .arg("--out")
        .arg(&merged));
    assert_same_files(&whole, &merged);

    // Saved poses (the whole run's): two shards.
    let poses = whole.join("poses.csv");
    let scored = |out: &Path, shard: Option<&str>| {
        let mut command = posebench();
        command
            .args(["run-eval", "--dataset"])
            .arg(&dataset)
            .arg("--backend")
            .arg(format!("poses:{}", poses.display()))
            .arg("--out")
            .arg(out);
        if let Some(shard) = shard {
            command.args(["--shard", shard]);
        }
        run(&mut command);
    };
    scored(&dir.join("scored"), None);
    scored(&dir.join("scored1"), Some("1/2"));
    scored(&dir.join("scored2"), Some("2/2"));
    run(posebench()
        .arg("merge")
        .args([dir.join("scored1"), dir.join("scored2")])
        .arg("--out")
        .arg(dir.join("scored_merged")));
    assert_same_files(&dir.join("scored"), &dir.join("scored_merged"));
}

#[test]
fn merge_refuses_shards_that_are_not_one_whole_run() {
    let (tmp, dataset) = common::generate_synth(&[]);
    let dir = tmp.path();
    let shard = |name: &str, args: &[&str]| {
        let out = dir.join(name);
        run(oracle_run(&dataset, &out).args(args));
        out
    };
    let one = shard("one", &["--shard", "1/2"]);
    let two = shard("two", &["--shard", "2/2"]);
    let two_again = shard("two_again", &["--shard", "2/2"]);
    let other_seed = shard("other_seed", &["--shard", "2/2", "--seed", "5"]);
    let whole = shard("whole", &[]);

    let refusal = |shards: &[&Path]| {
        let output = posebench()
            .arg("merge")
            .args(shards)
            .arg("--out")
            .arg(dir.join("merged"))
            .output()
            .unwrap();
        assert_eq!(output.status.code(), Some(2), "{shards:?}");
        assert!(
            !dir.join("merged").exists(),
            "no output from a refused merge"
        );
        let stderr = String::from_utf8(output.stderr).unwrap();
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
        stderr
    };
    assert!(refusal(&[&one]).contains("shards 2/2 are missing"));
    assert!(refusal(&[&one, &two, &two_again]).contains("shard 2/2 is given twice"));
    let e = refusal(&[&one, &other_seed]);
    assert!(
        e.contains("not a shard of the run of") && e.contains("seed 5, not 0"),
        "{e}"
    );
    assert!(refusal(&[&whole]).contains("not a shard's journal"));
    assert!(refusal(&[&dir.join("nowhere")]).contains("run.journal"));

    // A shard cut short (as a kill leaves it) is named as incomplete.
    let journal = two.join(JOURNAL_FILE);
    let content = read_journal(&journal).unwrap();
    assert!(!content.waves.is_empty());
    let header_only = {
        let bytes = std::fs::read(&journal).unwrap();
        let len = u32::from_le_bytes(bytes[..4].try_into().unwrap()) as usize;
        bytes[..8 + len].to_vec()
    };
    std::fs::write(&journal, header_only).unwrap();
    let e = refusal(&[&one, &two]);
    assert!(
        e.contains("shard 2/2 is incomplete") && e.contains("--resume"),
        "{e}"
    );
}

#[test]
fn the_library_run_in_memory_writes_the_files_of_run_eval() {
    use posebench::backend::{ModelSpec, OracleSettings};
    use posebench::pipeline::Refiner;
    use posebench::run::{Backend, MethodConfig, RunConfig, execute};

    let (_tmp, data) = common::generate_synth(&["--images", "3"]);
    let dir = tempfile::tempdir().unwrap();
    let cli_dir = dir.path().join("cli");
    run(oracle_run(&data, &cli_dir).arg("--threads").arg("2"));

    let mut method = MethodConfig::new(ModelSpec::Oracle(OracleSettings {
        sigma_deg: 5.0,
        outliers: 0.2,
        seed: 3,
    }));
    method.refiners = vec![Refiner::Icp(Default::default())];
    method.omit_times = true;
    let config = RunConfig::new(&data, Backend::Method(Box::new(method)));
    let results = execute(&config, &posebench::progress::Silent).unwrap();
    let library_dir = dir.path().join("library");
    results.write(&library_dir, false).unwrap();
    assert!(!library_dir.join(JOURNAL_FILE).exists());
    assert_same_files(&cli_dir, &library_dir);

    // The journal records the config: it reads back as the same run.
    let journal = read_journal(&cli_dir.join(JOURNAL_FILE)).unwrap();
    let recorded = RunConfig::from_fingerprint(&journal.header.settings, &cli_dir).unwrap();
    assert_eq!(recorded, config);
}

#[test]
fn refiners_run_in_order_and_are_timed_by_name() {
    use posebench::backend::{ModelSpec, OracleSettings};
    use posebench::pipeline::Refiner;
    use posebench::pipeline::icp::IcpSettings;
    use posebench::run::{Backend, MethodConfig, RunConfig, execute};

    let (_tmp, data) = common::generate_synth(&["--images", "2"]);
    let run_with = |refiners: Vec<Refiner>| {
        let mut method = MethodConfig::new(ModelSpec::Oracle(OracleSettings {
            sigma_deg: 5.0,
            outliers: 0.2,
            seed: 3,
        }));
        method.refiners = refiners;
        let config = RunConfig::new(&data, Backend::Method(Box::new(method)));
        execute(&config, &posebench::progress::Silent).unwrap()
    };
    let short = IcpSettings {
        max_iterations: 2,
        ..IcpSettings::default()
    };
    let none = run_with(Vec::new());
    let once = run_with(vec![Refiner::Icp(short)]);
    let twice = run_with(vec![Refiner::Icp(short), Refiner::Icp(short)]);
    let four = run_with(vec![Refiner::Icp(IcpSettings {
        max_iterations: 4,
        ..short
    })]);
    let stages = |r: &posebench::run::RunResults| -> Vec<(String, usize)> {
        let run = r.pipeline.as_ref().unwrap();
        run.stage_seconds
            .iter()
            .map(|s| (s.stage.clone(), s.seconds.len()))
            .collect()
    };
    let solved = none.pipeline.as_ref().unwrap().solved.len();
    assert!(solved > 0);
    assert_eq!(stages(&none).last().unwrap().0, "pose");
    assert_eq!(stages(&once).last().unwrap(), &("icp".to_string(), solved));
    // Two refiners of one name share their stage's timings.
    assert_eq!(
        stages(&twice).last().unwrap(),
        &("icp".to_string(), 2 * solved)
    );
    // ICP of 2 then 2 more iterations from there is ICP of 4 when neither
    // stops early; the iterations add up.
    let poses = |r: &posebench::run::RunResults| -> Vec<_> {
        r.pipeline
            .as_ref()
            .unwrap()
            .solved
            .iter()
            .map(|s| (s.pose, s.icp_iterations))
            .collect()
    };
    let mut same = 0;
    for ((p2, i2), (p4, i4)) in poses(&twice).into_iter().zip(poses(&four)) {
        assert!(i2.unwrap() <= 4 && i4.unwrap() <= 4);
        if i2 == Some(4) && i4 == Some(4) {
            same += 1;
            assert!((p2.translation - p4.translation).norm() < 1e-9);
        }
    }
    assert!(same > 0, "no instance ran all its iterations");
    assert_ne!(poses(&none), poses(&once));
}

/// The entry files of a cache folder, by kind and name.
fn cache_entries(cache: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut entries = BTreeMap::new();
    let Ok(kinds) = std::fs::read_dir(cache) else {
        return entries;
    };
    for kind in kinds.map(|e| e.unwrap().file_name().into_string().unwrap()) {
        for path in std::fs::read_dir(cache.join(&kind))
            .unwrap()
            .map(|e| e.unwrap().path())
        {
            let name = path.file_name().unwrap().to_string_lossy();
            entries.insert(format!("{kind}/{name}"), std::fs::read(&path).unwrap());
        }
    }
    entries
}

#[test]
fn runs_that_read_the_cache_write_the_files_of_runs_that_compute_everything() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    // LM-O with depth, so that VSD renders the ground truths.
    let dataset = crate::official_renderer::lmo_with_official_depth(&shared, tmp.path());
    let cache = tmp.path().join("cache");
    // MegaPose's LM-O estimates scored into `out` by `command`.
    let megapose_run = |command: &mut Command, out: &str| {
        let out = tmp.path().join(out);
        run(command
            .args(["run-eval", "--dataset"])
            .arg(&dataset)
            .arg(format!(
                "--backend=poses:{}",
                common::megapose_csv(&shared).display()
            ))
            .arg("--out")
            .arg(&out));
        out
    };
    let run_with = |cache: &std::ffi::OsStr, out: &str| {
        megapose_run(posebench().env("POSEBENCH_CACHE", cache), out)
    };
    // Without a cache; then the first run with one computes and writes
    // every model's graph and grid and every ground truth's depth; the
    // second reads them.
    let computed = run_with("off".as_ref(), "off");
    let first = run_with(cache.as_os_str(), "first");
    let entries = cache_entries(&cache);
    let of_kind = |kind: &str| entries.keys().filter(|k| k.starts_with(kind)).count();
    assert_eq!(of_kind("delaunay/"), 8, "one graph per LM-O object");
    assert_eq!(of_kind("voronoi-grid/"), 8, "one grid per LM-O object");
    assert!(entries.len() > 1000, "{} entries", entries.len());
    let second = run_with(cache.as_os_str(), "second");
    assert_eq!(cache_entries(&cache), entries);
    // Entries corrupt in the middle, cut short or emptied are computed
    // again and written whole.
    for (k, (name, bytes)) in entries.iter().enumerate() {
        let bad = match k % 4 {
            0 => {
                let mut b = bytes.clone();
                b[bytes.len() / 2] ^= 0x40;
                b
            }
            1 => bytes[..bytes.len() / 3].to_vec(),
            2 => Vec::new(),
            _ => continue,
        };
        std::fs::write(cache.join(name), bad).unwrap();
    }
    let recomputed = run_with(cache.as_os_str(), "recomputed");
    assert_eq!(cache_entries(&cache), entries);
    for out in [first, second, recomputed] {
        assert_same_files(&computed, &out);
    }
    // Unset, the cache is `posebench` in the user's cache folder; `off`
    // writes none there.
    let home = tmp.path().join("home");
    let xdg = tmp.path().join("xdg");
    for (setting, out) in [(Some("off"), "home-off"), (None, "home-default")] {
        let mut command = posebench();
        command.env("HOME", &home).env("XDG_CACHE_HOME", &xdg);
        match setting {
            Some(value) => command.env("POSEBENCH_CACHE", value),
            None => command.env_remove("POSEBENCH_CACHE"),
        };
        megapose_run(&mut command, out);
        if setting.is_some() {
            assert!(!home.exists() && !xdg.exists());
        }
    }
    assert_eq!(cache_entries(&xdg.join("posebench")), entries);
}
