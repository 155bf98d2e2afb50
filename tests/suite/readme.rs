//! The command blocks of the README and of the pages of `docs/` it lists,
//! run as written, page after page in the order of the README's table of
//! contents, so that the documentation cannot drift from what posebench does.
//!
//! Every fenced block has a language:
//! - ` ```sh `: run with `bash -euo pipefail` from the top of a checkout;
//! - ` ```sh skip: REASON `: not run (a job script for a cluster, a GPU, a
//!   benchmark, the test command itself); the reason is required;
//! - ` ```text output `: lines that the `sh` block before it prints;
//! - ` ```rust `: the library example, which must be the code of the
//!   compiled doctest in `src/run/mod.rs`;
//! - ` ```text ` and other languages: not commands.
//!
//! The README's block of examples (its section "Use") is not run itself:
//! each of its lines must be a command that a page runs.
//!
//! The checkout is a scratch folder of links to this one's files (its
//! `target/`, `.venv/` and `data/models/` included), with its own empty
//! `results/` and `data/synth` and a `../shared` beside it, so the pages'
//! outputs go there, not into the developer's folders. `HOME` is a scratch
//! folder, so `scripts/install.sh` puts `posebench` on a PATH of the test's
//! own (`$HOME/.local/bin`); no other `posebench` is on it.

use std::path::{Path, PathBuf};

use crate::common;

/// A fenced block of a page.
#[derive(Debug)]
struct Block {
    /// The page (`README.md`, `docs/protocols.md`).
    page: String,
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

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The README and the pages its table of contents links, in that order.
fn pages() -> Vec<String> {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let mut pages = vec!["README.md".to_string()];
    for link in readme.split("](docs/").skip(1) {
        let page = format!("docs/{}", link.split(')').next().unwrap());
        if !pages.contains(&page) {
            pages.push(page);
        }
    }
    pages
}

/// Every fenced block of every page, page after page.
fn all_blocks() -> Vec<Block> {
    pages()
        .iter()
        .flat_map(|page| {
            let text = std::fs::read_to_string(root().join(page))
                .unwrap_or_else(|e| panic!("{page}: {e}"));
            blocks(page, &text)
        })
        .collect()
}

/// The fenced blocks of a Markdown page, in order.
fn blocks(page: &str, markdown: &str) -> Vec<Block> {
    let mut blocks = Vec::new();
    let mut open: Option<Block> = None;
    for (index, line) in markdown.lines().enumerate() {
        match (&mut open, line.strip_prefix("```")) {
            (None, Some(info)) => {
                open = Some(Block {
                    page: page.to_string(),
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
    assert!(open.is_none(), "{page}: a fenced block is not closed");
    blocks
}

/// The commands of a shell block: continuation lines joined, comments and
/// runs of spaces dropped.
fn commands(body: &str) -> Vec<String> {
    body.replace("\\\n", " ")
        .lines()
        .map(|line| line.split(" #").next().unwrap_or("").trim())
        .filter(|line| !line.is_empty() && !line.starts_with('#'))
        .map(|line| line.split_whitespace().collect::<Vec<_>>().join(" "))
        .collect()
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
            "{}:{}: the block failed ({}):\n{}\nstdout:\n{}\nstderr:\n{}",
            block.page,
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
fn every_block_says_what_it_is_and_every_page_is_listed() {
    let blocks = all_blocks();
    assert!(blocks.len() > 10);
    for block in &blocks {
        assert!(
            !block.language().is_empty(),
            "{}:{}: a block without a language (sh, text, rust)",
            block.page,
            block.line
        );
        if block.info.starts_with("sh skip") {
            assert!(
                block.skip_reason().is_some(),
                "{}:{}: `sh skip:` needs a reason",
                block.page,
                block.line
            );
        }
    }
    // Output blocks follow the command that prints them.
    for pair in blocks.windows(2) {
        if pair[1].info == "text output" {
            assert_eq!(
                (pair[0].page.as_str(), pair[0].info.as_str()),
                (pair[1].page.as_str(), "sh"),
                "{}:{}",
                pair[1].page,
                pair[1].line
            );
        }
    }
    // No page of docs/ is left out of the README's table of contents.
    let listed = pages();
    for entry in std::fs::read_dir(root().join("docs")).unwrap() {
        let name = format!("docs/{}", entry.unwrap().file_name().to_string_lossy());
        assert!(
            listed.contains(&name),
            "{name} is not linked from README.md"
        );
    }
}

#[test]
fn the_library_example_is_the_compiled_doctest() {
    let rust: Vec<Block> = all_blocks()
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
        "{}:{}: the library example differs from the doctest of src/run/mod.rs",
        rust[0].page,
        rust[0].line
    );
}

#[test]
fn every_example_of_the_readme_is_run_by_a_page() {
    let blocks = all_blocks();
    let run: Vec<String> = blocks
        .iter()
        .filter(|b| b.info == "sh")
        .flat_map(|b| commands(&b.body))
        .collect();
    let examples = blocks
        .iter()
        .find(|b| b.page == "README.md" && b.info.contains("every line is run as written"))
        .expect("README.md has its block of examples");
    let examples = commands(&examples.body);
    assert!(examples.len() >= 7, "{examples:?}");
    for example in &examples {
        assert!(
            run.contains(example),
            "README.md: the example `{example}` is not run by any page"
        );
    }
}

#[test]
fn the_pages_commands_run_as_written() {
    let Some(shared) = common::shared_dir() else {
        return;
    };
    if common::project_python(Some("onnxruntime")).is_none() {
        return;
    }
    let checkout = Checkout::new(&shared);
    let blocks = all_blocks();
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
                        "{}:{}: the command above does not print {line:?}; it printed:\n{last_stdout}",
                        block.page,
                        block.line
                    );
                }
            }
            info if info.starts_with("sh skip:") => {
                skipped.push((block.page.clone(), block.line, info.to_string()))
            }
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
