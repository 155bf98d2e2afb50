//! `errors.csv`: one row per evaluated estimate and ground-truth pair, one
//! column per error; the format is [`crate::run_dir`]'s.

use super::{RunContext, RunReport};
use crate::error::Result;
use crate::evaluation::errors::PAIR_ERRORS;
use crate::run_dir::{ERRORS_FILE, PairRow, TargetIds, errors_header};

/// The per-pair error table.
pub struct ErrorsCsv;

impl RunReport for ErrorsCsv {
    fn file_name(&self) -> &'static str {
        ERRORS_FILE
    }

    fn render(&self, run: &RunContext) -> Result<Vec<u8>> {
        let mut out = String::with_capacity(160 * (run.evaluation.evaluated.len() + 1));
        out.push_str(&errors_header());
        let mut row = PairRow {
            ids: TargetIds {
                scene_id: 0,
                im_id: 0,
                obj_id: 0,
                gt_id: 0,
            },
            est_score: None,
            visib_fract: None,
            diameter_mm: 0.0,
            errors: vec![0.0; PAIR_ERRORS.len()],
            vsd: None,
        };
        for est in &run.evaluation.evaluated {
            let image = &run.dataset.images[&est.image];
            row.diameter_mm = run.evaluation.models[&est.obj_id].diameter;
            // The identity pose scored for a missing estimate has no score.
            row.est_score = (!est.substitute).then_some(est.score);
            for (gt_id, e) in &est.errors {
                row.ids = TargetIds {
                    scene_id: est.image.scene_id,
                    im_id: est.image.im_id,
                    obj_id: est.obj_id,
                    gt_id: *gt_id,
                };
                row.visib_fract = image.instances[*gt_id].visib_fract;
                for (value, column) in row.errors.iter_mut().zip(PAIR_ERRORS) {
                    *value = (column.value)(e);
                }
                row.vsd = e.vsd.map(|v| v.to_vec());
                row.write(&mut out);
            }
        }
        Ok(out.into_bytes())
    }
}
