//! Evaluation protocols: which model points, which ADD-S direction, which
//! symmetric objects. Every output names the protocol that produced it.

use std::collections::BTreeSet;

use crate::dataset::{DatasetKind, ModelSet};

/// A named evaluation protocol.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Protocol {
    /// The BOP toolkit: every vertex of `models_eval`, ADD-S from ground
    /// truth to estimate, the dataset's symmetric list, infinite error for
    /// estimates whose centre is a diameter or more away.
    Bop,
    /// DenseFusion's `eval_linemod.py`: 500 random vertices (seeded here) of
    /// the full `models/`, ADD-S from estimate to ground truth, symmetric
    /// objects {10, 11}.
    DenseFusion,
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
    /// Seed of the random point selection.
    pub seed: u64,
}

impl Protocol {
    /// All protocols.
    pub const ALL: [Protocol; 2] = [Protocol::Bop, Protocol::DenseFusion];

    /// The name used on the command line and in outputs.
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Bop => "bop",
            Protocol::DenseFusion => "densefusion",
        }
    }

    /// Parses a protocol name.
    pub fn parse(name: &str) -> Option<Self> {
        Protocol::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The settings of this protocol on a dataset of `kind`.
    pub fn settings(self, kind: DatasetKind, seed: u64) -> ProtocolSettings {
        match self {
            Protocol::Bop => ProtocolSettings {
                protocol: self,
                model_set: ModelSet::Eval,
                points: PointSelection::AllVertices,
                adds_direction: AddsDirection::GroundTruthToEstimate,
                symmetric_object_ids: kind.bop_symmetric_object_ids(),
                far_estimates_infinite: true,
                seed,
            },
            Protocol::DenseFusion => ProtocolSettings {
                protocol: self,
                model_set: ModelSet::Full,
                points: PointSelection::SeededRandom { count: 500 },
                adds_direction: AddsDirection::EstimateToGroundTruth,
                symmetric_object_ids: [10, 11].into(),
                far_estimates_infinite: false,
                seed,
            },
        }
    }
}
