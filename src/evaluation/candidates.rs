//! The estimates that scoring keeps ([`Candidates`]): for each target, its
//! `inst_count` highest-scoring estimates, read in one pass.

use std::collections::BTreeMap;
use std::path::Path;

use crate::dataset::{Dataset, ImageId};
use crate::error::{Error, Result};
use crate::estimates::Estimate;

/// The estimates that scoring keeps, read in one pass: for each target
/// (image, object), its `inst_count` highest-scoring estimates (ties keep
/// file order). Memory grows with the targets, not with the estimates.
#[derive(Clone, Debug, Default)]
pub struct Candidates {
    by_target: BTreeMap<(ImageId, u32), Vec<Estimate>>,
    /// Estimates read, kept or not.
    pub read: usize,
}

impl Candidates {
    /// Reads `estimates` (from `source`, named in errors) for the targets of
    /// `dataset`; an estimate of an object the dataset does not have is an
    /// error.
    pub fn collect(
        dataset: &Dataset,
        estimates: impl IntoIterator<Item = Result<Estimate>>,
        source: &Path,
    ) -> Result<Self> {
        Self::collect_for(dataset, &inst_counts(dataset), estimates, source)
    }

    /// [`Candidates::collect`] with the `inst_count` of each target given.
    pub(super) fn collect_for(
        dataset: &Dataset,
        wanted: &BTreeMap<(ImageId, u32), usize>,
        estimates: impl IntoIterator<Item = Result<Estimate>>,
        source: &Path,
    ) -> Result<Self> {
        let mut candidates = Candidates::default();
        for estimate in estimates {
            let e = estimate?;
            candidates.read += 1;
            if !dataset.objects.contains_key(&e.obj_id) {
                let known = dataset
                    .objects
                    .keys()
                    .map(u32::to_string)
                    .collect::<Vec<_>>()
                    .join(", ");
                return Err(Error::data(
                    source,
                    format!(
                        "line {}: object id {} is not in the dataset (its objects: {known})",
                        e.line, e.obj_id
                    ),
                ));
            }
            let key = (e.image, e.obj_id);
            if let Some(&keep) = wanted.get(&key) {
                let kept = candidates.by_target.entry(key).or_default();
                // After every estimate of an equal or higher score: ties keep file order.
                let at = kept.partition_point(|k| k.score >= e.score);
                if at < keep {
                    kept.insert(at, e);
                    kept.truncate(keep);
                }
            }
        }
        Ok(candidates)
    }

    /// The kept estimates of a target, by decreasing score.
    pub fn of_target(&self, image: ImageId, obj_id: u32) -> &[Estimate] {
        self.by_target
            .get(&(image, obj_id))
            .map_or(&[], Vec::as_slice)
    }
}

/// The `inst_count` of each target (image, object) of `dataset`.
pub(super) fn inst_counts(dataset: &Dataset) -> BTreeMap<(ImageId, u32), usize> {
    dataset
        .targets
        .iter()
        .map(|t| ((t.image, t.obj_id), t.inst_count as usize))
        .collect()
}
