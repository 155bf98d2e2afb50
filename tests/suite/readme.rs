//! The README's command blocks, run as written, in the order a reader meets
//! them, so that the README cannot drift from what posebench does.
//!
//! Every fenced block of README.md has a language:
//! - ` ```sh `: run with `bash -euo pipefail` from the top of a checkout;
//! - ` ```sh skip: REASON `: not run (a job script for a cluster, a GPU, a
//!   benchmark, the test command itself); the reason is required;
//! - ` ```text output `: lines that the `sh` block before it prints;
//! - ` ```rust `: the library example, which must be the code of the
//!   compiled doctest in `src/run/mod.rs`;
//! - ` ```text ` and other languages: not commands.
//!
//! The checkout is a scratch folder of links to this one's files (its
//! `target/`, `.venv/` and `data/models/` included), with its own empty
//! `results/` and `data/synth` and a `../shared` beside it, so the README's
//! outputs go there, not into the developer's folders. `HOME` is a scratch
//! folder, so `scripts/install.sh` puts `posebench` on a PATH of the test's
//! own (`$HOME/.local/bin`); no other `posebench` is on it.

use std::path::{Path, PathBuf};

use crate::common;

/// A fenced block of the README.
#[derive(Debug)]
struct Block {
    /// Line of the opening fence (1-based).
    line: usize,
    /// The info string after the fence (`sh`, `sh skip: ...`, `text output`).
    info: String,
    /// The lines between the fences.
    body: String,
}

impl Block {
    fn language(&self) -> &str {
        self.info.split_whitespace().next().unwrap_or("")
    }

    /// The reason given to a `sh skip: REASON` block.
    fn skip_reason(&self) -> Option<&str> {
        self.info
            .strip_prefix("sh skip:")
            .map(str::trim)
            .filter(|reason| !reason.is_empty())
    }
}

