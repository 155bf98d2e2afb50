//! Keypoint voting (paper section III-C): RANSAC over the lines that the
//! points and their predicted unit vectors define.
//!
//! Each hypothesis is the least-squares closest point to the lines of three
//! random points and their vectors,
//! `h = (sum (I - v vᵀ))⁻¹ sum (I - v vᵀ) p`. A point votes for `h` when
//! the cosine between `h - p` and its vector is at least `theta` (the
//! vector points from the point to the keypoint, `(x_k - p) / |x_k - p|`).
//! The hypothesis with the most votes wins (the first drawn among equals),
//! and its vote count is the keypoint's weight.
//!
//! Speed: votes are counted in `f32` over structure-of-arrays coordinates
//! relative to the points' centroid, without square roots
//! (`d·v >= 0` and `(d·v)² >= theta² |d|²`). With `confidence < 1`, drawing
//! stops early, as in PVNet and classic adaptive RANSAC: once the best
//! hypothesis has an inlier fraction `w`, `log(1 - confidence) / log(1 - w³)`
//! hypotheses have, with that confidence, drawn one triple of inliers, so no
//! more are drawn than that (and never more than `hypotheses`). With
//! `confidence = 1` exactly `hypotheses` are drawn, the paper's fixed-M rule.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::math::{Matrix3, Point3, Vector3};

/// Settings of the voting.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VotingSettings {
    /// The most hypotheses drawn per keypoint (the paper's M).
    pub hypotheses: usize,
    /// Cosine threshold of a vote (the paper's theta).
    pub theta: f64,
    /// RANSAC confidence of the early stop; 1 draws all `hypotheses`.
    pub confidence: f64,
    /// Re-estimate the winner by least squares over the lines that voted for it.
    pub refine: bool,
}

impl Default for VotingSettings {
    fn default() -> Self {
        VotingSettings {
            hypotheses: DEFAULT_HYPOTHESES,
            theta: DEFAULT_THETA,
            confidence: DEFAULT_CONFIDENCE,
            refine: false,
        }
    }
}

/// The paper's number of hypotheses per keypoint.
pub const DEFAULT_HYPOTHESES: usize = 128;
/// The paper's vote threshold on the cosine.
pub const DEFAULT_THETA: f64 = 0.999;
/// Default confidence of the early stop.
pub const DEFAULT_CONFIDENCE: f64 = 0.99;

/// Smallest determinant of `sum (I - v vᵀ)` over three lines that still
/// defines a point: below it the lines are (nearly) parallel.
const MIN_LINES_DETERMINANT: f64 = 1e-6;

/// A voted keypoint.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VotedKeypoint {
    /// The keypoint in the camera frame (mm).
    pub position: Point3,
    /// Its votes (the weight in the pose fit).
    pub votes: u32,
    /// Hypotheses drawn.
    pub hypotheses: u32,
}

/// Why a keypoint could not be voted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VotingFailure {
    /// Fewer than three points have a usable (finite, non-zero) vector.
    TooFewVectors,
    /// Every drawn triple of lines was (nearly) parallel.
    ParallelLines,
    /// No point voted for any hypothesis.
    NoVotes,
}

impl VotingFailure {
    /// The reason, in words.
    pub fn reason(self) -> &'static str {
        match self {
            VotingFailure::TooFewVectors => "fewer than three points with a usable vector",
            VotingFailure::ParallelLines => "every drawn triple of lines is (nearly) parallel",
            VotingFailure::NoVotes => "no point voted for any hypothesis",
        }
    }
}

/// The lines of one keypoint, relative to the points' centroid, as
/// structure-of-arrays for counting votes.
struct Lines {
    origin: Point3,
    /// Points relative to `origin` (f64 for hypotheses and refinement).
    points: Vec<Vector3>,
    /// Unit vectors.
    vectors: Vec<Vector3>,
    px: Vec<f32>,
    py: Vec<f32>,
    pz: Vec<f32>,
    vx: Vec<f32>,
    vy: Vec<f32>,
    vz: Vec<f32>,
}

