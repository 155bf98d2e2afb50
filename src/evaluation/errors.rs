//! The errors of one estimate against one ground truth ([`ErrorSet`]): every
//! per-pair error that a criterion may read, as the BOP toolkit's
//! `pose_error.py` computes them under the run's protocol.

use serde::{Deserialize, Serialize};

use super::models::EvalModel;
use crate::dataset::{ImageGt, ImageId};
use crate::estimates::Estimate;
use crate::math::{Point3, Pose};
use crate::metrics::nearest::NearestVertexIndex;
use crate::metrics::pose_error::{self, PosedPair};
use crate::protocol::{AddsDirection, ProtocolSettings};

/// Every error of one estimate against one ground truth.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ErrorSet {
    /// ADD (mm).
    pub add: f64,
    /// ADD-S (mm), in the protocol's direction.
    pub adds: f64,
    /// ADD(-S) (mm): ADD-S for the protocol's symmetric objects, else ADD.
    pub ad: f64,
    /// MSSD (mm).
    pub mssd: f64,
    /// MSPD (px).
    pub mspd: f64,
    /// Rotation error (deg).
    pub re: f64,
    /// Translation error (mm).
    pub te: f64,
    /// 2D projection error (px).
    pub proj: f64,
    /// VSD at each BOP'19 tau, when the dataset has depth images.
    pub vsd: Option<[f64; VSD_TAU_COUNT]>,
}

/// A column of the per-pair errors (`errors.csv`): its name, with its unit,
/// and the error it holds.
pub struct PairErrorColumn {
    /// The column's name (`add_mm`).
    pub name: &'static str,
    /// The error of a pair.
    pub value: fn(&ErrorSet) -> f64,
}

/// The per-pair errors, in the order of `errors.csv` (the ten VSD errors
/// follow them in a column of their own).
pub const PAIR_ERRORS: &[PairErrorColumn] = &[
    PairErrorColumn {
        name: "add_mm",
        value: |e| e.add,
    },
    PairErrorColumn {
        name: "adds_mm",
        value: |e| e.adds,
    },
    PairErrorColumn {
        name: "ad_mm",
        value: |e| e.ad,
    },
    PairErrorColumn {
        name: "mssd_mm",
        value: |e| e.mssd,
    },
    PairErrorColumn {
        name: "mspd_px",
        value: |e| e.mspd,
    },
    PairErrorColumn {
        name: "re_deg",
        value: |e| e.re,
    },
    PairErrorColumn {
        name: "te_mm",
        value: |e| e.te,
    },
    PairErrorColumn {
        name: "proj_px",
        value: |e| e.proj,
    },
];

/// Number of VSD misalignment tolerances (BOP'19).
pub const VSD_TAU_COUNT: usize = 10;

/// An evaluated estimate and its errors against each ground truth of its object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvaluatedEstimate {
    /// Line of the results file the estimate came from (0 if none).
    pub line: u64,
    /// The image.
    pub image: ImageId,
    /// Object id.
    pub obj_id: u32,
    /// Confidence score.
    pub score: f64,
    /// The estimated pose.
    pub pose: Pose,
    /// `(gt_id, errors)` for every ground truth of the object, by `gt_id`.
    pub errors: Vec<(usize, ErrorSet)>,
    /// Not an estimate of the results: the identity pose that a protocol
    /// scores in place of a missing one ([`crate::protocol::MissRule::Identity`]).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub substitute: bool,
}

/// The model points a pair is scored with, and their nearest-vertex index.
pub(super) struct ScoredPoints<'a> {
    pub(super) points: &'a [Point3],
    pub(super) index: &'a NearestVertexIndex,
}

/// Every error of `est` against the ground-truth pose `gt`, on `points` of
/// `model`.
pub(super) fn pair_errors(
    model: &EvalModel,
    points: &ScoredPoints,
    image: &ImageGt,
    settings: &ProtocolSettings,
    est: &Estimate,
    gt: &Pose,
) -> ErrorSet {
    let p = points.points;
    let te = pose_error::translation_error_mm(&est.pose, gt);
    // As the toolkit: the spheres overlap only when `te < diameter`.
    let spheres_overlap = te < model.diameter;
    let far = settings.far_estimates_infinite && !spheres_overlap;
    let posed = PosedPair::new(p, &est.pose, gt);
    let (add, adds, mssd) = if far {
        (f64::INFINITY, f64::INFINITY, f64::INFINITY)
    } else {
        let adds = match settings.adds_direction {
            AddsDirection::GroundTruthToEstimate => posed.adds_gt_to_est(points.index),
            AddsDirection::EstimateToGroundTruth => posed.adds_est_to_gt(points.index),
        };
        (posed.add(), adds, posed.mssd(&model.symmetries))
    };
    let in_image = posed.in_image(&image.camera);
    ErrorSet {
        add,
        adds,
        ad: if model.symmetric { adds } else { add },
        mssd,
        mspd: in_image.mspd(&model.symmetries),
        re: pose_error::rotation_error_deg(&est.pose, gt),
        te,
        proj: in_image.projection_error(),
        vsd: None,
    }
}
