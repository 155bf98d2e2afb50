//! Evaluation protocols as data ([`ProtocolRules`], listed in
//! [`PROTOCOLS`]): which models and which of their points, which ADD-S
//! direction, which symmetric objects, the far-estimate shortcut, the ADD
//! threshold. Every output names the protocol that produced it.

use std::collections::BTreeSet;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::dataset::{Dataset, DatasetKind, ModelSet, TargetSet, select_targets};
use crate::error::{Error, Result};

/// An evaluation protocol as data: every rule that decides a score. A new
/// protocol is a new value in [`PROTOCOLS`].
#[derive(Debug, PartialEq)]
pub struct ProtocolRules {
    /// The name on the command line and in outputs.
    pub name: &'static str,
    /// Where its rules come from, in words.
    pub reference: &'static str,
    /// Model files to evaluate with.
    pub model_set: ModelSet,
    /// Model points.
    pub points: PointSelection,
    /// ADD-S direction.
    pub adds_direction: AddsDirection,
    /// Objects scored with ADD-S in ADD(-S).
    pub symmetric: SymmetricObjects,
    /// Whether ADD, ADD-S and MSSD are set to infinity without computing them
    /// when `|t_e - t_g| >= diameter` (the BOP toolkit's shortcut).
    pub far_estimates_infinite: bool,
    /// Threshold of ADD, ADD-S and ADD(-S), as a fraction of the diameter
    /// (strictly below it is correct).
    pub add_threshold: f64,
    /// What a target without an estimate counts as.
    pub misses: MissRule,
    /// The targets its reference scores.
    pub targets: ReferenceTargets,
    /// Where the diameters come from.
    pub diameters: Diameters,
    /// How the AUC accuracy curves are computed.
    pub auc_accuracy: AucAccuracy,
    /// The datasets the protocol is defined on (`None`: any).
    pub datasets: Option<&'static [&'static str]>,
}

/// How the accuracy of the AUC curves is computed: `k / n` in float32, as
/// PVN3D's copy of the rule does, or in float64, as PoseCNN's toolbox.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AucAccuracy {
    /// PVN3D's `cal_auc` (the accuracies a float32 array).
    Float32,
    /// PoseCNN's `YCB_Video_toolbox` (MATLAB doubles).
    Float64,
}

impl AucAccuracy {
    /// The rule in words, as `summary.json` states it.
    pub fn describe(self) -> &'static str {
        match self {
            AucAccuracy::Float32 => "accuracy k/n in float32 (PVN3D's cal_auc)",
            AucAccuracy::Float64 => "accuracy k/n in float64 (PoseCNN's YCB_Video_toolbox)",
        }
    }

    /// The rule `summary.json` states.
    pub fn from_description(text: &str) -> Option<Self> {
        [AucAccuracy::Float32, AucAccuracy::Float64]
            .into_iter()
            .find(|a| a.describe() == text)
    }
}

/// [`AucAccuracy::Float32`]'s description, the AUC rule of a run that
/// does not state one.
fn float32_auc_accuracy() -> String {
    AucAccuracy::Float32.describe().to_string()
}

/// Which objects a protocol scores as symmetric.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SymmetricObjects {
    /// The BOP toolkit's rule for the dataset
    /// ([`Dataset::symmetric_object_ids`]: the catalogue's list, or the
    /// objects with symmetries in the models info of a dataset of no known
    /// name).
    BopListOfTheDataset,
    /// These ids, whatever the dataset.
    Ids(&'static [u32]),
}

/// What a target (a valid ground truth) without an estimate counts as.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MissRule {
    /// Wrong: it stays in the denominator (the BOP toolkit).
    Count,
    /// Left out of the denominator, as DenseFusion's `eval_linemod.py`
    /// skips a "lost detection": a target (image, object) with no estimate
    /// at all is not scored. The summary keeps the count.
    LeftOut,
    /// Scored as the identity pose (R = I, t = 0), as PVN3D's evaluation
    /// does for an object its segmentation misses.
    Identity,
}

