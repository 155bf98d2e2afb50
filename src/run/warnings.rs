//! Warnings about results that are likely wrong for a reason the scores do
//! not show: a results file in metres, estimates of another dataset, depth
//! rendered instead of sensed. Each is one line; the command line prints it
//! on stderr and `summary.json` records it.

use crate::dataset::Dataset;
use crate::evaluation::Evaluation;
use crate::prepare::render_gt::RENDERED_DEPTH;

/// Fewest estimates of targets whose translations are judged.
const UNITS_MIN_ESTIMATES: usize = 10;

/// Below this share of its estimates a run "matched almost none".
const MATCHED_MIN_SHARE: f64 = 0.05;

/// The median of `values` (not empty).
fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// The warnings of a scored run on `dataset`.
pub fn run_warnings(evaluation: &Evaluation, dataset: &Dataset) -> Vec<String> {
    let mut warnings = Vec::new();
    let estimates: Vec<_> = evaluation
        .evaluated
        .iter()
        .filter(|e| !e.substitute)
        .collect();
    if estimates.len() >= UNITS_MIN_ESTIMATES {
        let estimated = median(
            estimates
                .iter()
                .map(|e| e.pose.translation.norm())
                .collect(),
        );
        let truth = median(
            estimates
                .iter()
                .flat_map(|e| {
                    let image = &dataset.images[&e.image];
                    e.errors
                        .iter()
                        .map(|(gt_id, _)| image.instances[*gt_id].pose.translation.norm())
                })
                .collect(),
        );
        if estimated < truth / 100.0 {
            warnings.push(format!(
                "the estimates' translations look like metres: their median distance from the \
                 camera is {estimated:.3}, the ground truth's {truth:.1} mm (BOP results files are \
                 in millimetres)"
            ));
        }
    }
    let read = evaluation.estimates_read;
    if read > 0 && (estimates.len() as f64) < MATCHED_MIN_SHARE * read as f64 {
        warnings.push(format!(
            "only {} of the {read} estimates are of a target (scene, image and object) of the \
             dataset: are they estimates of this dataset and its test split?",
            estimates.len()
        ));
    }
    if let Some(p) = &dataset.provenance
        && p.depth == RENDERED_DEPTH
    {
        warnings.push(format!(
            "the dataset's depth is {RENDERED_DEPTH}, not sensed: depth-based scores (VSD) and \
             methods do better on it than on a camera's depth"
        ));
    }
    warnings
}
