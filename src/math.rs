//! The geometry vocabulary shared by every module.
//!
//! Frame convention, written down once: a [`Pose`] maps points from the
//! object-model frame to the camera frame, `x_cam = R x_model + t`, with `t`
//! in millimetres and the camera frame of OpenCV (x right, y down, z forward).

use nalgebra as na;

/// Scalar type of all geometry (f64, so that errors match the BOP toolkit's
/// float64 arithmetic to 1e-6 relative or better).
pub type Real = f64;
/// A point in 3D.
pub type Point3 = na::Point3<Real>;
/// A vector in 3D.
pub type Vector3 = na::Vector3<Real>;
/// A 3x3 matrix.
pub type Matrix3 = na::Matrix3<Real>;

/// How far `R Rᵀ` may be from the identity (largest absolute entry of the
/// difference) before a rotation is rejected as not orthonormal. The real
/// LM-O ground truth is up to 9.6e-3 away (348 of its 1517 rotations exceed
/// 1e-3), so 2e-2 accepts real annotations and float32 estimates and still
/// rejects scaled (by 2 % or more) or sheared matrices.
pub const ORTHONORMAL_TOLERANCE: Real = 2e-2;

/// A rigid transformation from the model frame to the camera frame.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    /// Rotation `R` (row-major in files).
    pub rotation: Matrix3,
    /// Translation `t` in millimetres.
    pub translation: Vector3,
}

impl Pose {
    /// The identity transformation.
    pub fn identity() -> Self {
        Pose {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// Builds a pose from a row-major rotation and a translation.
    pub fn from_row_major(r: &[Real; 9], t: &[Real; 3]) -> Self {
        Pose {
            rotation: Matrix3::from_row_slice(r),
            translation: Vector3::new(t[0], t[1], t[2]),
        }
    }

    /// Builds a pose from a row-major 4x4 homogeneous matrix (as in BOP's
    /// `symmetries_discrete`).
    pub fn from_row_major_4x4(m: &[Real; 16]) -> Self {
        Pose {
            rotation: Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]),
            translation: Vector3::new(m[3], m[7], m[11]),
        }
    }

    /// The rotation as nine row-major values.
    pub fn rotation_row_major(&self) -> [Real; 9] {
        let r = &self.rotation;
        [
            r[(0, 0)],
            r[(0, 1)],
            r[(0, 2)],
            r[(1, 0)],
            r[(1, 1)],
            r[(1, 2)],
            r[(2, 0)],
            r[(2, 1)],
            r[(2, 2)],
        ]
    }

    /// Maps a model point into the camera frame: `R x + t`.
    #[inline]
    pub fn transform_point(&self, x: &Point3) -> Point3 {
        Point3::from(self.rotation * x.coords + self.translation)
    }

    /// Maps a camera-frame point back into the model frame: `Rᵀ (y - t)`.
    #[inline]
    pub fn inverse_transform_point(&self, y: &Point3) -> Point3 {
        Point3::from(self.rotation.tr_mul(&(y.coords - self.translation)))
    }

    /// The inverse transformation, camera to model frame. Uses the true
    /// matrix inverse, so that it undoes a slightly non-orthonormal rotation
    /// (float32 estimates) exactly; the transpose where `R` is singular.
    pub fn inverse(&self) -> Pose {
        let rotation = self
            .rotation
            .try_inverse()
            .unwrap_or_else(|| self.rotation.transpose());
        Pose {
            rotation,
            translation: -(rotation * self.translation),
        }
    }

    /// The composition `self ∘ other` (apply `other` first).
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    /// True when every entry of the rotation and translation is finite.
    pub fn is_finite(&self) -> bool {
        self.rotation.iter().all(|v| v.is_finite())
            && self.translation.iter().all(|v| v.is_finite())
    }

