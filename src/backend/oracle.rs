//! The oracle backend: the ground-truth unit vectors, optionally with
//! angular noise and outliers, for ablations of the voting and pose stages.
//!
//! For each point `p` and keypoint `x_k` (at the ground-truth pose) the
//! exact vector is `(x_k - p) / |x_k - p|`. With probability `outliers` it
//! is replaced by a direction drawn uniformly on the sphere. Otherwise, with
//! `sigma_deg > 0`, it is tilted by an angular error whose two components
//! in the plane perpendicular to it are independent Gaussians of standard
//! deviation `sigma_deg` (so the angle between the exact and the noisy
//! vector is Rayleigh-distributed, with median 1.177 sigma). The generator is
//! seeded per instance from `seed`, so results do not depend on the thread
//! count or the order of instances.

use std::collections::BTreeMap;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::DirectionModel;
use crate::dataset::{ImageGt, ImageId};
use crate::error::{Error, Result};
use crate::keypoints::KeypointsFile;
use crate::math::{Point3, Vector3};
use crate::observation::{Observation, instance_seed};

/// Settings of the oracle.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OracleSettings {
    /// Standard deviation of each angular error component (deg).
    pub sigma_deg: f64,
    /// Fraction of vectors replaced by random directions.
    pub outliers: f64,
    /// Seed of the noise.
    pub seed: u64,
}

/// Mixed into the seed so that the noise and the point sampling of the same
/// seed are independent streams.
const NOISE_STREAM: u64 = 0x6F72_6163_6C65;

impl OracleSettings {
    /// Parses `sigma_deg=S,outliers=F,seed=N` (any subset, any order; empty
    /// for no noise).
    pub fn parse(text: &str) -> Result<Self> {
        let mut settings = OracleSettings::default();
        for item in text.split(',').filter(|s| !s.is_empty()) {
            let (key, value) = item.split_once('=').ok_or_else(|| {
                Error::Config(format!(
                    "oracle setting '{item}' is not KEY=VALUE (keys: sigma_deg, outliers, seed)"
                ))
            })?;
            let number = || {
                value
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| {
                        Error::Config(format!("oracle setting {key}: '{value}' is not a number"))
                    })
            };
            match key {
                "sigma_deg" => {
                    settings.sigma_deg = number()?;
                    if settings.sigma_deg < 0.0 {
                        return Err(Error::Config(format!(
                            "oracle setting sigma_deg: {value} is negative"
                        )));
                    }
                }
                "outliers" => {
                    settings.outliers = number()?;
                    if !(0.0..=1.0).contains(&settings.outliers) {
                        return Err(Error::Config(format!(
                            "oracle setting outliers: {value} is not between 0 and 1"
                        )));
                    }
                }
                "seed" => {
                    settings.seed = value.parse().map_err(|_| {
                        Error::Config(format!(
                            "oracle setting seed: '{value}' is not a non-negative integer"
                        ))
                    })?;
                }
                _ => {
                    return Err(Error::Config(format!(
                        "unknown oracle setting '{key}' (keys: sigma_deg, outliers, seed)"
                    )));
                }
            }
        }
        Ok(settings)
    }

    /// The specification, in full.
    pub fn describe(&self) -> String {
        format!(
            "oracle:sigma_deg={},outliers={},seed={}",
            self.sigma_deg, self.outliers, self.seed
        )
    }
}

/// The oracle over a dataset's ground truth.
pub struct Oracle<'a> {
    settings: OracleSettings,
    images: &'a BTreeMap<ImageId, ImageGt>,
    keypoints: &'a KeypointsFile,
}

impl<'a> Oracle<'a> {
    /// An oracle for the ground truth of `images`, voting for `keypoints`.
    pub fn new(
        settings: OracleSettings,
        images: &'a BTreeMap<ImageId, ImageGt>,
        keypoints: &'a KeypointsFile,
    ) -> Self {
        Oracle {
            settings,
            images,
            keypoints,
        }
    }

