//! `targets.csv`: one row per target (valid ground truth) with its outcome
//! under each criterion (1 = matched by a correct estimate, 0 = not), and
//! its share of the BOP'19 MSSD and MSPD thresholds it is matched at
//! (`ar_mssd`, `ar_mspd`: their mean over targets is the AR). The
//! rows of two runs on the same dataset line up, which is what paired tests
//! (McNemar) and bootstrap intervals need.

use std::fmt::Write;

use super::{RunContext, RunReport};
use crate::error::{Error, Result};
use crate::evaluation::Criterion;

/// The per-target outcome table.
pub struct TargetsCsv;

impl RunReport for TargetsCsv {
    fn file_name(&self) -> &'static str {
        "targets.csv"
    }

    fn render(&self, run: &RunContext) -> Result<Vec<u8>> {
        let hits = &run.evaluation.target_hits;
        let first = hits
            .get(&Criterion::Ad)
            .ok_or_else(|| Error::Internal("no ADD(-S) outcomes".into()))?;
        let mut out = String::from("scene_id,im_id,obj_id,gt_id");
        for c in Criterion::ALL {
            out.push(',');
            out.push_str(c.name());
        }
        out.push_str(",ar_mssd,ar_mspd\n");
        for (i, t) in first.iter().enumerate() {
            let _ = write!(
                out,
                "{},{},{},{}",
                t.image.scene_id, t.image.im_id, t.obj_id, t.gt_id
            );
            for c in Criterion::ALL {
                let _ = write!(out, ",{}", u8::from(hits[&c][i].hit));
            }
            let [mssd, mspd] = &run.evaluation.target_ar;
            let _ = writeln!(out, ",{},{}", mssd[i], mspd[i]);
        }
        Ok(out.into_bytes())
    }
}
