//! The checks of a BOP results file before it is scored
//! (`posebench check-results`, and run-eval before it scores): those the
//! BOP toolkit makes (`check_results_bop19.py`, `inout.load_bop_results`,
//! `check_consistent_timings`: the file name `METHOD_DATASET-SPLIT.csv`,
//! the header, seven fields, numbers that parse, one time per image) and
//! those it does not (rotations that are not orthonormal, translations that
//! look like metres, objects or images outside the dataset or its targets,
//! images over the per-image limit, repeated rows). Every problem is listed
//! with its line, not only the first.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fmt;
use std::path::{Path, PathBuf};

use super::{Estimate, HEADER, csv_error_kind, parse_row, row_fingerprint};
use crate::dataset::{Dataset, ImageId};
use crate::error::{Error, Result};
use crate::math::Matrix3;

/// Largest `|R Rᵀ - I|` that is never reported: a rotation written in
/// float32 is orthonormal to about 1e-7. A rotation is reported when it is
/// further off than this and than [`GROUND_TRUTH_MARGIN`] times every
/// ground-truth rotation of the dataset (LM-O's are off by up to 9.6e-3,
/// written with few digits; an estimate made from one inherits it).
pub const ORTHONORMAL_REPORTED: f64 = 1e-5;

/// How much further off orthonormal than the dataset's own ground truth a
/// rotation may be before it is reported.
pub const GROUND_TRUTH_MARGIN: f64 = 1.1;

/// Below this distance from the camera (mm) a translation looks like
/// metres: objects of BOP's datasets are hundreds of millimetres away.
pub const METRES_BELOW_MM: f64 = 10.0;

/// Times of one image's estimates further apart than this (s) are
/// inconsistent, as `check_consistent_timings` judges.
const TIME_TOLERANCE_S: f64 = 0.001;

/// A kind of problem of a results file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ProblemKind {
    /// The name is not `METHOD_DATASET-SPLIT[...].csv` of this dataset.
    FileName,
    /// The first line is not the header.
    Header,
    /// The file has no estimates.
    Empty,
    /// A row without seven fields, or a CSV fault.
    Fields,
    /// A field that is not a number (or not a non-negative integer).
    Number,
    /// A pose that is not finite, a reflection, or far from a rotation.
    Pose,
    /// A rotation a little off orthonormal (within the reader's tolerance).
    NotOrthonormal,
    /// A translation near the camera, as if in metres.
    Metres,
    /// Estimates of one image with different times.
    Timing,
    /// An object the dataset does not have.
    UnknownObject,
    /// An image the dataset does not have.
    UnknownImage,
    /// An image of the dataset that is no target: it is not scored.
    NotTarget,
    /// More estimates in an image than the detection task keeps.
    OverLimit,
    /// A row repeating an earlier one.
    Repeated,
}

impl ProblemKind {
    /// The kind in words, as counts print it.
    pub fn name(self) -> &'static str {
        match self {
            ProblemKind::FileName => "file name",
            ProblemKind::Header => "header",
            ProblemKind::Empty => "no estimates",
            ProblemKind::Fields => "not seven fields",
            ProblemKind::Number => "not a number",
            ProblemKind::Pose => "not a pose",
            ProblemKind::NotOrthonormal => "rotation not orthonormal",
            ProblemKind::Metres => "translation in metres?",
            ProblemKind::Timing => "times differ in an image",
            ProblemKind::UnknownObject => "object not in the dataset",
            ProblemKind::UnknownImage => "image not in the dataset",
            ProblemKind::NotTarget => "image not a target",
            ProblemKind::OverLimit => "over the per-image limit",
            ProblemKind::Repeated => "repeated row",
        }
    }

    /// Whether the file cannot be scored with it: the toolkit or
    /// posebench's reader refuses it. The other kinds are scored, though
    /// likely wrong.
    pub fn stops_scoring(self) -> bool {
        matches!(
            self,
            ProblemKind::Header
                | ProblemKind::Empty
                | ProblemKind::Fields
                | ProblemKind::Number
                | ProblemKind::Pose
                | ProblemKind::Timing
        )
    }
}

/// One problem: its line of the file (none for the file name, or an image
/// as a whole), its kind, and what is wrong.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// The line (1 is the header).
    pub line: Option<u64>,
    /// The kind.
    pub kind: ProblemKind,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self.line {
            Some(line) => write!(f, "line {line}: {}", self.message),
            None => write!(f, "{}", self.message),
        }
    }
}

