//! Pose-error metrics and BOP scoring, computed as the reference toolkits do
//! (see `CONVENTIONS.md` beside the project and the docs of each function).
//!
//! - [`pose_error`]: ADD, ADD-S in both directions, rotation and translation
//!   error, 2D projection error, MSSD, MSPD.
//! - [`symmetry`]: the symmetry transformations of a model (BOP's
//!   discretisation of continuous symmetries).
//! - [`nearest`]: the nearest-vertex search structure behind ADD-S.
//! - `matching`: BOP's greedy one-to-one matching, recall and average
//!   recall.
//!
//! All distances are in millimetres, projections in pixels, angles in degrees.

pub(crate) mod delaunay;
pub(crate) mod matching;
pub mod nearest;
pub mod pose_error;
pub mod symmetry;
pub(crate) mod voronoi_grid;
pub mod vsd;

/// The mean of `values` summed as numpy sums a contiguous float64 array
/// (pairwise summation with an eight-way unrolled base case), so that means
/// match the BOP toolkit's `np.mean` to the last bit.
pub fn numpy_mean(values: &[f64]) -> f64 {
    numpy_sum(values) / values.len() as f64
}

/// numpy's pairwise summation of a contiguous float64 array.
pub fn numpy_sum(a: &[f64]) -> f64 {
    const BLOCK: usize = 128;
    let n = a.len();
    if n < 8 {
        let mut res = 0.0;
        for &x in a {
            res += x;
        }
        res
    } else if n <= BLOCK {
        let mut r = [a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]];
        let mut i = 8;
        while i < n - n % 8 {
            for (j, rj) in r.iter_mut().enumerate() {
                *rj += a[i + j];
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        while i < n {
            res += a[i];
            i += 1;
        }
        res
    } else {
        let mut half = n / 2;
        half -= half % 8;
        numpy_sum(&a[..half]) + numpy_sum(&a[half..])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numpy_sum_equals_the_exact_sum_on_integers() {
        for n in [0usize, 1, 7, 8, 9, 15, 16, 127, 128, 129, 1000, 4097] {
            let v: Vec<f64> = (0..n).map(|i| i as f64).collect();
            assert_eq!(
                numpy_sum(&v),
                (n * n.saturating_sub(1) / 2) as f64,
                "n = {n}"
            );
        }
    }

    #[test]
    fn numpy_sum_groups_like_numpy() {
        // 0.1 added ten times: numpy's pairwise order gives 1.0 exactly here
        // where a left-to-right loop gives 0.9999999999999999.
        let v = [0.1; 10];
        let sequential: f64 = v.iter().sum();
        assert_eq!(sequential, 0.9999999999999999);
        assert_eq!(
            numpy_sum(&v),
            ((0.1f64 + 0.1) + (0.1 + 0.1)) * 2.0 + 0.1 + 0.1
        );
    }
}