impl MissRule {
    /// The name on the command line (`count`, `left-out`, `identity`).
    pub fn name(self) -> &'static str {
        match self {
            MissRule::Count => "count",
            MissRule::LeftOut => "left-out",
            MissRule::Identity => "identity",
        }
    }

    /// Every rule.
    pub const ALL: [MissRule; 3] = [MissRule::Count, MissRule::LeftOut, MissRule::Identity];

    /// Parses a name of [`MissRule::name`]; another is an error that lists them.
    pub fn parse(name: &str) -> Result<Self> {
        MissRule::ALL
            .into_iter()
            .find(|r| r.name() == name)
            .ok_or_else(|| {
                let names = MissRule::ALL.map(MissRule::name);
                Error::unknown_name("miss rule", name, "miss rules", &names)
            })
    }

    /// The rule in words, as every output states it.
    pub fn describe(self) -> &'static str {
        match self {
            MissRule::Count => "a target without an estimate counts as wrong",
            MissRule::LeftOut => {
                "a target without an estimate (a lost detection) is left out of the denominator"
            }
            MissRule::Identity => "a target without an estimate is scored as the identity pose",
        }
    }
}

/// The targets a protocol's reference scores, by dataset kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReferenceTargets {
    /// The BOP'19 targets (`test_targets_bop19.json`).
    Bop19,
    /// LINEMOD: the classic test split (`test.txt` of each object);
    /// Occlusion LINEMOD: every annotated frame (the 1214-frame set).
    ClassicOrEveryFrame,
}

/// Where a protocol takes each object's diameter from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Diameters {
    /// The dataset's models-info file of the model set.
    ModelsInfo,
    /// PVNet's own table (`linemod_config.py`), as
    /// [`crate::protocol::pvnet_diameter_mm`] gives it.
    Pvnet,
}

/// The BOP toolkit: every vertex of `models_eval`, ADD-S from ground truth
/// to estimate, the dataset's symmetric list, infinite error for estimates
/// whose centre is a diameter or more away.
pub static BOP: ProtocolRules = ProtocolRules {
    name: "bop",
    reference: "the BOP toolkit (thodan/bop_toolkit: pose_error.py, eval_calc_errors.py)",
    model_set: ModelSet::Eval,
    points: PointSelection::AllVertices,
    adds_direction: AddsDirection::GroundTruthToEstimate,
    symmetric: SymmetricObjects::BopListOfTheDataset,
    far_estimates_infinite: true,
    add_threshold: 0.1,
    misses: MissRule::Count,
    targets: ReferenceTargets::Bop19,
    diameters: Diameters::ModelsInfo,
    auc_accuracy: AucAccuracy::Float32,
    datasets: None,
};

/// DenseFusion's `eval_linemod.py`: 500 vertices of the full `models/`
/// drawn for every frame (seeded here), ADD-S from estimate to ground
/// truth, symmetric objects {10, 11}, lost detections left out.
pub static DENSEFUSION: ProtocolRules = ProtocolRules {
    name: "densefusion",
    reference: "DenseFusion (j96w/DenseFusion: tools/eval_linemod.py, datasets/linemod/dataset.py)",
    model_set: ModelSet::Full,
    points: PointSelection::DrawnPerFrame { count: 500 },
    adds_direction: AddsDirection::EstimateToGroundTruth,
    symmetric: SymmetricObjects::Ids(&[10, 11]),
    far_estimates_infinite: false,
    add_threshold: 0.1,
    misses: MissRule::LeftOut,
    targets: ReferenceTargets::ClassicOrEveryFrame,
    diameters: Diameters::ModelsInfo,
    auc_accuracy: AucAccuracy::Float32,
    datasets: Some(&["lm", "lmo"]),
};

