//! `targets.csv`: one row per target (valid ground truth), its value under
//! each criterion; the format is [`crate::run_dir`]'s.

use super::{RunContext, RunReport};
use crate::error::{Error, Result};
use crate::evaluation::CRITERIA;
use crate::run_dir::{TARGETS_FILE, TargetIds, targets_header, write_target_row};

/// The per-target outcome table.
pub struct TargetsCsv;

impl RunReport for TargetsCsv {
    fn file_name(&self) -> &'static str {
        TARGETS_FILE
    }

    fn render(&self, run: &RunContext) -> Result<Vec<u8>> {
        let ev = run.evaluation;
        let columns: Vec<&[f64]> = CRITERIA
            .iter()
            .map(|c| {
                ev.target_values
                    .get(c.name())
                    .map(Vec::as_slice)
                    .ok_or_else(|| Error::Internal(format!("no target values of {}", c.name())))
            })
            .collect::<Result<_>>()?;
        let mut out = targets_header();
        let mut values = vec![0.0; columns.len()];
        for (i, t) in ev.target_list.iter().enumerate() {
            let visib = run.dataset.images[&t.image].instances[t.gt_id].visib_fract;
            for (value, column) in values.iter_mut().zip(&columns) {
                *value = column[i];
            }
            let ids = TargetIds {
                scene_id: t.image.scene_id,
                im_id: t.image.im_id,
                obj_id: t.obj_id,
                gt_id: t.gt_id,
            };
            write_target_row(&mut out, ids, visib, &values);
        }
        Ok(out.into_bytes())
    }
}
