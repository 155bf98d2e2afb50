//! Output that appears whole or not at all: a file is written to a
//! temporary name in its folder and renamed; a folder is built under a hidden
//! staging name beside it and moved into place once complete. An interrupted
//! run leaves either the old output or the new one, never half of one.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// Writes `bytes` to `path` through a temporary file in the same folder and
/// a rename, so readers see either the old file or the whole new one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let mut tmp = readable_temp_file(dir).map_err(|e| Error::write(path, e))?;
    tmp.write_all(bytes)
        .and_then(|()| tmp.as_file().sync_all())
        .map_err(|e| Error::write(path, e))?;
    tmp.persist(path).map_err(|e| Error::write(path, e.error))?;
    Ok(())
}

/// Starts writing a new output folder `out`, which must not exist: returns a
/// hidden staging folder beside it, to be moved into place by
/// [`publish_folder`] once complete, so an interrupted run leaves no
/// half-written `out` (the staging folder is removed if dropped).
pub fn stage_folder(out: &Path) -> Result<tempfile::TempDir> {
    if out.exists() {
        return Err(Error::Config(format!(
            "{} already exists: choose a new folder or remove it",
            out.display()
        )));
    }
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(|e| Error::write(parent, e))?;
    let staging = tempfile::Builder::new()
        .prefix(".posebench-")
        .tempdir_in(parent)
        .map_err(|e| Error::write(parent, e))?;
    // Readable like any other output once in place (`rwxr-xr-x`), not the
    // temporary folder's private mode.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(staging.path(), std::fs::Permissions::from_mode(0o755))
            .map_err(|e| Error::write(staging.path(), e))?;
    }
    Ok(staging)
}

/// Moves a complete staging folder from [`stage_folder`] to `out`.
pub fn publish_folder(staging: tempfile::TempDir, out: &Path) -> Result<()> {
    let kept = staging.keep();
    std::fs::rename(&kept, out).map_err(|e| Error::write(out, e))
}

/// The files of one output, rendered in memory before anything is written:
/// each a path relative to the output folder and its bytes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FileSet {
    files: Vec<(PathBuf, Vec<u8>)>,
}

impl FileSet {
    /// An empty set.
    pub fn new() -> Self {
        FileSet::default()
    }

    /// Adds the file `relative` (a path inside the output folder); a later
    /// file of the same path replaces an earlier one.
    pub fn add(&mut self, relative: impl Into<PathBuf>, bytes: impl Into<Vec<u8>>) {
        let relative = relative.into();
        let bytes = bytes.into();
        match self.files.iter_mut().find(|(p, _)| *p == relative) {
            Some(file) => file.1 = bytes,
            None => self.files.push((relative, bytes)),
        }
    }

    /// Adds every file of `other`, under the folder `prefix` of this set.
    pub fn extend_under(&mut self, prefix: &Path, other: FileSet) {
        for (relative, bytes) in other.files {
            self.add(prefix.join(relative), bytes);
        }
    }

    /// The files, in the order they were added.
    pub fn files(&self) -> &[(PathBuf, Vec<u8>)] {
        &self.files
    }

    /// The bytes of the file `relative`, if the set has it.
    pub fn get(&self, relative: &Path) -> Option<&[u8]> {
        self.files
            .iter()
            .find(|(p, _)| p == relative)
            .map(|(_, b)| b.as_slice())
    }

    /// Whether the set has no file.
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }

    /// The paths the files get inside `out`, in order.
    pub fn paths_in(&self, out: &Path) -> Vec<PathBuf> {
        self.files.iter().map(|(p, _)| out.join(p)).collect()
    }
}

/// Whether a set replaces an existing output folder or needs a new one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Existing {
    /// The folder must not exist.
    Refuse,
    /// The folder may exist: its files that the set does not have are kept,
    /// those it has are replaced.
    Update,
}

/// Writes `set` as the folder `out`, whole or not at all: the files go into
/// a hidden staging folder beside `out` (with, under [`Existing::Update`],
/// links to the files of the existing `out` that the set does not replace),
/// which is then renamed into place. A failure before the rename leaves the
/// previous `out` as it was and removes the staging folder.
pub fn publish(set: &FileSet, out: &Path, existing: Existing) -> Result<()> {
    let out = &resolve_link(out)?;
    if existing == Existing::Refuse || !out.exists() {
        let staging = stage_folder(out)?;
        write_files(set, staging.path(), out)?;
        return publish_folder(staging, out);
    }
    if !out.is_dir() {
        return Err(Error::data(out, "is a file, not a folder"));
    }
    let parent = parent_of(out);
    let staging = tempfile::Builder::new()
        .prefix(".posebench-")
        .tempdir_in(parent)
        .map_err(|e| Error::write(parent, e))?;
    copy_permissions(out, staging.path())?;
    let replaced: Vec<&Path> = set.files.iter().map(|(p, _)| p.as_path()).collect();
    link_tree(out, staging.path(), Path::new(""), &replaced)?;
    write_files(set, staging.path(), out)?;
    // Swap: the old folder aside, the new one in, the old one removed.
    let old = tempfile::Builder::new()
        .prefix(".posebench-old-")
        .tempdir_in(parent)
        .map_err(|e| Error::write(parent, e))?;
    let aside = old.path().join("previous");
    std::fs::rename(out, &aside).map_err(|e| Error::write(out, e))?;
    let kept = staging.keep();
    if let Err(e) = std::fs::rename(&kept, out) {
        let _ = std::fs::rename(&aside, out);
        let _ = std::fs::remove_dir_all(&kept);
        return Err(Error::write(out, e));
    }
    drop(old);
    Ok(())
}