/// PVN3D's LINEMOD evaluation: 2000 vertices of the full `models/` drawn
/// once per object (seeded here), ADD-S from ground truth to estimate,
/// symmetric objects {10, 11}, every error computed, a miss scored as the
/// identity pose.
pub static PVN3D: ProtocolRules = ProtocolRules {
    name: "pvn3d",
    reference: "PVN3D (ethnhe/PVN3D: pvn3d/lib/utils/basic_utils.py, pvn3d/lib/utils/pvn3d_eval_utils.py)",
    model_set: ModelSet::Full,
    points: PointSelection::DrawnPerObject { count: 2000 },
    adds_direction: AddsDirection::GroundTruthToEstimate,
    symmetric: SymmetricObjects::Ids(&[10, 11]),
    far_estimates_infinite: false,
    add_threshold: 0.1,
    misses: MissRule::Identity,
    targets: ReferenceTargets::ClassicOrEveryFrame,
    diameters: Diameters::ModelsInfo,
    auc_accuracy: AucAccuracy::Float32,
    datasets: Some(&["lm", "lmo"]),
};

/// PVNet's evaluator (clean-pvnet): every vertex, nearest-neighbour ADD-S
/// from ground truth to estimate for eggbox and glue, PVNet's own
/// diameters, every error computed.
pub static PVNET: ProtocolRules = ProtocolRules {
    name: "pvnet",
    reference: "PVNet (zju3dv/clean-pvnet: lib/evaluators/linemod/pvnet.py, lib/utils/linemod/linemod_config.py)",
    model_set: ModelSet::Full,
    points: PointSelection::AllVertices,
    adds_direction: AddsDirection::GroundTruthToEstimate,
    symmetric: SymmetricObjects::Ids(&[10, 11]),
    far_estimates_infinite: false,
    add_threshold: 0.1,
    misses: MissRule::Count,
    targets: ReferenceTargets::ClassicOrEveryFrame,
    diameters: Diameters::Pvnet,
    auc_accuracy: AucAccuracy::Float32,
    datasets: Some(&["lm", "lmo"]),
};

/// PoseCNN's YCB-Video evaluation (YCB_Video_toolbox), as PVN3D, FFB6D and
/// their successors report YCB-Video: every vertex of the dataset's
/// evaluation models, ADD-S from ground truth to estimate, PoseCNN's five
/// symmetric objects (024_bowl, 036_wood_block, 051_large_clamp,
/// 052_extra_large_clamp, 061_foam_brick; BOP's list has eight), the areas
/// under the ADD-S and ADD(-S) accuracy curves up to 0.1 m in double
/// precision, a miss an error beyond the curve.
pub static POSECNN: ProtocolRules = ProtocolRules {
    name: "posecnn",
    reference: "PoseCNN's YCB_Video_toolbox (yuxng/YCB_Video_toolbox: evaluate_poses_keyframe.m, plot_accuracy_keyframe.m)",
    model_set: ModelSet::Eval,
    points: PointSelection::AllVertices,
    adds_direction: AddsDirection::GroundTruthToEstimate,
    symmetric: SymmetricObjects::Ids(&[13, 16, 19, 20, 21]),
    far_estimates_infinite: false,
    add_threshold: 0.1,
    misses: MissRule::Count,
    targets: ReferenceTargets::Bop19,
    diameters: Diameters::ModelsInfo,
    auc_accuracy: AucAccuracy::Float64,
    datasets: Some(&["ycbv"]),
};

/// PVNet's diameters as data: `data/protocols/pvnet_diameters.csv`, from
/// `zju3dv/clean-pvnet` `lib/utils/linemod/linemod_config.py` (lines 2-18,
/// in cm).
pub const PVNET_DIAMETERS_CSV: &str = include_str!("../data/protocols/pvnet_diameters.csv");