fn readme() -> String {
    std::fs::read_to_string(root().join("README.md")).unwrap()
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The fenced blocks of a Markdown text, in order.
fn blocks(markdown: &str) -> Vec<Block> {
    let mut blocks = Vec::new();
    let mut open: Option<Block> = None;
    for (index, line) in markdown.lines().enumerate() {
        match (&mut open, line.strip_prefix("```")) {
            (None, Some(info)) => {
                open = Some(Block {
                    line: index + 1,
                    info: info.trim().to_string(),
                    body: String::new(),
                })
            }
            (Some(_), Some(rest)) if rest.trim().is_empty() => blocks.extend(open.take()),
            (Some(block), _) => {
                block.body.push_str(line);
                block.body.push('\n');
            }
            (None, None) => {}
        }
    }
    assert!(open.is_none(), "README.md: a fenced block is not closed");
    blocks
}

/// A scratch checkout: links to this one's entries, its own `results/` and
/// `data/synth`, `../shared` beside it and a `home/`.
struct Checkout {
    _tmp: tempfile::TempDir,
    root: PathBuf,
    home: PathBuf,
}

impl Checkout {
    fn new(shared: &Path) -> Checkout {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path().join("posebench");
        std::fs::create_dir_all(root.join("results")).unwrap();
        std::fs::create_dir_all(root.join("data")).unwrap();
        // The binary's target folder (CARGO_TARGET_DIR may move it).
        let target = Path::new(env!("CARGO_BIN_EXE_posebench"))
            .parent()
            .and_then(Path::parent)
            .unwrap();
        std::os::unix::fs::symlink(target, root.join("target")).unwrap();
        for entry in std::fs::read_dir(self::root()).unwrap() {
            let name = entry.unwrap().file_name();
            if !["results", "data", "target", ".git"].contains(&name.to_str().unwrap()) {
                std::os::unix::fs::symlink(self::root().join(&name), root.join(&name)).unwrap();
            }
        }
        for entry in std::fs::read_dir(self::root().join("data")).unwrap() {
            let name = entry.unwrap().file_name();
            if name != "synth" {
                let from = self::root().join("data").join(&name);
                std::os::unix::fs::symlink(from, root.join("data").join(&name)).unwrap();
            }
        }
        std::os::unix::fs::symlink(shared.canonicalize().unwrap(), tmp.path().join("shared"))
            .unwrap();
        let home = tmp.path().join("home");
        std::fs::create_dir_all(&home).unwrap();
        Checkout {
            _tmp: tmp,
            root,
            home,
        }
    }

    /// PATH with `$HOME/.local/bin` first and no folder that holds another
    /// `posebench`.
    fn path(&self) -> String {
        let inherited = std::env::var_os("PATH").unwrap_or_default();
        let mut dirs = vec![self.home.join(".local/bin")];
        dirs.extend(
            std::env::split_paths(&inherited).filter(|dir| !dir.join("posebench").exists()),
        );
        std::env::join_paths(dirs).unwrap().into_string().unwrap()
    }

    /// Runs a block's commands; panics with the block's line and what it
    /// printed if they fail.
    fn run(&self, block: &Block) -> String {
        let mut command = std::process::Command::new("bash");
        command
            .args(["-euo", "pipefail", "-c", &block.body])
            .current_dir(&self.root)
            .env("HOME", &self.home)
            .env("PATH", self.path())
            .env_remove("CARGO_TARGET_DIR");
        let output = command.output().unwrap();
        let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
        assert!(
            output.status.success(),
            "README.md:{}: the block failed ({}):\n{}\nstdout:\n{}\nstderr:\n{}",
            block.line,
            output.status,
            block.body,
            stdout,
            String::from_utf8_lossy(&output.stderr)
        );
        stdout
    }
}

/// Code without whitespace, rustdoc's hidden (`# `) lines and the trailing
/// commas that rustfmt adds: two layouts of the same code compare equal.
fn code_tokens(code: &str) -> String {
    code.lines()
        .map(|line| line.trim_start_matches("//! ").trim_start_matches("//!"))
        .filter(|line| !line.trim_start().starts_with("# "))
        .collect::<String>()
        .split_whitespace()
        .collect::<String>()
        .replace(",)", ")")
        .replace(",}", "}")
}

#[test]
fn every_block_of_the_readme_says_what_it_is() {
    let blocks = blocks(&readme());
    assert!(blocks.len() > 10);
    for block in &blocks {
        assert!(
            !block.language().is_empty(),
            "README.md:{}: a block without a language (sh, text, rust)",
            block.line
        );
        if block.info.starts_with("sh skip") {
            assert!(
                block.skip_reason().is_some(),
                "README.md:{}: `sh skip:` needs a reason",
                block.line
            );
        }
    }
    // Output blocks follow the command that prints them.
    for pair in blocks.windows(2) {
        if pair[1].info == "text output" {
            assert_eq!(pair[0].info, "sh", "README.md:{}", pair[1].line);
        }
    }
}

#[test]
fn the_readme_library_example_is_the_compiled_doctest() {
    let rust: Vec<Block> = blocks(&readme())
        .into_iter()
        .filter(|block| block.language() == "rust")
        .collect();
    assert_eq!(rust.len(), 1);
    let module = std::fs::read_to_string(root().join("src/run/mod.rs")).unwrap();
    let doctest = module
        .split("//! ```no_run\n")
        .nth(1)
        .and_then(|rest| rest.split("//! ```").next())
        .expect("src/run/mod.rs has a no_run doctest");
    assert_eq!(
        code_tokens(&rust[0].body),
        code_tokens(doctest),
        "README.md:{}: the library example differs from the doctest of src/run/mod.rs",
        rust[0].line
    );
}

#[test]
fn the_readme_commands_run_as_written() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    if common::project_python(Some("onnxruntime")).is_none() {
        return;
    }
    let checkout = Checkout::new(&shared);
    let blocks = blocks(&readme());
    let mut ran = 0;
    let mut skipped = Vec::new();
    let mut last_stdout = String::new();
    for block in &blocks {
        match block.info.as_str() {
            "sh" => {
                last_stdout = checkout.run(block);
                ran += 1;
            }
            "text output" => {
                for line in block.body.lines().filter(|line| !line.trim().is_empty()) {
                    assert!(
                        last_stdout.contains(line),
                        "README.md:{}: the command above does not print {line:?}; it printed:\n{last_stdout}",
                        block.line
                    );
                }
            }
            info if info.starts_with("sh skip:") => skipped.push((block.line, info.to_string())),
            _ => {}
        }
    }
    eprintln!(
        "README: {ran} command blocks ran, {} skipped: {skipped:?}",
        skipped.len()
    );
    assert!(ran >= 7, "only {ran} blocks ran");
    // What the blocks promise is there.
    for made in [
        "results/demo/lm/summary.json",
        "results/megapose-lmo/summary.json",
        "results/synth-merged/summary.json",
        "results/report/index.html",
        "results/samples.npz",
        "data/synth/posebench.json",
    ] {
        assert!(checkout.root.join(made).is_file(), "{made} was not made");
    }
    assert!(checkout.home.join(".local/bin/posebench").exists());
}