/// `out` where it is a new folder; an existing one by its real path (the
/// folder a link names, `.` as the folder it is), so that the staging
/// folder goes beside it and a link stays a link.
fn resolve_link(out: &Path) -> Result<PathBuf> {
    if std::fs::symlink_metadata(out).is_err() {
        return Ok(out.to_path_buf());
    }
    std::fs::canonicalize(out).map_err(|e| Error::read(out, e))
}

/// The folder that holds `path` (`.` for a bare name).
fn parent_of(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// Writes the files of `set` under `staging`; errors name the file's place
/// in `out`.
fn write_files(set: &FileSet, staging: &Path, out: &Path) -> Result<()> {
    for (relative, bytes) in &set.files {
        let path = staging.join(relative);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)
                .map_err(|e| Error::write(out.join(relative).parent().unwrap_or(out), e))?;
        }
        let mut file =
            std::fs::File::create(&path).map_err(|e| Error::write(out.join(relative), e))?;
        file.write_all(bytes)
            .and_then(|()| file.sync_all())
            .map_err(|e| Error::write(out.join(relative), e))?;
    }
    Ok(())
}

/// Mirrors the files of `from/relative` into `to/relative` as hard links
/// (copies where a link cannot be made), but those in `replaced` and the
/// folders the set writes files over.
fn link_tree(from: &Path, to: &Path, relative: &Path, replaced: &[&Path]) -> Result<()> {
    let dir = from.join(relative);
    let entries = std::fs::read_dir(&dir).map_err(|e| Error::read(&dir, e))?;
    for entry in entries {
        let entry = entry.map_err(|e| Error::read(&dir, e))?;
        let name = relative.join(entry.file_name());
        let source = entry.path();
        let target = to.join(&name);
        let kind = entry.file_type().map_err(|e| Error::read(&source, e))?;
        // Left out: a file or folder the set writes a file over, and a file
        // where the set puts a folder.
        let written_over = replaced.contains(&name.as_path());
        let under = replaced.iter().any(|r| r.starts_with(&name));
        if written_over || (under && !kind.is_dir()) {
            continue;
        }
        if kind.is_dir() {
            std::fs::create_dir_all(&target).map_err(|e| Error::write(&target, e))?;
            link_tree(from, to, &name, replaced)?;
        } else if std::fs::hard_link(&source, &target).is_err() {
            std::fs::copy(&source, &target).map_err(|e| Error::write(&target, e))?;
        }
    }
    Ok(())
}

/// Gives `to` the permissions of `from` (a staging folder is private).
fn copy_permissions(from: &Path, to: &Path) -> Result<()> {
    let permissions = std::fs::metadata(from)
        .map_err(|e| Error::read(from, e))?
        .permissions();
    std::fs::set_permissions(to, permissions).map_err(|e| Error::write(to, e))
}

/// A CSV cell of text, quoted where it must be, and guarded against
/// spreadsheet formulas: text that starts with `=`, `+`, `-`, `@`, a tab or
/// a carriage return and is not a number is written after a `'`, so that a
/// spreadsheet shows it as text instead of evaluating it. Numbers stay
/// numbers.
pub fn csv_text_cell(s: &str) -> String {
    let formula =
        s.starts_with(['=', '+', '-', '@', '\t', '\r']) && s.trim().parse::<f64>().is_err();
    let s = if formula {
        format!("'{s}")
    } else {
        s.to_string()
    };
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s
    }
}