/// PVNet's diameter of a LINEMOD object (mm), where its table has one.
pub fn pvnet_diameter_mm(obj_id: u32) -> Option<f64> {
    PVNET_DIAMETERS_CSV.lines().skip(1).find_map(|line| {
        let mut cells = line.split(',');
        let id: u32 = cells.next()?.parse().ok()?;
        let cm: f64 = cells.nth(1)?.parse().ok()?;
        (id == obj_id).then_some(10.0 * cm)
    })
}

/// Every protocol.
pub static PROTOCOLS: &[&ProtocolRules] = &[&BOP, &DENSEFUSION, &PVN3D, &PVNET, &POSECNN];

/// A named evaluation protocol: a handle to its [`ProtocolRules`].
#[derive(Clone, Copy)]
pub struct Protocol(&'static ProtocolRules);

impl PartialEq for Protocol {
    fn eq(&self, other: &Protocol) -> bool {
        self.name() == other.name()
    }
}

impl Eq for Protocol {}

impl std::hash::Hash for Protocol {
    fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
        self.name().hash(state);
    }
}

impl std::fmt::Debug for Protocol {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Protocol({})", self.name())
    }
}

/// Which model vertices the metrics use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PointSelection {
    /// Every vertex.
    AllVertices,
    /// A seeded random subset of this many vertices (all of them when the
    /// model has fewer), drawn once per object.
    DrawnPerObject {
        /// Number of vertices.
        count: usize,
    },
    /// A seeded random subset of this many vertices drawn anew for every
    /// frame and object, seeded by the frame number and the object (so a
    /// frame draws the same vertices in the BOP and the
    /// `Linemod_preprocessed` layouts, where LINEMOD's scene is its object).
    DrawnPerFrame {
        /// Number of vertices.
        count: usize,
    },
}

/// Direction of the nearest-point search in ADD-S.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AddsDirection {
    /// For each ground-truth-posed point, the nearest estimate-posed point (BOP).
    GroundTruthToEstimate,
    /// For each estimate-posed point, the nearest ground-truth-posed point (DenseFusion).
    EstimateToGroundTruth,
}

/// The concrete settings of a protocol on a dataset.
#[derive(Clone, Debug, PartialEq)]
pub struct ProtocolSettings {
    /// The protocol.
    pub protocol: Protocol,
    /// Model files to evaluate with.
    pub model_set: ModelSet,
    /// Model points.
    pub points: PointSelection,
    /// ADD-S direction.
    pub adds_direction: AddsDirection,
    /// Objects scored with ADD-S in ADD(-S).
    pub symmetric_object_ids: BTreeSet<u32>,
    /// Whether ADD, ADD-S and MSSD are set to infinity without computing them
    /// when `|t_e - t_g| >= diameter` (the BOP toolkit's shortcut).
    pub far_estimates_infinite: bool,
    /// Threshold of ADD, ADD-S and ADD(-S), as a fraction of the diameter.
    pub add_threshold: f64,
    /// Seed of the random point selection.
    pub seed: u64,
    /// What a target without an estimate counts as.
    pub misses: MissRule,
    /// The target set scored (the protocol's reference set until a run
    /// selects the one its dataset gives).
    pub targets: TargetSet,
    /// Why the target set is not the protocol's reference set, when it is not.
    pub targets_note: Option<String>,
    /// Where the diameters come from.
    pub diameters: Diameters,
    /// How the AUC accuracy curves are computed.
    pub auc_accuracy: AucAccuracy,
    /// Meshes in PVNet's layout (`DIR/NAME/NAME.ply`, metres) that replace
    /// the protocol's model set, when a user has them.
    pub models_dir: Option<PathBuf>,
}

