//! posebench: evaluation of 6D object pose estimation on LINEMOD and
//! Occlusion LINEMOD, with scores that match the official toolkits.
//!
//! The library reads datasets ([`dataset`]), meshes ([`mesh`]) and saved
//! estimates ([`estimates`]), scores them under a named [`protocol`] with the
//! [`metrics`] of the BOP toolkit ([`evaluation`]), and renders the run's
//! files ([`report`]). The command line (`src/cli`) is a thin layer over it.
//!
//! Frame convention (see [`math`]): a pose maps the model frame to the camera
//! frame, `x_cam = R x_model + t`, in millimetres.
#![deny(missing_docs)]

pub mod backend;
pub mod cache;
pub mod compare;
pub mod dataset;
pub(crate) mod error;
pub mod estimates;
pub mod evaluation;
pub mod fuzzing;
pub mod image_io;
pub mod job;
pub mod keypoints;
pub mod math;
pub mod mesh;
pub mod metrics;
pub mod observation;
pub mod output;
pub mod pipeline;
pub mod prepare;
pub mod progress;
pub mod protocol;
pub mod published;
pub mod render;
pub mod report;
pub mod run;
pub mod run_dir;
pub(crate) mod stats;
pub mod synth;
pub mod visualize;

pub use error::{Error, Result};
