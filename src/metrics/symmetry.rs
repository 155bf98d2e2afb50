//! Symmetry transformations of a model, as BOP's
//! `misc.get_symmetry_transformations` builds them.

use crate::dataset::ModelInfo;
use crate::math::{Matrix3, Pose, Vector3};

/// The step BOP uses to discretise continuous symmetries (the largest
/// fraction of the diameter that the farthest vertex travels between two
/// discretised rotations).
pub const BOP_MAX_SYM_DISC_STEP: f64 = 0.01;

/// All symmetry transformations of a model: the identity first, then the
/// discrete symmetries; each combined with every discretised rotation of each
/// continuous symmetry (`ceil(π / max_disc_step)` rotations of
/// `2π / count` about the axis through `offset`, the first being the
/// identity), as `R = R_c R_d`, `t = R_c t_d + t_c`.
pub fn symmetry_transformations(info: &ModelInfo, max_disc_step: f64) -> Vec<Pose> {
    let mut discrete = vec![Pose::identity()];
    discrete.extend(info.symmetries_discrete.iter().copied());
    let mut continuous = Vec::new();
    for sym in &info.symmetries_continuous {
        let count = (std::f64::consts::PI / max_disc_step).ceil() as usize;
        let step = 2.0 * std::f64::consts::PI / count as f64;
        for i in 0..count {
            let rotation = axis_angle_rotation(&sym.axis, i as f64 * step);
            let translation = -(rotation * sym.offset) + sym.offset;
            continuous.push(Pose {
                rotation,
                translation,
            });
        }
    }
    if continuous.is_empty() {
        return discrete;
    }
    discrete
        .iter()
        .flat_map(|d| continuous.iter().map(move |c| c.compose(d)))
        .collect()
}

/// Rotation by `angle` about `axis` (normalised), in the form
/// `cos I + (1 - cos) d dᵀ + sin [d]×`.
fn axis_angle_rotation(axis: &Vector3, angle: f64) -> Matrix3 {
    let d = axis / axis.norm();
    let (sin, cos) = angle.sin_cos();
    let skew = Matrix3::new(0.0, -d.z, d.y, d.z, 0.0, -d.x, -d.y, d.x, 0.0);
    Matrix3::identity() * cos + d * d.transpose() * (1.0 - cos) + skew * sin
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::ContinuousSymmetry;

    #[test]
    fn a_model_without_symmetries_has_only_the_identity() {
        let info = ModelInfo {
            diameter: 1.0,
            symmetries_discrete: vec![],
            symmetries_continuous: vec![],
        };
        assert_eq!(
            symmetry_transformations(&info, BOP_MAX_SYM_DISC_STEP),
            vec![Pose::identity()]
        );
    }

    #[test]
    fn a_continuous_symmetry_gives_315_rotations_that_keep_the_axis_fixed() {
        let info = ModelInfo {
            diameter: 1.0,
            symmetries_discrete: vec![],
            symmetries_continuous: vec![ContinuousSymmetry {
                axis: Vector3::new(0.0, 0.0, 2.0),
                offset: Vector3::new(1.0, 2.0, 0.0),
            }],
        };
        let syms = symmetry_transformations(&info, BOP_MAX_SYM_DISC_STEP);
        assert_eq!(syms.len(), 315);
        assert!((syms[0].rotation - Matrix3::identity()).amax() < 1e-15);
        let on_axis = crate::math::Point3::new(1.0, 2.0, 5.0);
        for s in &syms {
            assert!((s.transform_point(&on_axis) - on_axis).norm() < 1e-9);
            assert!(s.rotation_fault().is_none());
        }
    }
}