/// The settings of a protocol as every output states them, in words: every
/// rule that decides a score.
///
/// Read back from a run's `summary.json`, a setting it does not state (a
/// run of an older posebench) is empty.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ProtocolSummary {
    /// Where the rules come from.
    pub reference: String,
    /// The model folder (`models` or `models_eval`), or the meshes given
    /// in PVNet's layout.
    pub model_set: String,
    /// Which vertices.
    pub points: String,
    /// The ADD-S direction.
    pub adds_direction: String,
    /// Objects scored with ADD-S in ADD(-S).
    pub symmetric_object_ids: Vec<u32>,
    /// The far-estimate rule.
    pub far_estimates: String,
    /// The ADD threshold, as a fraction of the diameter (correct strictly
    /// below it).
    pub add_threshold: f64,
    /// The diameters.
    pub diameters: String,
    /// The miss rule's name (`count`, `left-out`, `identity`).
    pub misses: String,
    /// The miss rule in words.
    pub misses_rule: String,
    /// The target set's name (`bop19`, `classic`, `all`, `file NAME`).
    pub targets: String,
    /// The target set in words.
    pub targets_description: String,
    /// Why the target set is not the protocol's reference set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub targets_note: Option<String>,
    /// Seed of the vertex draw, when vertices are drawn.
    pub seed: Option<u64>,
    /// How the AUC accuracy curves are computed ([`AucAccuracy::describe`];
    /// read from a run of an older posebench, which does not state it,
    /// PVN3D's float32 rule, which its AUCs followed).
    #[serde(default = "float32_auc_accuracy")]
    pub auc_accuracy: String,
}

impl ProtocolSettings {
    /// The settings in words, as `summary.json` states them.
    pub fn summary(&self) -> ProtocolSummary {
        ProtocolSummary {
            reference: self.protocol.rules().reference.to_string(),
            model_set: match &self.models_dir {
                Some(dir) => format!("{}/NAME/NAME.ply (PVNet's layout, metres)", dir.display()),
                None => self.model_set.folder().to_string(),
            },
            points: match self.points {
                PointSelection::AllVertices => "every vertex".to_string(),
                PointSelection::DrawnPerObject { count } => {
                    format!("{count} seeded random vertices per object")
                }
                PointSelection::DrawnPerFrame { count } => {
                    format!("{count} seeded random vertices per frame and object")
                }
            },
            adds_direction: match self.adds_direction {
                AddsDirection::GroundTruthToEstimate => "ground truth to estimate",
                AddsDirection::EstimateToGroundTruth => "estimate to ground truth",
            }
            .to_string(),
            symmetric_object_ids: self.symmetric_object_ids.iter().copied().collect(),
            far_estimates: if self.far_estimates_infinite {
                "ADD, ADD-S and MSSD are infinite when |t_e - t_g| >= diameter"
            } else {
                "computed"
            }
            .to_string(),
            add_threshold: self.add_threshold,
            diameters: match self.diameters {
                Diameters::ModelsInfo => "models info of the model set",
                Diameters::Pvnet => "PVNet's linemod_config.py",
            }
            .to_string(),
            misses: self.misses.name().to_string(),
            misses_rule: self.misses.describe().to_string(),
            targets: self.targets.name(),
            targets_description: self.targets.describe(),
            targets_note: self.targets_note.clone(),
            seed: self.points.is_drawn().then_some(self.seed),
            auc_accuracy: self.auc_accuracy.describe().to_string(),
        }
    }

    /// The diameter (mm) of object `obj_id` under these settings, from the
    /// models info's `info_diameter` unless the protocol has its own.
    pub fn diameter(&self, obj_id: u32, info_diameter: f64) -> f64 {
        match self.diameters {
            Diameters::ModelsInfo => info_diameter,
            Diameters::Pvnet => pvnet_diameter_mm(obj_id).unwrap_or(info_diameter),
        }
    }
}

