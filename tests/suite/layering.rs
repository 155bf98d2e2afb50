//! The module layers of `ARCHITECTURE.md` hold in the code: a top-level
//! module of the library uses only modules of lower layers (never one of
//! its own layer or above), so the module graph has no cycle and reads
//! from the command line down to `math`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The lines of `ARCHITECTURE.md` between its `<!-- NAME -->` markers,
/// each as the module names before its comment.
fn marked_modules(text: &str, name: &str) -> Vec<Vec<String>> {
    let open = format!("<!-- {name} -->");
    let close = format!("<!-- /{name} -->");
    let start = text
        .find(&open)
        .unwrap_or_else(|| panic!("ARCHITECTURE.md has a {open} marker"));
    let end = text
        .find(&close)
        .unwrap_or_else(|| panic!("ARCHITECTURE.md has a {close} marker"));
    text[start..end]
        .lines()
        .skip(1)
        .filter(|l| !l.starts_with("```") && !l.trim().is_empty())
        .map(|l| {
            l.split('#')
                .next()
                .unwrap_or_default()
                .split_whitespace()
                .map(str::to_string)
                .collect::<Vec<_>>()
        })
        .filter(|modules| !modules.is_empty())
        .collect()
}

/// The layers as `ARCHITECTURE.md` lists them, top first: each line names
/// the modules of one layer.
fn documented_layers(text: &str) -> Vec<Vec<String>> {
    marked_modules(text, "layers")
}

/// The API's modules as `ARCHITECTURE.md` lists them.
fn documented_api(text: &str) -> Vec<String> {
    marked_modules(text, "api").concat()
}

#[test]
fn the_binary_and_the_python_crate_use_only_the_documented_api() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("ARCHITECTURE.md")).unwrap();
    let api = documented_api(&text);
    assert!(api.len() > 5, "too few API modules documented: {api:?}");
    let lib = std::fs::read_to_string(root.join("src/lib.rs")).unwrap();
    for module in &api {
        assert!(
            lib.contains(&format!("\npub mod {module};")),
            "ARCHITECTURE.md lists {module} in the API, which src/lib.rs does not make public"
        );
    }
    // The converse: a public module is in the API, or is the fuzz targets'.
    let undocumented: Vec<&str> = lib
        .lines()
        .filter_map(|l| l.strip_prefix("pub mod "))
        .filter_map(|l| l.strip_suffix(';'))
        .filter(|m| *m != "fuzzing" && !api.iter().any(|a| a == m))
        .collect();
    assert!(
        undocumented.is_empty(),
        "src/lib.rs makes public what ARCHITECTURE.md's API does not list: {undocumented:?}"
    );
    let mut outside = Vec::new();
    for dir in ["src/cli", "python/src"] {
        for file in rust_files(&root.join(dir)) {
            let source = std::fs::read_to_string(&file).unwrap();
            // Modules, not the root's re-exports (`posebench::Error`).
            let modules = paths_after(&source, "posebench")
                .into_iter()
                .filter(|name| name.starts_with(|c: char| c.is_ascii_lowercase()));
            for used in modules {
                if !api.contains(&used) {
                    let rel = file.strip_prefix(root).unwrap();
                    outside.push(format!("{}: posebench::{used}", rel.display()));
                }
            }
        }
    }
    outside.sort();
    outside.dedup();
    assert!(
        outside.is_empty(),
        "uses outside the API of ARCHITECTURE.md:\n{}",
        outside.join("\n")
    );
}

/// Every `.rs` file under `dir`.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            files.extend(rust_files(&path));
        } else if path.extension().is_some_and(|e| e == "rs") {
            files.push(path);
        }
    }
    files
}

/// The top-level modules that the code of `source` names through
/// `crate::module` (imports and inline paths; comments are not code).
fn crate_paths(source: &str) -> Vec<String> {
    paths_after(source, "crate")
}

/// The names that follow `root::` in the code of `source` (imports and
/// inline paths; comments are not code), where `root` is a whole name.
fn paths_after(source: &str, root: &str) -> Vec<String> {
    let prefix = format!("{root}::");
    let mut used = Vec::new();
    for line in source.lines() {
        let code = line.split("//").next().unwrap_or_default();
        let mut rest = code;
        while let Some(at) = rest.find(&prefix) {
            let before = rest[..at].chars().last();
            rest = &rest[at + prefix.len()..];
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == '$') {
                continue; // `$crate::` or another identifier ending in `root`
            }
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if !name.is_empty() {
                used.push(name);
            }
        }
    }
    used
}

#[test]
fn no_module_imports_against_the_documented_layers() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("ARCHITECTURE.md")).unwrap();
    let layers = documented_layers(&text);
    assert!(layers.len() > 3, "too few layers documented: {layers:?}");
    // Layer 0 is the bottom.
    let mut layer_of: BTreeMap<String, usize> = BTreeMap::new();
    for (i, modules) in layers.iter().rev().enumerate() {
        for m in modules {
            assert!(
                layer_of.insert(m.clone(), i).is_none(),
                "{m} is in two layers"
            );
        }
    }
    let src = root.join("src");
    let mut violations = Vec::new();
    let mut seen_modules = Vec::new();
    for file in rust_files(&src) {
        let rel = file.strip_prefix(&src).unwrap();
        let first = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy();
        let module = first.trim_end_matches(".rs").to_string();
        if module == "lib" {
            continue;
        }
        seen_modules.push(module.clone());
        let Some(&own) = layer_of.get(&module) else {
            violations.push(format!(
                "{}: module {module} is in no layer of ARCHITECTURE.md",
                rel.display()
            ));
            continue;
        };
        let source = std::fs::read_to_string(&file).unwrap();
        for used in crate_paths(&source) {
            if used == module {
                continue;
            }
            match layer_of.get(&used) {
                None => violations.push(format!(
                    "{}: uses crate::{used}, which is in no layer",
                    rel.display()
                )),
                Some(&layer) if layer >= own => violations.push(format!(
                    "{}: {module} (layer {own}) uses {used} (layer {layer}), which is not below it",
                    rel.display()
                )),
                Some(_) => {}
            }
        }
    }
    violations.sort();
    violations.dedup();
    assert!(
        violations.is_empty(),
        "imports against ARCHITECTURE.md:\n{}",
        violations.join("\n")
    );
    for module in layer_of.keys() {
        assert!(
            seen_modules.contains(module),
            "ARCHITECTURE.md lists {module}, which is not a module of src/"
        );
    }
}

#[test]
fn the_checker_sees_imports_and_inline_paths_but_not_comments() {
    let source = "use crate::math::Pose;\n\
                  let b = crate::render::mask_bbox(m, w); // crate::report\n\
                  /// [`crate::pipeline::Stage`]\n\
                  macro_rules! m { () => { $crate::error::Error } }\n";
    assert_eq!(crate_paths(source), vec!["math", "render"]);
    let layers =
        documented_layers("x\n<!-- layers -->\n```text\na b # top\nc\n```\n<!-- /layers -->\n");
    assert_eq!(layers, vec![vec!["a", "b"], vec!["c"]]);
}
