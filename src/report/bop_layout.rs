//! The BOP toolkit's files of a run (`run-eval --bop-layout`), so that the
//! toolkit's scripts, and the scripts kept around them, read posebench's
//! results: per error type `RESULT/error=TYPE_ntop=-1/errors_SCENE.json` (for
//! VSD one folder per tau, `error=vsd_ntop=-1_delta=15.000_tau=0.050`), and
//! `RESULT/scores_bop19.json`, where `RESULT` is the results file's name
//! (`METHOD_DATASET-SPLIT...`, as the toolkit parses it).
//!
//! The files are written as the toolkit's `inout.save_json` writes them: a
//! list with one entry per line, keys sorted, floats as Python writes them
//! (`Infinity` where the toolkit skips a computation); the entries by
//! image, object and score (the toolkit writes an image's objects in its
//! targets file's order; its scripts read the entries by their ids). An entry is an
//! estimate (`est_id`: its index among the estimates of its object in its
//! image, in file order; `score`) with its error against every ground truth
//! of its object in the image (`errors`, a list of one value; `rete` has
//! two) and their visible fractions.

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use super::RunContext;
use crate::error::{Error, Result};
use crate::estimates::BopResults;
use crate::evaluation::errors::{ErrorSet, EvaluatedEstimate};
use crate::metrics::vsd::{VSD_DELTA_MM, bop19_vsd_taus};

/// `n_top` of the BOP'19 evaluation: as many estimates per object and image
/// as the target has instances.
const N_TOP: i32 = -1;

/// How an error type reads a pair's errors: the values of its list.
type ErrorValues = Box<dyn Fn(&ErrorSet) -> Vec<f64>>;