impl Lines {
    /// The usable lines: finite points with finite, non-zero vectors
    /// (normalised here).
    fn new(points: &[Point3], vectors: impl Iterator<Item = Vector3>) -> Lines {
        let mut kept_points = Vec::with_capacity(points.len());
        let mut kept_vectors = Vec::with_capacity(points.len());
        for (p, v) in points.iter().zip(vectors) {
            let n = v.norm();
            if n.is_finite() && n > 1e-6 && p.coords.iter().all(|c| c.is_finite()) {
                kept_points.push(*p);
                kept_vectors.push(v / n);
            }
        }
        let origin = if kept_points.is_empty() {
            Point3::origin()
        } else {
            Point3::from(
                kept_points.iter().map(|p| p.coords).sum::<Vector3>() / kept_points.len() as f64,
            )
        };
        let points: Vec<Vector3> = kept_points.iter().map(|p| p - origin).collect();
        let column = |values: &[Vector3], axis: usize| -> Vec<f32> {
            values.iter().map(|v| v[axis] as f32).collect()
        };
        Lines {
            origin,
            px: column(&points, 0),
            py: column(&points, 1),
            pz: column(&points, 2),
            vx: column(&kept_vectors, 0),
            vy: column(&kept_vectors, 1),
            vz: column(&kept_vectors, 2),
            points,
            vectors: kept_vectors,
        }
    }

    fn len(&self) -> usize {
        self.points.len()
    }

    /// The votes for `h` (relative to `origin`).
    fn count_votes(&self, h: &Vector3, theta_sq: f32) -> u32 {
        let h = [h.x as f32, h.y as f32, h.z as f32];
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { self.count_votes_avx2(h, theta_sq) };
        }
        self.count_votes_portable(h, theta_sq)
    }

    /// [`Lines::count_votes`] compiled for AVX2 (8 lanes). Without FMA, so
    /// every lane rounds as the portable code does: the same votes on any CPU.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn count_votes_avx2(&self, h: [f32; 3], theta_sq: f32) -> u32 {
        self.count_votes_portable(h, theta_sq)
    }

    #[inline(always)]
    fn count_votes_portable(&self, [hx, hy, hz]: [f32; 3], theta_sq: f32) -> u32 {
        let n = self.px.len();
        let (px, py, pz) = (&self.px[..n], &self.py[..n], &self.pz[..n]);
        let (vx, vy, vz) = (&self.vx[..n], &self.vy[..n], &self.vz[..n]);
        let mut votes = 0u32;
        for i in 0..n {
            let (dx, dy, dz) = (hx - px[i], hy - py[i], hz - pz[i]);
            let dot = dx * vx[i] + dy * vy[i] + dz * vz[i];
            let norm_sq = dx * dx + dy * dy + dz * dz;
            votes += u32::from(dot > 0.0 && dot * dot >= theta_sq * norm_sq);
        }
        votes
    }

    /// Whether line `i` votes for `h`, in the precision of the count.
    fn votes_for(&self, i: usize, h: &Vector3, theta_sq: f32) -> bool {
        let d = [
            h.x as f32 - self.px[i],
            h.y as f32 - self.py[i],
            h.z as f32 - self.pz[i],
        ];
        let dot = d[0] * self.vx[i] + d[1] * self.vy[i] + d[2] * self.vz[i];
        dot > 0.0 && dot * dot >= theta_sq * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    }
}

/// The least-squares closest point to lines `p_i + s v_i` (unit `v_i`), or
/// `None` when they are (nearly) parallel.
pub fn closest_point_to_lines(
    lines: impl IntoIterator<Item = (Vector3, Vector3)>,
    min_determinant: f64,
) -> Option<Vector3> {
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for (p, v) in lines {
        let m = Matrix3::identity() - v * v.transpose();
        a += m;
        b += m * p;
    }
    if a.determinant() < min_determinant {
        return None;
    }
    a.try_inverse().map(|inv| inv * b)
}

/// Votes one keypoint from `points` (camera frame, mm) and their vectors
/// towards it, with a generator seeded by `seed`.
pub fn vote_keypoint(
    points: &[Point3],
    vectors: impl Iterator<Item = Vector3>,
    settings: &VotingSettings,
    seed: u64,
) -> Result<VotedKeypoint, VotingFailure> {
    let lines = Lines::new(points, vectors);
    let n = lines.len();
    if n < 3 {
        return Err(VotingFailure::TooFewVectors);
    }
    let theta_sq = (settings.theta.max(0.0) * settings.theta.max(0.0)) as f32;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut best: Option<(Vector3, u32)> = None;
    let mut required = settings.hypotheses;
    let mut drawn = 0usize;
    while drawn < required {
        drawn += 1;
        let Some(h) = closest_point_to_lines(
            distinct_triple(&mut rng, n).map(|i| (lines.points[i], lines.vectors[i])),
            MIN_LINES_DETERMINANT,
        ) else {
            continue;
        };
        let votes = lines.count_votes(&h, theta_sq);
        if best.is_none_or(|(_, v)| votes > v) {
            best = Some((h, votes));
            if settings.confidence < 1.0 {
                required = required.min(hypotheses_needed(
                    f64::from(votes) / n as f64,
                    settings.confidence,
                ));
            }
        }
    }
    let (mut h, votes) = best.ok_or(VotingFailure::ParallelLines)?;
    if votes == 0 {
        return Err(VotingFailure::NoVotes);
    }
    if settings.refine {
        let inliers = (0..n).filter(|&i| lines.votes_for(i, &h, theta_sq));
        if let Some(refined) = closest_point_to_lines(
            inliers.map(|i| (lines.points[i], lines.vectors[i])),
            MIN_LINES_DETERMINANT,
        ) {
            h = refined;
        }
    }
    Ok(VotedKeypoint {
        position: lines.origin + h,
        votes,
        hypotheses: drawn as u32,
    })
}

