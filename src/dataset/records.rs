//! The records that both dataset layouts write (BOP's JSON and
//! DenseFusion's YAML): ground-truth poses, cameras and models info, and
//! their parsing into the in-memory types, shared by both readers.

use std::path::Path;

use serde::Deserialize;

use super::{ContinuousSymmetry, ModelInfo};
use crate::error::{Error, Result};
use crate::math::{Camera, Pose, Vector3};

/// A ground-truth pose entry as both BOP (`scene_gt.json`) and DenseFusion
/// (`gt.yml`) write it (other keys, such as `obj_bb`, are ignored).
#[derive(Deserialize)]
pub(super) struct PoseRecord {
    #[serde(rename = "cam_R_m2c")]
    pub(super) cam_r_m2c: Vec<f64>,
    pub(super) cam_t_m2c: Vec<f64>,
    pub(super) obj_id: u32,
}

/// A camera entry as both BOP (`scene_camera.json`) and DenseFusion
/// (`info.yml`) write it.
#[derive(Deserialize)]
pub(super) struct CameraRecord {
    #[serde(rename = "cam_K")]
    pub(super) cam_k: Vec<f64>,
    #[serde(default = "unit_depth_scale")]
    pub(super) depth_scale: f64,
}

fn unit_depth_scale() -> f64 {
    1.0
}

/// Models-info entry as both BOP (`.json`) and DenseFusion (`.yml`) write it.
#[derive(Deserialize)]
pub(super) struct ModelInfoRecord {
    pub(super) diameter: f64,
    #[serde(default)]
    pub(super) symmetries_discrete: Vec<Vec<f64>>,
    #[serde(default)]
    pub(super) symmetries_continuous: Vec<ContinuousSymmetryRecord>,
}

#[derive(Deserialize)]
pub(super) struct ContinuousSymmetryRecord {
    pub(super) axis: Vec<f64>,
    pub(super) offset: Vec<f64>,
}

impl ModelInfoRecord {
    /// Validates the record of object `key` in `path`.
    pub(super) fn into_info(self, path: &Path, key: &str) -> Result<ModelInfo> {
        if !(self.diameter.is_finite() && self.diameter > 0.0) {
            return Err(Error::data(
                path,
                format!(
                    "object {key}: diameter {} is not a positive number",
                    self.diameter
                ),
            ));
        }
        let mut symmetries_discrete = Vec::new();
        for (i, m) in self.symmetries_discrete.iter().enumerate() {
            let m: &[f64; 16] = m.as_slice().try_into().map_err(|_| {
                Error::data(
                    path,
                    format!(
                        "object {key}: symmetries_discrete[{i}] has {} values, expected 16",
                        m.len()
                    ),
                )
            })?;
            let pose = Pose::from_row_major_4x4(m);
            if let Some(fault) = pose.rotation_fault() {
                return Err(Error::data(
                    path,
                    format!("object {key}: symmetries_discrete[{i}]: {fault}"),
                ));
            }
            symmetries_discrete.push(pose);
        }
        let mut symmetries_continuous = Vec::new();
        for (i, s) in self.symmetries_continuous.iter().enumerate() {
            let (Ok(axis), Ok(offset)) = (
                <[f64; 3]>::try_from(s.axis.as_slice()),
                <[f64; 3]>::try_from(s.offset.as_slice()),
            ) else {
                return Err(Error::data(
                    path,
                    format!(
                        "object {key}: symmetries_continuous[{i}] needs 3-value axis and offset"
                    ),
                ));
            };
            let axis = Vector3::from(axis);
            let axis_ok = axis.norm().is_finite() && axis.norm() > 0.0;
            if !axis_ok || !offset.iter().all(|v| v.is_finite()) {
                return Err(Error::data(
                    path,
                    format!("object {key}: symmetries_continuous[{i}] has a zero or NaN axis"),
                ));
            }
            symmetries_continuous.push(ContinuousSymmetry {
                axis,
                offset: Vector3::from(offset),
            });
        }
        Ok(ModelInfo {
            diameter: self.diameter,
            symmetries_discrete,
            symmetries_continuous,
        })
    }
}

/// Parses a rotation and translation of a ground-truth record.
pub(super) fn gt_pose(path: &Path, what: &str, r: &[f64], t: &[f64]) -> Result<Pose> {
    let r: &[f64; 9] = r.try_into().map_err(|_| {
        Error::data(
            path,
            format!("{what}: cam_R_m2c has {} values, expected 9", r.len()),
        )
    })?;
    let t: &[f64; 3] = t.try_into().map_err(|_| {
        Error::data(
            path,
            format!("{what}: cam_t_m2c has {} values, expected 3", t.len()),
        )
    })?;
    let pose = Pose::from_row_major(r, t);
    if let Some(fault) = pose.rotation_fault() {
        return Err(Error::data(path, format!("{what}: {fault}")));
    }
    Ok(pose)
}

/// Parses a camera matrix record.
pub(super) fn camera_matrix(path: &Path, what: &str, k: &[f64]) -> Result<crate::math::Matrix3> {
    let k: &[f64; 9] = k.try_into().map_err(|_| {
        Error::data(
            path,
            format!("{what}: cam_K has {} values, expected 9", k.len()),
        )
    })?;
    if !k.iter().all(|v| v.is_finite()) || k[0] <= 0.0 || k[4] <= 0.0 {
        return Err(Error::data(
            path,
            format!("{what}: cam_K is not a valid camera matrix"),
        ));
    }
    Ok(Camera::k_from_row_major(k))
}

/// Parses a decimal id key of a JSON or YAML map.
pub(super) fn parse_id(path: &Path, key: &str) -> Result<u32> {
    key.trim().parse().map_err(|_| {
        Error::data(
            path,
            format!("key '{key}' is not a non-negative integer id"),
        )
    })
}