/// An error type of the toolkit and how it reads a pair's errors.
type ErrorType = (&'static str, fn(&ErrorSet) -> Vec<f64>);

/// The error types written.
const ERROR_TYPES: &[ErrorType] = &[
    ("ad", |e| vec![e.ad]),
    ("add", |e| vec![e.add]),
    ("adi", |e| vec![e.adds]),
    ("mssd", |e| vec![e.mssd]),
    ("mspd", |e| vec![e.mspd]),
    ("proj", |e| vec![e.proj]),
    ("re", |e| vec![e.re]),
    ("te", |e| vec![e.te]),
    ("rete", |e| vec![e.re, e.te]),
];

/// A float as Python's `repr` (and so `json.dumps`) writes it: the shortest
/// form that reads back, `1e-05` style below 1e-4 and from 1e16 on,
/// `Infinity`, `-Infinity`, `NaN`.
pub fn python_float(x: f64) -> String {
    if x.is_nan() {
        return "NaN".to_string();
    }
    if x.is_infinite() {
        return if x > 0.0 { "Infinity" } else { "-Infinity" }.to_string();
    }
    let a = x.abs();
    if a != 0.0 && !(1e-4..1e16).contains(&a) {
        let s = format!("{x:e}");
        let (mantissa, exponent) = s.split_once('e').unwrap_or((&s, "0"));
        let (sign, digits) = match exponent.strip_prefix('-') {
            Some(d) => ('-', d),
            None => ('+', exponent),
        };
        return format!("{mantissa}e{sign}{digits:0>2}");
    }
    let s = x.to_string();
    if s.contains('.') { s } else { format!("{s}.0") }
}

/// What the results file gives beside the estimates: each estimate's index
/// among those of its object in its image (by file line), and each image's time.
struct ResultsFacts {
    est_ids: HashMap<u64, usize>,
    average_time: f64,
}

fn results_facts(path: &Path, bytes: &[u8]) -> Result<ResultsFacts> {
    let mut counts: HashMap<(u32, u32, u32), usize> = HashMap::new();
    let mut est_ids = HashMap::new();
    let mut times: BTreeMap<(u32, u32), f64> = BTreeMap::new();
    let mut times_known = true;
    for estimate in BopResults::new(path, Cursor::new(bytes))? {
        let e = estimate?;
        let n = counts
            .entry((e.image.scene_id, e.image.im_id, e.obj_id))
            .or_default();
        est_ids.insert(e.line, *n);
        *n += 1;
        if e.time < 0.0 {
            times_known = false;
        }
        let time = *times
            .entry((e.image.scene_id, e.image.im_id))
            .or_insert(e.time);
        if times_known && (time - e.time).abs() > 0.001 {
            return Err(Error::data(
                path,
                format!(
                    "line {}: scene {} image {} has the time {} here and {time} on an earlier line \
                     (the BOP toolkit needs one time per image)",
                    e.line, e.image.scene_id, e.image.im_id, e.time
                ),
            ));
        }
    }
    let average_time = if times_known && !times.is_empty() {
        times.values().sum::<f64>() / times.len() as f64
    } else {
        -1.0
    };
    Ok(ResultsFacts {
        est_ids,
        average_time,
    })
}

/// The name the toolkit gives the results of `path`: its stem when it
/// reads as `METHOD_DATASET-SPLIT[_...]`, else `posebench_DATASET-SPLIT`.
pub fn result_name(path: &Path, dataset: &str, split: &str) -> String {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut parts = stem.split('_');
    let named = matches!(
        (parts.next(), parts.next().and_then(|p| p.split_once('-'))),
        (Some(method), Some((d, s))) if !method.is_empty() && !d.is_empty() && !s.is_empty()
    );
    if named {
        stem
    } else {
        format!("posebench_{dataset}-{split}")
    }
}

/// One line of an error file.
fn entry(
    e: &EvaluatedEstimate,
    est_id: usize,
    visib: &[Option<f64>],
    errors: impl Fn(&ErrorSet) -> Vec<f64>,
) -> String {
    // `json.dumps(sort_keys=True)` sorts the toolkit's integer keys as
    // numbers (2 before 10), and `e.errors` is by `gt_id`.
    let gts: Vec<(String, &ErrorSet)> = e.errors.iter().map(|(g, s)| (g.to_string(), s)).collect();
    let errors_json: Vec<String> = gts
        .iter()
        .map(|(g, s)| {
            let values: Vec<String> = errors(s).into_iter().map(python_float).collect();
            format!("\"{g}\": [{}]", values.join(", "))
        })
        .collect();
    let visib_json: Vec<String> = gts
        .iter()
        .map(|(g, _)| {
            let v = g
                .parse::<usize>()
                .ok()
                .and_then(|i| visib.get(i).copied().flatten());
            format!(
                "\"{g}\": {}",
                v.map_or_else(|| "null".to_string(), python_float)
            )
        })
        .collect();
    format!(
        "{{\"errors\": {{{}}}, \"est_id\": {est_id}, \"gt_visib_fracts\": {{{}}}, \"im_id\": {}, \"obj_id\": {}, \"scene_id\": {}, \"score\": {}}}",
        errors_json.join(", "),
        visib_json.join(", "),
        e.image.im_id,
        e.obj_id,
        e.image.scene_id,
        python_float(e.score)
    )
}

/// A list of entries as the toolkit's `save_json` writes it.
fn json_list(lines: &[String]) -> Vec<u8> {
    let mut out = String::from("[\n");
    for (i, line) in lines.iter().enumerate() {
        out.push_str("  ");
        out.push_str(line);
        if i + 1 < lines.len() {
            out.push(',');
        }
        out.push('\n');
    }
    out.push(']');
    out.into_bytes()
}

/// The toolkit's files of `run`, paths relative to the run directory;
/// `results` is the results file the estimates came from (its path, for
/// the name and errors, and its bytes).
pub fn bop_layout_files(
    run: &RunContext,
    results_path: &Path,
    results: &[u8],
) -> Result<Vec<(PathBuf, Vec<u8>)>> {
    let ev = run.evaluation;
    let facts = results_facts(results_path, results)?;
    let name = result_name(
        results_path,
        run.dataset.kind.name(),
        run.dataset.split.name(),
    );
    // The estimates in the toolkit's order: scene, image, object, then by
    // score (highest first); est_id from the file, or (for estimates the
    // method made in memory) their order.
    let mut estimates: Vec<(&EvaluatedEstimate, usize)> = Vec::new();
    let mut order: HashMap<(u32, u32, u32), usize> = HashMap::new();
    for e in ev.evaluated.iter().filter(|e| !e.substitute) {
        let n = order
            .entry((e.image.scene_id, e.image.im_id, e.obj_id))
            .or_default();
        let est_id = facts.est_ids.get(&e.line).copied().unwrap_or(*n);
        *n += 1;
        estimates.push((e, est_id));
    }
    estimates.sort_by(|(a, ia), (b, ib)| {
        (a.image, a.obj_id)
            .cmp(&(b.image, b.obj_id))
            .then(b.score.total_cmp(&a.score))
            .then(ia.cmp(ib))
    });
    let visib = |e: &EvaluatedEstimate| -> Vec<Option<f64>> {
        run.dataset.images[&e.image]
            .instances
            .iter()
            .map(|i| i.visib_fract)
            .collect()
    };
    let mut kinds: Vec<(String, ErrorValues)> = ERROR_TYPES
        .iter()
        .map(|&(t, f)| {
            (
                format!("error={t}_ntop={N_TOP}"),
                Box::new(f) as ErrorValues,
            )
        })
        .collect();
    let has_vsd = estimates
        .iter()
        .all(|(e, _)| e.errors.iter().all(|(_, s)| s.vsd.is_some()));
    if has_vsd && !estimates.is_empty() {
        for (k, tau) in bop19_vsd_taus().into_iter().enumerate() {
            kinds.push((
                format!("error=vsd_ntop={N_TOP}_delta={VSD_DELTA_MM:.3}_tau={tau:.3}"),
                Box::new(move |s: &ErrorSet| vec![s.vsd.map_or(f64::NAN, |v| v[k])]),
            ));
        }
    }
    let mut files = Vec::new();
    for (folder, errors) in &kinds {
        let mut by_scene: BTreeMap<u32, Vec<String>> = BTreeMap::new();
        for (e, est_id) in &estimates {
            by_scene.entry(e.image.scene_id).or_default().push(entry(
                e,
                *est_id,
                &visib(e),
                errors,
            ));
        }
        for (scene, lines) in by_scene {
            let path = PathBuf::from(&name)
                .join(folder)
                .join(format!("errors_{scene:06}.json"));
            files.push((path, json_list(&lines)));
        }
    }
    let mut scores = String::from("{\n");
    let value = |v: Option<f64>| v.map_or_else(|| "null".to_string(), python_float);
    let entries = [
        ("bop19_average_recall", value(ev.ar_bop())),
        ("bop19_average_recall_mspd", value(Some(ev.ar_mspd))),
        ("bop19_average_recall_mssd", value(Some(ev.ar_mssd))),
        ("bop19_average_recall_vsd", value(ev.ar_vsd)),
        (
            "bop19_average_time_per_image",
            python_float(facts.average_time),
        ),
    ];
    for (i, (key, v)) in entries.iter().enumerate() {
        let _ = write!(scores, "  \"{key}\": {v}");
        scores.push_str(if i + 1 < entries.len() { ",\n" } else { "\n" });
    }
    scores.push('}');
    files.push((
        PathBuf::from(&name).join("scores_bop19.json"),
        scores.into_bytes(),
    ));
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_are_written_as_python_writes_them() {
        for (x, s) in [
            (1.0, "1.0"),
            (0.27548468112945557, "0.27548468112945557"),
            (1e-5, "1e-05"),
            (0.0001, "0.0001"),
            (1.5e-7, "1.5e-07"),
            (1e16, "1e+16"),
            (123456.0, "123456.0"),
            (0.0, "0.0"),
            (-2.5, "-2.5"),
            (f64::INFINITY, "Infinity"),
        ] {
            assert_eq!(python_float(x), s, "{x}");
        }
    }

    #[test]
    fn result_names_follow_the_toolkits_pattern() {
        assert_eq!(
            result_name(Path::new("a/cnos-x_lmo-test_16ab.csv"), "lmo", "test"),
            "cnos-x_lmo-test_16ab"
        );
        assert_eq!(
            result_name(Path::new("poses.csv"), "lm", "test"),
            "posebench_lm-test"
        );
        assert_eq!(
            result_name(Path::new("my_results.csv"), "lm", "test"),
            "posebench_lm-test"
        );
    }
}
