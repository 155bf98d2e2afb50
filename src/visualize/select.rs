//! Which targets to draw, and the estimate a run scored for each.
//!
//! A run's `targets.csv` gives each target's ADD(-S) error (`auc_ad`, mm,
//! of the estimate matched to it) and outcome (`ad`); its `errors.csv` the
//! pairs of estimates and ground truths with their scores and ADD(-S)
//! errors; its poses file the poses. The estimate shown for a target is the
//! one whose pair has the target's error, found by the pair's score among
//! the estimates of the target's object in its image (the first in file
//! order when scores tie); for a target without a matched estimate, the
//! pair of highest score, or none.

use std::collections::HashMap;
use std::path::Path;

use crate::dataset::ImageId;
use crate::error::{Error, Result};
use crate::estimates::open_bop_results;
use crate::math::Pose;
use crate::run_dir::read_errors;

/// Targets drawn per object when a selection does not say.
pub const DEFAULT_COUNT: usize = 5;

/// Which targets of an object to draw, by their ADD(-S) / diameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Selection {
    /// The `n` largest errors (targets without an estimate first).
    Worst(usize),
    /// The `n` smallest errors.
    Best(usize),
    /// The `n` errors around the median.
    Median(usize),
    /// Every target in file order, or the first `n`.
    All(Option<usize>),
}

impl Selection {
    /// Parses `worst`, `best`, `median` (each with an optional `:N`, default
    /// `DEFAULT_COUNT`), `all` or `all:N`.
    pub fn parse(s: &str) -> std::result::Result<Selection, String> {
        let (word, count) = match s.split_once(':') {
            Some((w, n)) => {
                let n: usize = n
                    .parse()
                    .ok()
                    .filter(|&n| n > 0)
                    .ok_or_else(|| format!("'{n}' in '{s}' is not a count of 1 or more"))?;
                (w, Some(n))
            }
            None => (s, None),
        };
        let n = count.unwrap_or(DEFAULT_COUNT);
        match word {
            "worst" => Ok(Selection::Worst(n)),
            "best" => Ok(Selection::Best(n)),
            "median" => Ok(Selection::Median(n)),
            "all" => Ok(Selection::All(count)),
            _ => Err(format!(
                "'{s}' is not a selection: worst, best, median (each with :N) or all (or all:N)"
            )),
        }
    }

    /// The selection as it is written (`worst:5`, `all`).
    pub fn name(&self) -> String {
        match self {
            Selection::Worst(n) => format!("worst:{n}"),
            Selection::Best(n) => format!("best:{n}"),
            Selection::Median(n) => format!("median:{n}"),
            Selection::All(Some(n)) => format!("all:{n}"),
            Selection::All(None) => "all".to_string(),
        }
    }

    /// The indices of the picked `values` (each a target's ADD(-S) /
    /// diameter, infinite without an estimate), in drawing order: worst
    /// first, best first, the median ones in increasing order, all in the
    /// given order. Ties keep the given order.
    pub fn pick(&self, values: &[f64]) -> Vec<usize> {
        let mut ascending: Vec<usize> = (0..values.len()).collect();
        ascending.sort_by(|&a, &b| values[a].total_cmp(&values[b]).then(a.cmp(&b)));
        match *self {
            Selection::Worst(n) => {
                let mut descending: Vec<usize> = (0..values.len()).collect();
                descending.sort_by(|&a, &b| values[b].total_cmp(&values[a]).then(a.cmp(&b)));
                descending.truncate(n);
                descending
            }
            Selection::Best(n) => ascending.into_iter().take(n).collect(),
            Selection::Median(n) => {
                let n = n.min(values.len());
                let start = (values.len() - n) / 2;
                ascending[start..start + n].to_vec()
            }
            Selection::All(n) => (0..values.len().min(n.unwrap_or(usize::MAX))).collect(),
        }
    }
}