/// What a results file is checked against.
pub struct CheckScope<'a> {
    /// The dataset the estimates are of.
    pub dataset: &'a Dataset,
    /// The images scored, and the file naming them (for messages).
    pub target_images: &'a BTreeSet<ImageId>,
    /// The target file's name, for messages.
    pub targets_name: &'a str,
    /// The most estimates per image that are scored (detection), if any.
    pub per_image_limit: Option<usize>,
}

/// The outcome of checking a results file.
#[derive(Clone, Debug, PartialEq)]
pub struct ResultsCheck {
    /// The file.
    pub path: PathBuf,
    /// Rows after the header.
    pub rows: usize,
    /// Distinct images of the rows that parsed.
    pub images: usize,
    /// Objects of the rows that parsed.
    pub objects: BTreeSet<u32>,
    /// Whether every row gives a time (none is -1).
    pub times_given: bool,
    /// Every problem, in the order of the file.
    pub problems: Vec<Problem>,
}

impl ResultsCheck {
    /// Whether the file has no problem.
    pub fn is_good(&self) -> bool {
        self.problems.is_empty()
    }

    /// Problems per kind.
    pub fn counts(&self) -> BTreeMap<ProblemKind, usize> {
        count_kinds(&self.problems)
    }

    /// `1 problem`, `3 problems`.
    pub fn problem_count(&self) -> String {
        problem_count(self.problems.len())
    }

    /// The counts per kind in one line: `3 not a number, 1 repeated row`.
    pub fn counts_line(&self) -> String {
        counts_line(&self.problems)
    }

    /// The report as `check-results` prints it: a summary line when the
    /// file is good; else at most `max_problems` problems, a line counting
    /// the rest, and the counts per kind.
    pub fn report(&self, max_problems: usize) -> Vec<String> {
        let objects: Vec<String> = self.objects.iter().map(u32::to_string).collect();
        let times = if self.times_given {
            "times given"
        } else {
            "times not given (-1)"
        };
        let what = format!(
            "{} estimates, {} images, objects {}, {times}",
            self.rows,
            self.images,
            if objects.is_empty() {
                "none".to_string()
            } else {
                objects.join(" ")
            }
        );
        if self.is_good() {
            return vec![format!("{}: good: {what}", self.path.display())];
        }
        let mut lines: Vec<String> = (self.problems.iter().take(max_problems))
            .map(|p| format!("{}: {p}", self.path.display()))
            .collect();
        if self.problems.len() > max_problems {
            lines.push(format!(
                "... and {} more problems",
                self.problems.len() - max_problems
            ));
        }
        lines.push(format!(
            "{} ({}) in {what}",
            self.problem_count(),
            self.counts_line()
        ));
        lines
    }
}

/// Problems per kind of `problems`.
fn count_kinds<'a>(
    problems: impl IntoIterator<Item = &'a Problem>,
) -> BTreeMap<ProblemKind, usize> {
    let mut counts = BTreeMap::new();
    for p in problems {
        *counts.entry(p.kind).or_insert(0) += 1;
    }
    counts
}

/// `1 problem`, `3 problems`.
pub fn problem_count(n: usize) -> String {
    match n {
        1 => "1 problem".to_string(),
        n => format!("{n} problems"),
    }
}

/// The counts per kind of `problems` in one line: `3 not a number, 1
/// repeated row`.
pub fn counts_line<'a>(problems: impl IntoIterator<Item = &'a Problem>) -> String {
    let counts: Vec<String> = (count_kinds(problems).iter())
        .map(|(kind, n)| format!("{n} {}", kind.name()))
        .collect();
    counts.join(", ")
}

/// Checks the results file `path` against `scope`. An error only when the
/// file cannot be read; every problem of its content is in the check.
pub fn check_results(path: &Path, scope: &CheckScope) -> Result<ResultsCheck> {
    let bytes = std::fs::read(path).map_err(|e| Error::read(path, e))?;
    Ok(check_results_bytes(path, &bytes, scope))
}

/// [`check_results`] of a file's bytes (`path` names it).
pub fn check_results_bytes(path: &Path, bytes: &[u8], scope: &CheckScope) -> ResultsCheck {
    check_and_parse(path, bytes, scope, false).0
}

/// [`check_results`], and the estimates of the rows that parse (repeated
/// ones included, in file order): the file read once where a run scores
/// what it checked.
pub fn check_and_parse_results(
    path: &Path,
    scope: &CheckScope,
) -> Result<(ResultsCheck, Vec<Estimate>)> {
    let bytes = std::fs::read(path).map_err(|e| Error::read(path, e))?;
    Ok(check_and_parse(path, &bytes, scope, true))
}