/// Three distinct indices below `n` (at least 3), uniformly.
fn distinct_triple(rng: &mut ChaCha8Rng, n: usize) -> [usize; 3] {
    let a = rng.random_range(0..n);
    let mut b = rng.random_range(0..n - 1);
    if b >= a {
        b += 1;
    }
    let (lo, hi) = (a.min(b), a.max(b));
    let mut c = rng.random_range(0..n - 2);
    if c >= lo {
        c += 1;
    }
    if c >= hi {
        c += 1;
    }
    [a, b, c]
}

/// Hypotheses needed to draw, with probability `confidence`, at least one
/// triple of inliers when a fraction `inlier_fraction` of lines are inliers.
pub fn hypotheses_needed(inlier_fraction: f64, confidence: f64) -> usize {
    let good_triple = inlier_fraction.clamp(0.0, 1.0).powi(3);
    if good_triple >= 1.0 {
        return 1;
    }
    if good_triple <= 0.0 {
        return usize::MAX;
    }
    let needed = (1.0 - confidence).ln() / (1.0 - good_triple).ln();
    if needed.is_finite() {
        needed.ceil().max(1.0) as usize
    } else {
        usize::MAX
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stopping_rule_follows_the_ransac_formula() {
        assert_eq!(hypotheses_needed(1.0, 0.99), 1);
        assert_eq!(hypotheses_needed(0.0, 0.99), usize::MAX);
        // w = 0.5: 1 - 0.125 per draw; ln(0.01) / ln(0.875) = 34.5.
        assert_eq!(hypotheses_needed(0.5, 0.99), 35);
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_and_portable_counts_agree_exactly() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut r = |a: f64, b: f64| rng.random_range(a..b);
        let points: Vec<Point3> = (0..517)
            .map(|_| Point3::new(r(-80.0, 80.0), r(-80.0, 80.0), r(600.0, 800.0)))
            .collect();
        let target = Point3::new(5.0, -7.0, 690.0);
        let vectors: Vec<Vector3> = points
            .iter()
            .map(|p| (target - p).normalize() + Vector3::new(r(-0.05, 0.05), r(-0.05, 0.05), 0.0))
            .collect();
        let lines = Lines::new(&points, vectors.into_iter());
        let near = target - lines.origin;
        let mut voted = 0;
        for _ in 0..200 {
            let h = [0, 1, 2].map(|i| (near[i] + r(-4.0, 4.0)) as f32);
            let theta_sq = (0.999f32).powi(2);
            // SAFETY: AVX2 is present, checked above.
            let fast = unsafe { lines.count_votes_avx2(h, theta_sq) };
            assert_eq!(fast, lines.count_votes_portable(h, theta_sq));
            voted += fast;
        }
        assert!(voted > 1000, "{voted}");
    }

    #[test]
    fn triples_are_distinct_and_cover_every_index() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut seen = [0u32; 5];
        for _ in 0..3000 {
            let t = distinct_triple(&mut rng, 5);
            assert!(t[0] != t[1] && t[1] != t[2] && t[0] != t[2], "{t:?}");
            for i in t {
                seen[i] += 1;
            }
        }
        // Each index is in 3/5 of the triples.
        assert!(seen.iter().all(|&c| (1650..1950).contains(&c)), "{seen:?}");
    }

    #[test]
    fn parallel_lines_define_no_point() {
        let v = Vector3::x();
        let lines = [(Vector3::zeros(), v), (Vector3::y(), v), (Vector3::z(), v)];
        assert_eq!(closest_point_to_lines(lines, MIN_LINES_DETERMINANT), None);
    }
}