/// A target as a run scored it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShownTarget {
    /// The image.
    pub image: ImageId,
    /// The object.
    pub obj_id: u32,
    /// The ground-truth instance.
    pub gt_id: usize,
    /// Its visible fraction, where the run recorded it.
    pub visib_fract: Option<f64>,
    /// The ADD(-S) error (mm) of the estimate matched to it; infinite when none is.
    pub error_mm: f64,
    /// The object's diameter (mm) under the run's protocol.
    pub diameter: f64,
    /// Whether the run counts it correct under ADD(-S).
    pub passed: bool,
}

impl ShownTarget {
    /// ADD(-S) / diameter (infinite without a matched estimate).
    pub fn fraction(&self) -> f64 {
        self.error_mm / self.diameter
    }
}

/// A pair's `(scene, image, object, gt_id)`.
type PairKey = (u32, u32, u32, usize);

/// The estimates of a run, found by the pairs it scored.
#[derive(Debug, Default)]
pub struct EstimateFinder {
    /// `(score, ADD(-S) mm)` of each pair, by `(scene, image, object, gt_id)`.
    pairs: HashMap<PairKey, Vec<(f64, f64)>>,
    /// `(score, pose)` of each estimate in file order, by `(scene, image, object)`.
    poses: HashMap<(u32, u32, u32), Vec<(f64, Pose)>>,
}

impl EstimateFinder {
    /// Reads a run's `errors.csv` and its poses file (a BOP results CSV).
    pub fn read(errors_csv: &Path, poses_csv: &Path) -> Result<EstimateFinder> {
        let mut finder = EstimateFinder::default();
        for row in read_errors(errors_csv)? {
            // The identity pose a miss rule scores has no estimate.
            let Some(score) = row.est_score else {
                continue;
            };
            let error = row
                .error("ad_mm")
                .ok_or_else(|| Error::Internal("errors.csv has no column ad_mm".into()))?;
            let ids = row.ids;
            finder
                .pairs
                .entry((ids.scene_id, ids.im_id, ids.obj_id, ids.gt_id))
                .or_default()
                .push((score, error));
        }
        for estimate in open_bop_results(poses_csv)? {
            let e = estimate?;
            finder
                .poses
                .entry((e.image.scene_id, e.image.im_id, e.obj_id))
                .or_default()
                .push((e.score, e.pose));
        }
        Ok(finder)
    }

    /// The pose of the estimate the run scored for `target`, `None` when
    /// it has none.
    pub fn estimate_of(&self, target: &ShownTarget) -> Option<Pose> {
        let (scene, im) = (target.image.scene_id, target.image.im_id);
        let pairs = self.pairs.get(&(scene, im, target.obj_id, target.gt_id))?;
        let matched = pairs
            .iter()
            .find(|(_, e)| target.error_mm.is_finite() && *e == target.error_mm)
            .or_else(|| pairs.iter().max_by(|a, b| a.0.total_cmp(&b.0)))?;
        self.poses
            .get(&(scene, im, target.obj_id))?
            .iter()
            .find(|(score, _)| *score == matched.0)
            .map(|(_, pose)| *pose)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selections_parse_and_pick_in_drawing_order() {
        let values = [0.3, f64::INFINITY, 0.05, 0.3, 0.01, 0.2];
        assert_eq!(Selection::parse("worst:2").unwrap().pick(&values), [1, 0]);
        assert_eq!(Selection::parse("worst").unwrap(), Selection::Worst(5));
        assert_eq!(Selection::parse("best:3").unwrap().pick(&values), [4, 2, 5]);
        assert_eq!(Selection::parse("median:2").unwrap().pick(&values), [5, 0]);
        assert_eq!(Selection::parse("all").unwrap().pick(&values).len(), 6);
        assert_eq!(Selection::parse("all:2").unwrap().pick(&values), [0, 1]);
        assert_eq!(Selection::parse("median:9").unwrap().pick(&values).len(), 6);
        for bad in ["worse", "worst:0", "best:x", "all:"] {
            assert!(Selection::parse(bad).is_err(), "{bad}");
        }
        assert_eq!(Selection::parse("all:7").unwrap().name(), "all:7");
    }
}