/// A temporary file in `dir` that, once renamed, is readable like any
/// other output (`rw-r--r--` on Unix, not the temporary file's private mode).
pub fn readable_temp_file(dir: &Path) -> std::io::Result<tempfile::NamedTempFile> {
    let mut builder = tempfile::Builder::new();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o644));
    }
    builder.tempfile_in(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every file under `dir`, by relative path, with its bytes.
    fn tree(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
        fn walk(root: &Path, dir: &Path, out: &mut Vec<(PathBuf, Vec<u8>)>) {
            for entry in std::fs::read_dir(dir).unwrap() {
                let path = entry.unwrap().path();
                if path.is_dir() {
                    walk(root, &path, out);
                } else {
                    let relative = path.strip_prefix(root).unwrap().to_path_buf();
                    out.push((relative, std::fs::read(&path).unwrap()));
                }
            }
        }
        let mut out = Vec::new();
        walk(dir, dir, &mut out);
        out.sort();
        out
    }

    fn set(files: &[(&str, &str)]) -> FileSet {
        let mut set = FileSet::new();
        for (path, text) in files {
            set.add(*path, text.as_bytes());
        }
        set
    }

    /// The folders beside `out` (a staging folder left behind would be one).
    fn siblings(out: &Path) -> Vec<PathBuf> {
        let mut names: Vec<PathBuf> = std::fs::read_dir(out.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn a_set_replaces_its_files_and_keeps_the_others() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("report");
        publish(
            &set(&[
                ("a.md", "old a"),
                ("plots/p.svg", "old p"),
                ("run.journal", "j"),
            ]),
            &out,
            Existing::Update,
        )
        .unwrap();
        publish(
            &set(&[("a.md", "new a"), ("plots/q.svg", "q")]),
            &out,
            Existing::Update,
        )
        .unwrap();
        let expected: Vec<(PathBuf, Vec<u8>)> = [
            ("a.md", "new a"),
            ("plots/p.svg", "old p"),
            ("plots/q.svg", "q"),
            ("run.journal", "j"),
        ]
        .iter()
        .map(|(p, t)| (PathBuf::from(p), t.as_bytes().to_vec()))
        .collect();
        assert_eq!(tree(&out), expected);
        assert_eq!(siblings(&out), vec![out.clone()]);
        assert!(matches!(
            publish(&set(&[("x", "")]), &out, Existing::Refuse),
            Err(Error::Config(_))
        ));
    }

    #[test]
    fn a_failure_midway_leaves_the_previous_output_whole() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("report");
        let first = set(&[("a.md", "old a"), ("b.csv", "old b")]);
        publish(&first, &out, Existing::Update).unwrap();
        let before = tree(&out);
        // The second file is written, then the third cannot be: `a.md` is
        // a file of this set, so no folder of that name can hold `a.md/c`.
        let failing = set(&[("b.csv", "new b"), ("a.md", "new a"), ("a.md/c", "c")]);
        let e = publish(&failing, &out, Existing::Update).unwrap_err();
        assert!(e.to_string().contains("report/a.md"), "{e}");
        assert_eq!(tree(&out), before);
        assert_eq!(
            siblings(&out),
            vec![out.clone()],
            "no staging folder is left"
        );
        // Into a new folder: nothing at all.
        let fresh = tmp.path().join("fresh");
        assert!(publish(&failing, &fresh, Existing::Refuse).is_err());
        assert!(!fresh.exists());
        assert_eq!(siblings(&out), vec![out.clone()]);
    }

    #[test]
    fn a_folder_given_through_a_link_or_as_dot_dot_is_replaced_in_place() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("real");
        publish(&set(&[("a", "1")]), &out, Existing::Update).unwrap();
        #[cfg(unix)]
        {
            let link = tmp.path().join("link");
            std::os::unix::fs::symlink(&out, &link).unwrap();
            publish(&set(&[("b", "2")]), &link, Existing::Update).unwrap();
            assert!(
                std::fs::symlink_metadata(&link)
                    .unwrap()
                    .file_type()
                    .is_symlink()
            );
        }
        let inside = out.join("sub");
        std::fs::create_dir(&inside).unwrap();
        publish(&set(&[("c", "3")]), &inside.join(".."), Existing::Update).unwrap();
        let names: Vec<PathBuf> = tree(&out).into_iter().map(|(p, _)| p).collect();
        #[cfg(unix)]
        assert_eq!(names, ["a", "b", "c"].map(PathBuf::from));
        assert_eq!(siblings(&out).len(), if cfg!(unix) { 2 } else { 1 });
    }

    #[test]
    fn a_set_can_put_a_folder_where_a_file_was() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("o");
        publish(&set(&[("plots", "a file")]), &out, Existing::Update).unwrap();
        publish(&set(&[("plots/p.svg", "p")]), &out, Existing::Update).unwrap();
        assert_eq!(
            tree(&out),
            vec![(PathBuf::from("plots/p.svg"), b"p".to_vec())]
        );
    }

    #[test]
    fn csv_text_cells_are_never_formulas_and_numbers_stay_numbers() {
        assert_eq!(csv_text_cell("ape"), "ape");
        assert_eq!(
            csv_text_cell("=HYPERLINK(\"x\")"),
            "\"'=HYPERLINK(\"\"x\"\")\""
        );
        assert_eq!(csv_text_cell("+1+2"), "'+1+2");
        assert_eq!(csv_text_cell("@SUM(A1)"), "'@SUM(A1)");
        assert_eq!(csv_text_cell("-cmd"), "'-cmd");
        assert_eq!(csv_text_cell("\tx"), "'\tx");
        assert_eq!(csv_text_cell("-1.5"), "-1.5");
        assert_eq!(csv_text_cell("+3"), "+3");
        assert_eq!(csv_text_cell("a,b"), "\"a,b\"");
    }
}