/// The check of `bytes` and, with `keep_estimates`, the estimates parsed.
fn check_and_parse(
    path: &Path,
    bytes: &[u8],
    scope: &CheckScope,
    keep_estimates: bool,
) -> (ResultsCheck, Vec<Estimate>) {
    let ground_truth_defect = (scope.dataset.images.values())
        .flat_map(|image| image.instances.iter())
        .map(|gt| orthonormal_defect(&gt.pose.rotation))
        .fold(0.0, f64::max);
    let mut checker = Checker {
        scope,
        orthonormal_reported: ORTHONORMAL_REPORTED.max(GROUND_TRUTH_MARGIN * ground_truth_defect),
        problems: Vec::new(),
        first_seen: HashMap::new(),
        image_time: HashMap::new(),
        image_rows: BTreeMap::new(),
        objects: BTreeSet::new(),
        times_given: true,
        estimates: Vec::new(),
        keep_estimates,
    };
    checker.file_name(path);
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(bytes);
    match reader.headers() {
        Ok(header) if header.iter().eq(HEADER.iter().copied()) => {}
        Ok(header) => checker.push(
            Some(1),
            ProblemKind::Header,
            format!(
                "the header is '{}', expected '{}'",
                header.iter().collect::<Vec<_>>().join(","),
                HEADER.join(",")
            ),
        ),
        Err(e) => checker.push(
            Some(1),
            ProblemKind::Header,
            format!("malformed CSV header: {}", csv_error_kind(&e)),
        ),
    }
    let mut rows = 0;
    for record in reader.records() {
        rows += 1;
        match record {
            Ok(record) => checker.row(&record),
            Err(e) => {
                let line = e.position().map(|p| p.line());
                checker.push(
                    line,
                    ProblemKind::Fields,
                    format!("malformed CSV row: {}", csv_error_kind(&e)),
                );
            }
        }
    }
    if rows == 0 {
        checker.push(None, ProblemKind::Empty, "the file has no estimates".into());
    }
    checker.per_image_limit();
    checker.problems.sort_by_key(|p| p.line.unwrap_or(0));
    let check = ResultsCheck {
        path: path.to_path_buf(),
        rows,
        images: checker.image_rows.len(),
        objects: checker.objects,
        times_given: checker.times_given,
        problems: checker.problems,
    };
    (check, checker.estimates)
}

/// `max |R Rᵀ - I|`.
fn orthonormal_defect(rotation: &Matrix3) -> f64 {
    (rotation * rotation.transpose() - Matrix3::identity()).amax()
}

/// The state of a check as it reads the rows.
struct Checker<'a> {
    scope: &'a CheckScope<'a>,
    /// The defect above which a rotation is reported.
    orthonormal_reported: f64,
    problems: Vec<Problem>,
    /// Each row's fingerprint and the line it was first seen on.
    first_seen: HashMap<u128, u64>,
    /// Each image's time and the line that gave it.
    image_time: HashMap<ImageId, (f64, u64)>,
    /// Each image's rows and its first line.
    image_rows: BTreeMap<ImageId, (usize, u64)>,
    objects: BTreeSet<u32>,
    times_given: bool,
    /// The estimates of the rows that parsed, when kept.
    estimates: Vec<Estimate>,
    keep_estimates: bool,
}