    fn vectors(&self, observation: &Observation) -> Result<Vec<[f32; 3]>> {
        let missing = || {
            Error::Config(format!(
                "oracle: scene {} image {} has no ground truth instance {} of object {}",
                observation.image.scene_id,
                observation.image.im_id,
                observation.gt_id,
                observation.obj_id
            ))
        };
        let instance = self
            .images
            .get(&observation.image)
            .and_then(|image| image.instances.get(observation.gt_id))
            .ok_or_else(missing)?;
        let entry = self
            .keypoints
            .objects
            .get(&observation.obj_id)
            .ok_or_else(|| {
                Error::Config(format!(
                    "oracle: the keypoints have no object {}",
                    observation.obj_id
                ))
            })?;
        let keypoints: Vec<Point3> = entry
            .keypoints
            .iter()
            .map(|&k| instance.pose.transform_point(&Point3::from(k)))
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(instance_seed(
            self.settings.seed ^ NOISE_STREAM,
            observation.image,
            observation.gt_id,
        ));
        let sigma = self.settings.sigma_deg.to_radians();
        let mut out = Vec::with_capacity(observation.sampled.points.len() * keypoints.len());
        for p in &observation.sampled.points {
            for k in &keypoints {
                let exact = (k - p).try_normalize(0.0).unwrap_or_else(Vector3::zeros);
                let v = if self.settings.outliers > 0.0
                    && rng.random::<f64>() < self.settings.outliers
                {
                    random_direction(&mut rng)
                } else if sigma > 0.0 {
                    tilt(&exact, sigma, &mut rng)
                } else {
                    exact
                };
                out.push([v.x as f32, v.y as f32, v.z as f32]);
            }
        }
        Ok(out)
    }
}

/// A direction uniform on the sphere.
fn random_direction(rng: &mut ChaCha8Rng) -> Vector3 {
    loop {
        let v = Vector3::from_fn(|_, _| StandardNormal.sample(rng));
        if let Some(unit) = v.try_normalize(1e-12) {
            return unit;
        }
    }
}

/// `v` (unit) tilted by a Gaussian angular error of `sigma` (rad) per
/// perpendicular component.
fn tilt(v: &Vector3, sigma: f64, rng: &mut ChaCha8Rng) -> Vector3 {
    let helper = if v.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let a = v.cross(&helper).normalize();
    let b = v.cross(&a);
    let g1: f64 = StandardNormal.sample(rng);
    let g2: f64 = StandardNormal.sample(rng);
    let (e1, e2) = (g1 * sigma, g2 * sigma);
    let angle = (e1 * e1 + e2 * e2).sqrt();
    if angle == 0.0 {
        return *v;
    }
    let axis = (a * e1 + b * e2) / angle;
    v * angle.cos() + axis * angle.sin()
}

impl DirectionModel for Oracle<'_> {
    fn keypoint_count(&self) -> usize {
        self.keypoints.k + 1
    }

    fn crop_size(&self) -> Option<(usize, usize)> {
        None
    }

    fn batch_size(&self) -> usize {
        1
    }

    fn predict(&self, batch: &[&Observation]) -> Result<Vec<Vec<[f32; 3]>>> {
        batch.iter().map(|o| self.vectors(o)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_parse_in_any_order_and_describe_themselves() {
        let s = OracleSettings::parse("outliers=0.2,sigma_deg=2,seed=7").unwrap();
        assert_eq!(
            s,
            OracleSettings {
                sigma_deg: 2.0,
                outliers: 0.2,
                seed: 7
            }
        );
        assert_eq!(s.describe(), "oracle:sigma_deg=2,outliers=0.2,seed=7");
        assert_eq!(
            OracleSettings::parse("").unwrap(),
            OracleSettings::default()
        );
        assert!(OracleSettings::parse("seed=-1").is_err());
        assert!(OracleSettings::parse("sigma_deg").is_err());
    }

    #[test]
    fn tilted_vectors_have_the_stated_angular_spread() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let v = Vector3::new(0.3, -0.4, 0.866).normalize();
        let sigma = 2f64.to_radians();
        let mut angles: Vec<f64> = (0..20_000)
            .map(|_| {
                let t = tilt(&v, sigma, &mut rng);
                assert!((t.norm() - 1.0).abs() < 1e-12);
                t.dot(&v).clamp(-1.0, 1.0).acos()
            })
            .collect();
        angles.sort_by(f64::total_cmp);
        // Rayleigh median: sigma sqrt(2 ln 2).
        let median = angles[angles.len() / 2];
        let expected = sigma * (2.0 * 2f64.ln()).sqrt();
        assert!(
            (median / expected - 1.0).abs() < 0.03,
            "{median} vs {expected}"
        );
    }
}
