//! Evaluation protocols as data ([`ProtocolRules`], listed in
//! [`PROTOCOLS`]): which models and which of their points, which ADD-S
//! direction, which symmetric objects, the far-estimate shortcut, the ADD
//! threshold. Every output names the protocol that produced it.

use std::collections::BTreeSet;

use serde::Serialize;

use crate::dataset::{DatasetKind, ModelSet};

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
}

/// Which objects a protocol scores as symmetric.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SymmetricObjects {
    /// The BOP toolkit's list of the dataset kind
    /// ([`DatasetKind::bop_symmetric_object_ids`]).
    BopListOfTheDataset,
    /// These ids, whatever the dataset.
    Ids(&'static [u32]),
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
};

/// DenseFusion's `eval_linemod.py`: 500 random vertices (seeded here) of the
/// full `models/`, ADD-S from estimate to ground truth, symmetric objects
/// {10, 11}.
pub static DENSEFUSION: ProtocolRules = ProtocolRules {
    name: "densefusion",
    reference: "DenseFusion (j96w/DenseFusion: tools/eval_linemod.py)",
    model_set: ModelSet::Full,
    points: PointSelection::SeededRandom { count: 500 },
    adds_direction: AddsDirection::EstimateToGroundTruth,
    symmetric: SymmetricObjects::Ids(&[10, 11]),
    far_estimates_infinite: false,
    add_threshold: 0.1,
};

/// Every protocol.
pub static PROTOCOLS: &[&ProtocolRules] = &[&BOP, &DENSEFUSION];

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
    /// A seeded random subset of this many vertices per object (all of them
    /// when the model has fewer), drawn once per object.
    SeededRandom {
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
}

/// The settings of a protocol as every output states them, in words.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ProtocolSummary {
    /// The model folder (`models` or `models_eval`).
    pub model_set: &'static str,
    /// Which vertices.
    pub points: String,
    /// The ADD-S direction.
    pub adds_direction: &'static str,
    /// Objects scored with ADD-S in ADD(-S).
    pub symmetric_object_ids: Vec<u32>,
    /// The far-estimate rule.
    pub far_estimates: &'static str,
    /// Seed of the vertex draw, when vertices are drawn.
    pub seed: Option<u64>,
}

impl ProtocolSettings {
    /// The settings in words, as `summary.json` states them.
    pub fn summary(&self) -> ProtocolSummary {
        ProtocolSummary {
            model_set: self.model_set.folder(),
            points: match self.points {
                PointSelection::AllVertices => "every vertex".to_string(),
                PointSelection::SeededRandom { count } => {
                    format!("{count} seeded random vertices per object")
                }
            },
            adds_direction: match self.adds_direction {
                AddsDirection::GroundTruthToEstimate => "ground truth to estimate",
                AddsDirection::EstimateToGroundTruth => "estimate to ground truth",
            },
            symmetric_object_ids: self.symmetric_object_ids.iter().copied().collect(),
            far_estimates: if self.far_estimates_infinite {
                "ADD, ADD-S and MSSD are infinite when |t_e - t_g| >= diameter"
            } else {
                "computed"
            },
            seed: matches!(self.points, PointSelection::SeededRandom { .. }).then_some(self.seed),
        }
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

    /// Parses a protocol name.
    pub fn parse(name: &str) -> Option<Self> {
        PROTOCOLS
            .iter()
            .find(|p| p.name == name)
            .map(|&rules| Protocol(rules))
    }

    /// The names of every protocol, for messages.
    pub fn names() -> String {
        PROTOCOLS
            .iter()
            .map(|p| p.name)
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The settings of this protocol on a dataset of `kind`.
    pub fn settings(self, kind: DatasetKind, seed: u64) -> ProtocolSettings {
        let rules = self.0;
        ProtocolSettings {
            protocol: self,
            model_set: rules.model_set,
            points: rules.points,
            adds_direction: rules.adds_direction,
            symmetric_object_ids: match rules.symmetric {
                SymmetricObjects::BopListOfTheDataset => kind.bop_symmetric_object_ids(),
                SymmetricObjects::Ids(ids) => ids.iter().copied().collect(),
            },
            far_estimates_infinite: rules.far_estimates_infinite,
            add_threshold: rules.add_threshold,
            seed,
        }
    }
}
