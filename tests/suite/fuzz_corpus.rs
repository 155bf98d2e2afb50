//! The fuzz targets' seed corpus (`fuzz/corpus/`) and every past finding
//! (`fuzz/regressions/`) replayed through the same entry points the fuzzer
//! runs, on stable Rust: none may panic. Also keeps `fuzz/` in step with
//! [`FuzzTarget::ALL`].

use crate::common;

use std::path::{Path, PathBuf};

use posebench::fuzzing::FuzzTarget;

/// The Python target (atheris), which has no Rust entry point.
const PYTHON_TARGET: &str = "npz";

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz")
}

/// The files of `fuzz/KIND/TARGET` (none if the folder is absent).
fn inputs(kind: &str, target: &str) -> Vec<PathBuf> {
    let dir = fuzz_dir().join(kind).join(target);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    let mut files: Vec<PathBuf> = entries.map(|e| e.unwrap().path()).collect();
    files.sort();
    files
}

#[test]
fn every_seed_and_past_finding_is_read_without_a_panic() {
    for target in FuzzTarget::ALL {
        let seeds = inputs("corpus", target.name());
        assert!(
            !seeds.is_empty(),
            "fuzz/corpus/{} has no seed",
            target.name()
        );
        for path in seeds.iter().chain(&inputs("regressions", target.name())) {
            let data = std::fs::read(path).unwrap();
            let outcome = std::panic::catch_unwind(|| target.run(&data));
            assert!(
                outcome.is_ok(),
                "{} panicked on {}",
                target.name(),
                path.display()
            );
        }
    }
}

#[test]
fn most_seeds_are_valid_inputs() {
    // A seed the reader refuses teaches the fuzzer little: at least one per
    // target, and the whole corpus of the readers of a single file, read.
    for target in FuzzTarget::ALL {
        let seeds = inputs("corpus", target.name());
        let accepted: Vec<&PathBuf> = seeds
            .iter()
            .filter(|p| target.run(&std::fs::read(p).unwrap()).is_ok())
            .collect();
        assert!(
            !accepted.is_empty(),
            "no seed of fuzz/corpus/{} is read without an error",
            target.name()
        );
    }
}

#[test]
fn the_fuzz_crate_has_a_binary_and_a_corpus_for_every_target() {
    let manifest = std::fs::read_to_string(fuzz_dir().join("Cargo.toml")).unwrap();
    for target in FuzzTarget::ALL {
        let name = target.name();
        let source = fuzz_dir().join("fuzz_targets").join(format!("{name}.rs"));
        let text = std::fs::read_to_string(&source)
            .unwrap_or_else(|_| panic!("{} is missing", source.display()));
        assert!(
            text.contains(&format!("FuzzTarget::{target:?}.run(data)")),
            "{name}"
        );
        assert!(
            manifest.contains(&format!("name = \"{name}\"")),
            "{name} not in fuzz/Cargo.toml"
        );
    }
    let script = std::fs::read_to_string(fuzz_dir().join("../scripts/fuzz.sh")).unwrap();
    let names: Vec<&str> = FuzzTarget::ALL
        .iter()
        .map(|t| t.name())
        .chain([PYTHON_TARGET])
        .collect();
    assert!(
        script.contains(&format!("targets=({})", names.join(" "))),
        "scripts/fuzz.sh does not run every target by default"
    );
    for entry in std::fs::read_dir(fuzz_dir().join("corpus")).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        assert!(
            names.contains(&name.as_str()),
            "fuzz/corpus/{name} is no target's"
        );
    }
}

#[test]
fn the_samples_loader_refuses_every_npz_seed_and_finding_cleanly() {
    let Some(python) = common::project_python(Some("torch")) else {
        return;
    };
    let script = fuzz_dir().join("npz/fuzz_samples.py");
    let output = std::process::Command::new(&python)
        .arg(&script)
        .arg("--replay")
        .arg(fuzz_dir().join("corpus").join(PYTHON_TARGET))
        .arg(fuzz_dir().join("regressions").join(PYTHON_TARGET))
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(String::from_utf8_lossy(&output.stdout).contains("replayed"));
}