impl ProtocolSettings {
    /// Puts the target set `requested` (or, with `None`, the protocol's
    /// reference set) in `dataset` and records it. Where the dataset's
    /// layout lacks the reference set, its own set is scored and
    /// [`ProtocolSettings::targets_note`] says why; a requested set it
    /// lacks is an error.
    pub fn select_targets(
        &mut self,
        dataset: &mut Dataset,
        requested: Option<&TargetSet>,
    ) -> Result<()> {
        match requested {
            Some(set) => select_targets(dataset, set)?,
            None => {
                let reference = self.targets.clone();
                if select_targets(dataset, &reference).is_err() {
                    self.targets_note = Some(format!(
                        "{} scores the {} ({}), which this {} dataset lacks: it scores its {} ({})",
                        self.protocol.name(),
                        reference.describe(),
                        reference.name(),
                        dataset.format,
                        dataset.target_set.describe(),
                        dataset.target_set.name()
                    ));
                }
            }
        }
        self.targets = dataset.target_set.clone();
        Ok(())
    }
}

impl PointSelection {
    /// Whether vertices are drawn at random (and the seed matters).
    pub fn is_drawn(self) -> bool {
        !matches!(self, PointSelection::AllVertices)
    }
}

impl Protocol {
    /// The BOP toolkit's protocol ([`BOP`]).
    pub const BOP: Protocol = Protocol(&BOP);
    /// DenseFusion's protocol ([`DENSEFUSION`]).
    pub const DENSEFUSION: Protocol = Protocol(&DENSEFUSION);

    /// Every protocol, in the order of [`PROTOCOLS`].
    pub fn all() -> Vec<Protocol> {
        PROTOCOLS.iter().map(|&rules| Protocol(rules)).collect()
    }

    /// The name used on the command line and in outputs.
    pub fn name(self) -> &'static str {
        self.0.name
    }

    /// Its rules.
    pub fn rules(self) -> &'static ProtocolRules {
        self.0
    }

    /// Parses a protocol name; another is an error that lists them.
    pub fn parse(name: &str) -> Result<Self> {
        PROTOCOLS
            .iter()
            .find(|p| p.name == name)
            .map(|&rules| Protocol(rules))
            .ok_or_else(|| {
                let names: Vec<&str> = PROTOCOLS.iter().map(|p| p.name).collect();
                Error::unknown_name("protocol", name, "protocols", &names)
            })
    }

    /// The target set this protocol's reference scores on a dataset of `kind`.
    pub fn reference_targets(self, kind: DatasetKind) -> TargetSet {
        match self.0.targets {
            ReferenceTargets::Bop19 => TargetSet::Bop19,
            ReferenceTargets::ClassicOrEveryFrame if kind == DatasetKind::LM => TargetSet::Classic,
            ReferenceTargets::ClassicOrEveryFrame => TargetSet::All,
        }
    }

    /// Refuses a dataset this protocol is not defined on (the classic
    /// protocols are LINEMOD's and Occlusion LINEMOD's, PoseCNN's is
    /// YCB-Video's).
    pub fn check_dataset(self, kind: DatasetKind) -> Result<()> {
        match self.0.datasets {
            Some(names) if !names.contains(&kind.name()) => Err(Error::setting(
                "protocol",
                self.name(),
                format!(
                    "is defined on {}, not on {}; use bop",
                    names.join(", "),
                    kind.name()
                ),
            )),
            _ => Ok(()),
        }
    }

    /// The settings of this protocol on `dataset`.
    pub fn settings(self, dataset: &Dataset, seed: u64) -> ProtocolSettings {
        let rules = self.0;
        let kind = dataset.kind;
        ProtocolSettings {
            protocol: self,
            model_set: rules.model_set,
            points: rules.points,
            adds_direction: rules.adds_direction,
            symmetric_object_ids: match rules.symmetric {
                SymmetricObjects::BopListOfTheDataset => dataset.symmetric_object_ids(),
                SymmetricObjects::Ids(ids) => ids.iter().copied().collect(),
            },
            far_estimates_infinite: rules.far_estimates_infinite,
            add_threshold: rules.add_threshold,
            seed,
            misses: rules.misses,
            targets: self.reference_targets(kind),
            targets_note: None,
            diameters: rules.diameters,
            auc_accuracy: rules.auc_accuracy,
            models_dir: None,
        }
    }
}
