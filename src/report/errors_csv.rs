//! `errors.csv`: one row per evaluated estimate and ground-truth pair (the
//! pairs of the BOP toolkit's error files), one column per error of
//! [`PAIR_ERRORS`]. The `vsd` column holds the ten
//! VSD errors (one per BOP'19 tau, space-separated) when the dataset has
//! depth, and is empty otherwise. `est_score` is empty for the identity
//! pose that the `identity` miss rule scores in place of a missing estimate.

use std::fmt::Write;

use super::{RunContext, RunReport, csv_float};
use crate::error::Result;
use crate::evaluation::errors::PAIR_ERRORS;

/// The per-pair error table.
pub struct ErrorsCsv;

/// Columns of `errors.csv` before the per-pair errors.
const PAIR_COLUMNS: &str = "scene_id,im_id,obj_id,gt_id,est_score,visib_fract,diameter_mm";

impl RunReport for ErrorsCsv {
    fn file_name(&self) -> &'static str {
        "errors.csv"
    }

    fn render(&self, run: &RunContext) -> Result<Vec<u8>> {
        let mut out = String::with_capacity(160 * (run.evaluation.evaluated.len() + 1));
        out.push_str(PAIR_COLUMNS);
        for column in PAIR_ERRORS {
            out.push(',');
            out.push_str(column.name);
        }
        out.push_str(",vsd\n");
        for est in &run.evaluation.evaluated {
            let image = &run.dataset.images[&est.image];
            let diameter = run.evaluation.models[&est.obj_id].diameter;
            for (gt_id, e) in &est.errors {
                let visib = image.instances[*gt_id].visib_fract;
                let f = |v: f64| csv_float(Some(v));
                // Writing to a String cannot fail.
                let _ = write!(
                    out,
                    "{},{},{},{gt_id},{},{},{}",
                    est.image.scene_id,
                    est.image.im_id,
                    est.obj_id,
                    // The identity pose scored for a missing estimate has no score.
                    if est.substitute {
                        String::new()
                    } else {
                        f(est.score)
                    },
                    csv_float(visib),
                    f(diameter),
                );
                for column in PAIR_ERRORS {
                    out.push(',');
                    out.push_str(&f((column.value)(e)));
                }
                let vsd = e
                    .vsd
                    .map_or_else(String::new, |v| v.map(|x| x.to_string()).join(" "));
                let _ = writeln!(out, ",{vsd}");
            }
        }
        Ok(out.into_bytes())
    }
}
