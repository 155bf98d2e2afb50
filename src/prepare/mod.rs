//! `prepare-data`: what the paper's method needs before any network runs.
//!
//! - keypoints: farthest-point keypoints of every model, as a JSON file
//!   ([`crate::keypoints::KeypointsFile`]);
//! - [`render_gt`]: a copy of a dataset with depth and masks rendered from
//!   its ground truth (for datasets shipped without depth);
//! - [`samples`]: training targets, scene points with the unit vectors to
//!   each keypoint, as a `.npz` file and a JSON manifest.

pub mod render_gt;
pub mod samples;