impl Checker<'_> {
    fn push(&mut self, line: Option<u64>, kind: ProblemKind, message: String) {
        self.problems.push(Problem {
            line,
            kind,
            message,
        });
    }

    /// The toolkit's name rule (`inout.parse_result_filename`):
    /// `METHOD_DATASET-SPLIT[-TYPE][_ID].csv`, of this dataset and split.
    fn file_name(&mut self, path: &Path) {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let stem = name.split('.').next().unwrap_or_default();
        let mut parts = stem.split('_');
        let method = parts.next().unwrap_or_default();
        let dataset_split = parts.next().and_then(|p| {
            let mut info = p.split('-');
            Some((info.next()?, info.next()?))
        });
        let dataset = self.scope.dataset;
        let (kind, split) = (dataset.kind.name(), dataset.split.name());
        let message = match dataset_split {
            _ if method.is_empty() => Some("has no method name".to_string()),
            None => Some("does not read as METHOD_DATASET-SPLIT".to_string()),
            Some((d, s)) if d != kind || s != split => Some(format!(
                "names dataset '{d}' and split '{s}'; the dataset is {kind}, split {split}"
            )),
            Some(_) => None,
        };
        if let Some(message) = message {
            self.push(
                None,
                ProblemKind::FileName,
                format!(
                    "the file name '{name}' {message}: the toolkit reads the dataset and split \
                     from a name METHOD_{kind}-{split}.csv (METHOD without '_')"
                ),
            );
        }
    }

    fn row(&mut self, record: &csv::StringRecord) {
        let line = record.position().map_or(0, |p| p.line());
        if record.len() != HEADER.len() {
            self.push(
                Some(line),
                ProblemKind::Fields,
                format!("{} fields, expected {}", record.len(), HEADER.len()),
            );
            return;
        }
        let fingerprint = row_fingerprint(record);
        if let Some(&first) = self.first_seen.get(&fingerprint) {
            self.push(
                Some(line),
                ProblemKind::Repeated,
                format!("repeats line {first} (the same image, object, score and pose)"),
            );
        } else {
            self.first_seen.insert(fingerprint, line);
        }
        let estimate = match parse_row(record, line) {
            Ok(estimate) => estimate,
            Err(fault) => {
                let kind = if fault.pose {
                    ProblemKind::Pose
                } else {
                    ProblemKind::Number
                };
                self.push(Some(line), kind, fault.message);
                return;
            }
        };
        let pose = &estimate.pose;
        let defect = orthonormal_defect(&pose.rotation);
        if defect > self.orthonormal_reported {
            self.push(
                Some(line),
                ProblemKind::NotOrthonormal,
                format!(
                    "R is off orthonormal by max |R R^T - I| = {defect:.2e}, more than the \
                     dataset's ground truth with a margin ({:.2e}); errors are computed with R \
                     as written",
                    self.orthonormal_reported
                ),
            );
        }
        let distance = pose.translation.norm();
        if distance < METRES_BELOW_MM {
            self.push(
                Some(line),
                ProblemKind::Metres,
                format!(
                    "t is {distance:.3} mm from the camera: it looks like metres (BOP results \
                     are in millimetres)"
                ),
            );
        }
        let image = estimate.image;
        let dataset = self.scope.dataset;
        if !dataset.objects.contains_key(&estimate.obj_id) {
            let known: Vec<String> = dataset.objects.keys().map(u32::to_string).collect();
            self.push(
                Some(line),
                ProblemKind::UnknownObject,
                format!(
                    "object {} is not in the dataset (objects {})",
                    estimate.obj_id,
                    known.join(" ")
                ),
            );
        }
        if !dataset.images.contains_key(&image) {
            let scene_known = (dataset.images.keys()).any(|id| id.scene_id == image.scene_id);
            let message = if scene_known {
                format!(
                    "scene {} image {} is not in the dataset",
                    image.scene_id, image.im_id
                )
            } else {
                let scenes: BTreeSet<u32> = dataset.images.keys().map(|id| id.scene_id).collect();
                let scenes: Vec<String> = scenes.iter().map(u32::to_string).collect();
                format!(
                    "scene {} image {} is not in the dataset: its scenes (those kept) are {}",
                    image.scene_id,
                    image.im_id,
                    scenes.join(" ")
                )
            };
            self.push(Some(line), ProblemKind::UnknownImage, message);
        } else if !self.scope.target_images.contains(&image) {
            self.push(
                Some(line),
                ProblemKind::NotTarget,
                format!(
                    "scene {} image {} is not in {}: it is not scored",
                    image.scene_id, image.im_id, self.scope.targets_name
                ),
            );
        }
        if estimate.time < 0.0 {
            self.times_given = false;
        } else {
            match self.image_time.get(&image) {
                Some(&(time, first)) if (time - estimate.time).abs() > TIME_TOLERANCE_S => {
                    let message = format!(
                        "time {} differs from {time} on line {first} for scene {} image {}: \
                         every estimate of an image gives the image's time (the toolkit \
                         refuses the file)",
                        estimate.time, image.scene_id, image.im_id
                    );
                    self.push(Some(line), ProblemKind::Timing, message);
                }
                Some(_) => {}
                None => {
                    self.image_time.insert(image, (estimate.time, line));
                }
            }
        }
        self.objects.insert(estimate.obj_id);
        self.image_rows.entry(image).or_insert((0, line)).0 += 1;
        if self.keep_estimates {
            self.estimates.push(estimate);
        }
    }

    /// One problem per image with more estimates than the limit.
    fn per_image_limit(&mut self) {
        let Some(limit) = self.scope.per_image_limit else {
            return;
        };
        let over: Vec<(ImageId, usize, u64)> = (self.image_rows.iter())
            .filter(|(_, (n, _))| *n > limit)
            .map(|(id, &(n, line))| (*id, n, line))
            .collect();
        for (image, n, line) in over {
            self.push(
                Some(line),
                ProblemKind::OverLimit,
                format!(
                    "scene {} image {} has {n} estimates: the {} with the lowest scores beyond \
                     the {limit} kept will be dropped",
                    image.scene_id,
                    image.im_id,
                    n - limit
                ),
            );
        }
    }
}
