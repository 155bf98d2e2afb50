//! `targets.csv`: one row per target (valid ground truth): its ids, its
//! visible fraction (empty where the dataset does not give it), and its value
//! under each criterion of [`CRITERIA`], in that order: the outcome of a
//! binary criterion (1 = matched by a correct estimate, 0 = not), its share
//! of the BOP'19 MSSD and MSPD thresholds it is matched at (`ar_mssd`,
//! `ar_mspd`: their mean over targets is the AR), the error (mm) of the
//! estimate matched to it for an AUC (`inf` without one). The rows of two
//! runs on the same dataset line up, which is what paired tests (McNemar)
//! and bootstrap intervals need.

use std::fmt::Write;

use super::{RunContext, RunReport, csv_float};
use crate::error::{Error, Result};
use crate::evaluation::CRITERIA;
use crate::evaluation::criteria::TargetValue;

/// The per-target outcome table.
pub struct TargetsCsv;

impl RunReport for TargetsCsv {
    fn file_name(&self) -> &'static str {
        "targets.csv"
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
        let mut out = String::from("scene_id,im_id,obj_id,gt_id,visib_fract");
        for c in CRITERIA {
            out.push(',');
            out.push_str(c.name());
        }
        out.push('\n');
        for (i, t) in ev.target_list.iter().enumerate() {
            let visib = run.dataset.images[&t.image].instances[t.gt_id].visib_fract;
            let _ = write!(
                out,
                "{},{},{},{},{}",
                t.image.scene_id,
                t.image.im_id,
                t.obj_id,
                t.gt_id,
                csv_float(visib)
            );
            for (c, values) in CRITERIA.iter().zip(&columns) {
                let value = values[i];
                let _ = match c.target_value() {
                    TargetValue::Outcome => write!(out, ",{}", u8::from(value == 1.0)),
                    TargetValue::Share => write!(out, ",{value}"),
                    TargetValue::ErrorMm => write!(out, ",{}", csv_float(Some(value))),
                };
            }
            out.push('\n');
        }
        Ok(out.into_bytes())
    }
}
