//! Pose from point correspondences: weighted least squares (Kabsch, with
//! the reflection guard of Umeyama).
//!
//! Minimises `sum_k w_k |R m_k + t - s_k|²` over rotations `R` and
//! translations `t`: with the weighted centroids `m̄`, `s̄` and
//! `H = sum_k w_k (m_k - m̄)(s_k - s̄)ᵀ = U Σ Vᵀ`,
//! `R = V diag(1, 1, det(V Uᵀ)) Uᵀ` and `t = s̄ - R m̄`.

use crate::math::{Matrix3, Point3, Pose, Vector3};

/// Why no pose fits the correspondences.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FitFailure {
    /// Fewer than three correspondences have a positive, finite weight.
    TooFewPoints,
    /// The weighted points are (nearly) collinear: the rotation about their
    /// line is undetermined.
    Collinear,
}

impl FitFailure {
    /// The reason, in words.
    pub fn reason(self) -> &'static str {
        match self {
            FitFailure::TooFewPoints => "fewer than three weighted correspondences",
            FitFailure::Collinear => "the weighted correspondences are collinear",
        }
    }
}

/// The rigid pose mapping `model` points onto `scene` points with the least
/// weighted squared error. Correspondences with a weight that is not
/// positive and finite are ignored.
pub fn fit_pose(model: &[Point3], scene: &[Point3], weights: &[f64]) -> Result<Pose, FitFailure> {
    let used: Vec<usize> = (0..model.len().min(scene.len()).min(weights.len()))
        .filter(|&i| weights[i] > 0.0 && weights[i].is_finite())
        .collect();
    if used.len() < 3 {
        return Err(FitFailure::TooFewPoints);
    }
    let total: f64 = used.iter().map(|&i| weights[i]).sum();
    let centroid = |points: &[Point3]| -> Vector3 {
        used.iter()
            .map(|&i| points[i].coords * weights[i])
            .sum::<Vector3>()
            / total
    };
    let (m_bar, s_bar) = (centroid(model), centroid(scene));
    let mut h = Matrix3::zeros();
    for &i in &used {
        h += weights[i] * (model[i].coords - m_bar) * (scene[i].coords - s_bar).transpose();
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(FitFailure::Collinear);
    };
    let mut singular = svd.singular_values.as_slice().to_vec();
    singular.sort_by(|a, b| b.total_cmp(a));
    if singular[1] <= 1e-9 * singular[0].max(f64::MIN_POSITIVE) {
        return Err(FitFailure::Collinear);
    }
    let v = v_t.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let rotation = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    let translation = s_bar - rotation * m_bar;
    Ok(Pose {
        rotation,
        translation,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn collinear_and_too_few_points_are_refused() {
        let line: Vec<Point3> = (0..5)
            .map(|i| Point3::new(f64::from(i), 0.0, 0.0))
            .collect();
        assert_eq!(
            fit_pose(&line, &line, &[1.0; 5]),
            Err(FitFailure::Collinear)
        );
        assert_eq!(
            fit_pose(&line, &line, &[1.0, 1.0, 0.0, f64::NAN, -1.0]),
            Err(FitFailure::TooFewPoints)
        );
    }
}
