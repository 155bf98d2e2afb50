//! BOP matching and recall (`pose_matching.py`, `score.py`,
//! `eval_calc_scores.py`, `eval_bop19_pose.py`).
//!
//! Per image and object, the evaluated estimates are taken in decreasing
//! score order (ties keep their order) and each is matched to the valid,
//! still unmatched ground truth whose error is lowest, provided every element
//! of the error is below its threshold (strictly). Recall is the number of
//! matched valid ground truths over the number of valid ground truths.

use std::collections::BTreeMap;

use super::numpy_mean;

/// The BOP'19 MSSD thresholds, as fractions of the diameter:
/// `np.arange(0.05, 0.51, 0.05)` (0.05, 0.1, ..., 0.5, with numpy's rounding).
pub fn bop19_mssd_thresholds() -> Vec<f64> {
    (0..10).map(|i| 0.05 + i as f64 * 0.05).collect()
}

/// The BOP'19 MSPD thresholds in pixels at an image width of 640
/// (`np.arange(5, 51, 5)`); errors are scaled by `640 / width` first.
pub fn bop19_mspd_thresholds() -> Vec<f64> {
    (1..=10).map(|i| 5.0 * i as f64).collect()
}

/// Greedily matches estimates to ground truths of one image and object.
///
/// `scores[e]` is estimate `e`'s confidence; `error(e, g)` its normalised
/// error to ground truth `g` (as many elements as `thresholds`); `valid[g]`
/// whether ground truth `g` may be matched. Returns, per estimate, the
/// matched ground truth.
pub fn greedy_match(
    scores: &[f64],
    valid: &[bool],
    thresholds: &[f64],
    error: impl Fn(usize, usize) -> [f64; 2],
) -> Vec<Option<usize>> {
    let mut result = vec![None; scores.len()];
    let mut taken = vec![false; valid.len()];
    greedy_match_ordered(
        &by_decreasing_score(scores),
        valid,
        &mut taken,
        thresholds,
        error,
        |e, g| result[e] = Some(g),
    );
    result
}

/// The estimates' indices in the order [`greedy_match`] takes them:
/// decreasing score, ties in index order.
pub fn by_decreasing_score(scores: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
    order
}

/// [`greedy_match`] with the estimates taken in `order` (from
/// [`by_decreasing_score`]), for a caller that matches one group under many
/// thresholds: `matched(e, g)` for each estimate `e` matched to ground
/// truth `g`. `taken` (one flag a ground truth) must be all false; the
/// matched ones are left set.
pub fn greedy_match_ordered(
    order: &[usize],
    valid: &[bool],
    taken: &mut [bool],
    thresholds: &[f64],
    error: impl Fn(usize, usize) -> [f64; 2],
    mut matched: impl FnMut(usize, usize),
) {
    for &e in order {
        let mut best = None;
        let mut best_error = [f64::INFINITY; 2];
        best_error[..thresholds.len()].copy_from_slice(thresholds);
        for g in 0..valid.len() {
            if !valid[g] || taken[g] {
                continue;
            }
            let err = error(e, g);
            if (0..thresholds.len()).all(|i| err[i] < best_error[i]) {
                best = Some(g);
                best_error = err;
            }
        }
        if let Some(g) = best {
            taken[g] = true;
            matched(e, g);
        }
    }
}

/// True positives and targets of one object.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    /// Matched valid ground truths.
    pub true_positives: u64,
    /// Valid ground truths (targets).
    pub targets: u64,
}

/// Recall per object, their unweighted mean, and the recall over all targets.
#[derive(Clone, Debug, PartialEq)]
pub struct Recall {
    /// Recall of each object that has targets.
    pub per_object: BTreeMap<u32, f64>,
    /// Unweighted mean of the per-object recalls (the papers' mean).
    pub mean_object: f64,
    /// True positives over targets, all objects together (frame-weighted).
    pub overall: f64,
    /// Counts per object.
    pub counts: BTreeMap<u32, Counts>,
}

impl Recall {
    /// Recall from counts per object (as `score.calc_localization_scores`).
    pub fn from_counts(counts: BTreeMap<u32, Counts>) -> Self {
        let ratio = |c: &Counts| {
            if c.targets == 0 {
                0.0
            } else {
                c.true_positives as f64 / c.targets as f64
            }
        };
        let per_object: BTreeMap<u32, f64> = counts.iter().map(|(&id, c)| (id, ratio(c))).collect();
        let values: Vec<f64> = per_object.values().copied().collect();
        let mean_object = if values.is_empty() {
            0.0
        } else {
            numpy_mean(&values)
        };
        let total = counts.values().fold(Counts::default(), |a, c| Counts {
            true_positives: a.true_positives + c.true_positives,
            targets: a.targets + c.targets,
        });
        Recall {
            per_object,
            mean_object,
            overall: ratio(&total),
            counts,
        }
    }
}

/// Average recall: the mean of the recalls over all targets at each threshold.
pub fn average_recall(recalls: &[Recall]) -> f64 {
    let overall: Vec<f64> = recalls.iter().map(|r| r.overall).collect();
    numpy_mean(&overall)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thresholds_are_numpys_arange_values() {
        let t = bop19_mssd_thresholds();
        assert_eq!(t.len(), 10);
        assert_eq!(t[0], 0.05);
        assert_eq!(t[2], 0.15000000000000002);
        assert_eq!(t[9], 0.5);
        assert_eq!(
            bop19_mspd_thresholds(),
            vec![5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0]
        );
    }

    #[test]
    fn higher_score_estimates_take_their_best_ground_truth_first() {
        // Two estimates, two ground truths; estimate 1 has the higher score
        // and the lower error to gt 0, so estimate 0 falls back to gt 1.
        let errors = [[0.05, 0.07], [0.01, 0.02]];
        let m = greedy_match(&[0.5, 0.9], &[true, true], &[0.1], |e, g| {
            [errors[e][g], 0.0]
        });
        assert_eq!(m, vec![Some(1), Some(0)]);
        // An invalid ground truth is never matched; errors at the threshold fail.
        let m = greedy_match(&[0.5, 0.9], &[true, false], &[0.05], |e, g| {
            [errors[e][g], 0.0]
        });
        assert_eq!(m, vec![None, Some(0)]);
    }

    #[test]
    fn ties_in_score_keep_the_input_order() {
        let m = greedy_match(&[0.7, 0.7], &[true], &[1.0], |_, _| [0.0, 0.0]);
        assert_eq!(m, vec![Some(0), None]);
    }

    #[test]
    fn every_error_element_must_be_below_its_threshold() {
        let m = greedy_match(&[1.0], &[true], &[5.0, 50.0], |_, _| [4.0, 60.0]);
        assert_eq!(m, vec![None]);
        let m = greedy_match(&[1.0], &[true], &[5.0, 50.0], |_, _| [4.0, 40.0]);
        assert_eq!(m, vec![Some(0)]);
    }

    #[test]
    fn recall_means_are_unweighted_over_objects_and_weighted_over_targets() {
        let counts = [
            (
                1,
                Counts {
                    true_positives: 1,
                    targets: 2,
                },
            ),
            (
                5,
                Counts {
                    true_positives: 3,
                    targets: 3,
                },
            ),
        ];
        let r = Recall::from_counts(counts.into());
        assert_eq!(r.per_object[&1], 0.5);
        assert_eq!(r.mean_object, 0.75);
        assert_eq!(r.overall, 0.8);
    }
}