    /// Checks that the rotation is a proper rotation: finite, orthonormal
    /// within [`ORTHONORMAL_TOLERANCE`] and with a positive determinant.
    /// Returns a short description of the fault otherwise.
    pub fn rotation_fault(&self) -> Option<String> {
        if !self.is_finite() {
            return Some("pose has a NaN or infinite value".to_string());
        }
        let defect = (self.rotation * self.rotation.transpose() - Matrix3::identity()).amax();
        if defect > ORTHONORMAL_TOLERANCE {
            return Some(format!(
                "rotation is not orthonormal (max |R R^T - I| = {defect:.3e}, tolerance {ORTHONORMAL_TOLERANCE:.0e})"
            ));
        }
        if self.rotation.determinant() <= 0.0 {
            return Some("rotation is a reflection (det R <= 0)".to_string());
        }
        None
    }
}

/// Pinhole camera intrinsics and image size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// The 3x3 intrinsic matrix `K` (pixels).
    pub k: Matrix3,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Factor that turns depth-image values into millimetres.
    pub depth_scale: Real,
}

impl Camera {
    /// The LINEMOD / Occlusion LINEMOD camera (640 x 480).
    pub fn linemod() -> Self {
        Camera {
            k: Matrix3::new(
                572.4114, 0.0, 325.2611, 0.0, 573.57043, 242.04899, 0.0, 0.0, 1.0,
            ),
            width: 640,
            height: 480,
            depth_scale: 1.0,
        }
    }

    /// The focal lengths and principal point `(fx, fy, cx, cy)` (skew is
    /// ignored, as back-projection in DenseFusion and the BOP toolkit does).
    pub fn intrinsics(&self) -> (Real, Real, Real, Real) {
        (
            self.k[(0, 0)],
            self.k[(1, 1)],
            self.k[(0, 2)],
            self.k[(1, 2)],
        )
    }

    /// `K` as nine row-major values (BOP `cam_K`).
    pub fn k_row_major(&self) -> [Real; 9] {
        let k = &self.k;
        std::array::from_fn(|i| k[(i / 3, i % 3)])
    }

    /// Builds `K` from nine row-major values (BOP `cam_K`).
    pub fn k_from_row_major(values: &[Real; 9]) -> Matrix3 {
        Matrix3::from_row_slice(values)
    }

    /// Projects a camera-frame point to pixel coordinates: `(K y)_{xy} / (K y)_z`.
    #[inline]
    pub fn project(&self, y: &Point3) -> [Real; 2] {
        let h = self.k * y.coords;
        [h.x / h.z, h.y / h.z]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_transform_undoes_transform() {
        let r = na::Rotation3::from_euler_angles(0.3, -1.2, 2.0).into_inner();
        let pose = Pose {
            rotation: r,
            translation: Vector3::new(10.0, -20.0, 800.0),
        };
        let x = Point3::new(1.0, 2.0, 3.0);
        let back = pose.inverse_transform_point(&pose.transform_point(&x));
        assert!((back - x).norm() < 1e-12);
        assert!(pose.rotation_fault().is_none());
    }

    #[test]
    fn rotation_fault_names_scaled_reflected_and_nan_rotations() {
        let mut pose = Pose::identity();
        pose.rotation *= 1.1;
        assert!(pose.rotation_fault().unwrap().contains("orthonormal"));
        let mut pose = Pose::identity();
        pose.rotation[(2, 2)] = -1.0;
        assert!(pose.rotation_fault().unwrap().contains("reflection"));
        let mut pose = Pose::identity();
        pose.translation.x = Real::NAN;
        assert!(pose.rotation_fault().unwrap().contains("NaN"));
    }

    #[test]
    fn four_by_four_matrix_reads_rotation_and_translation() {
        let m = [
            1.0, 0.0, 0.0, 5.0, 0.0, 1.0, 0.0, 6.0, 0.0, 0.0, 1.0, 7.0, 0.0, 0.0, 0.0, 1.0,
        ];
        let pose = Pose::from_row_major_4x4(&m);
        assert_eq!(pose.translation, Vector3::new(5.0, 6.0, 7.0));
        assert_eq!(pose.rotation, Matrix3::identity());
    }
}
