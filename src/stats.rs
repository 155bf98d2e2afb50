//! Uncertainty of accuracies: seeded percentile-bootstrap intervals and the
//! exact McNemar test for two methods scored on the same targets.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A two-sided interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    /// Lower end.
    pub low: f64,
    /// Upper end.
    pub high: f64,
}

/// The percentile-bootstrap interval of a `statistic` of `values` (their
/// mean, an area under a curve) at `level` (0.95 for 95 %), from
/// `resamples` resamples drawn with a generator seeded by `seed`. The ends
/// are the `(1 - level) / 2` and `(1 + level) / 2` quantiles of the
/// resampled statistics (nearest rank). `None` without values or resamples.
pub fn bootstrap_interval_of(
    values: &[f64],
    resamples: usize,
    level: f64,
    seed: u64,
    statistic: impl Fn(&[f64]) -> f64,
) -> Option<Interval> {
    let n = values.len();
    if n == 0 || resamples == 0 {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut sample = vec![0.0; n];
    let mut accuracies: Vec<f64> = (0..resamples)
        .map(|_| {
            for s in &mut sample {
                *s = values[rng.random_range(0..n)];
            }
            statistic(&sample)
        })
        .collect();
    accuracies.sort_by(f64::total_cmp);
    let rank = |q: f64| {
        let r = (q * resamples as f64).ceil() as usize;
        accuracies[r.clamp(1, resamples) - 1]
    };
    Some(Interval {
        low: rank((1.0 - level) / 2.0),
        high: rank((1.0 + level) / 2.0),
    })
}

/// The two-sided exact McNemar test: with `b` targets that only method A
/// gets right and `c` that only method B gets right, the probability under
/// "both are equally good" of a split at least as uneven:
/// `min(1, 2 P(X <= min(b, c)))` for `X ~ Binomial(b + c, 1/2)`; 1 when
/// `b + c = 0`.
pub fn mcnemar_exact(b: u64, c: u64) -> f64 {
    let n = b + c;
    if n == 0 {
        return 1.0;
    }
    let k = b.min(c);
    // log P(X = i) = log C(n, i) - n log 2, summed in the log domain.
    let ln2n = n as f64 * std::f64::consts::LN_2;
    let mut log_choose = 0.0f64;
    let mut terms = Vec::with_capacity(k as usize + 1);
    for i in 0..=k {
        if i > 0 {
            log_choose += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        terms.push(log_choose - ln2n);
    }
    let max = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let tail = max.exp() * terms.iter().map(|t| (t - max).exp()).sum::<f64>();
    (2.0 * tail).min(1.0)
}

/// The discordant counts of two methods' outcomes on the same targets:
/// `(only a right, only b right)`.
pub fn discordant(a: &[bool], b: &[bool]) -> (u64, u64) {
    a.iter().zip(b).fold((0, 0), |(x, y), (&p, &q)| {
        (x + u64::from(p && !q), y + u64::from(q && !p))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mcnemar_matches_textbook_values() {
        // b = 10, c = 2: 2 (C(12,0) + C(12,1) + C(12,2)) / 2^12 = 158 / 4096.
        assert!((mcnemar_exact(10, 2) - 158.0 / 4096.0).abs() < 1e-15);
        assert_eq!(mcnemar_exact(2, 10), mcnemar_exact(10, 2));
        // Balanced splits and no discordant pairs say nothing.
        assert_eq!(mcnemar_exact(5, 5), 1.0);
        assert_eq!(mcnemar_exact(0, 0), 1.0);
        // b = 0, c = 6: 2 / 64.
        assert!((mcnemar_exact(0, 6) - 2.0 / 64.0).abs() < 1e-15);
        // b = 1, c = 7: 2 (1 + 8) / 256 = 0.0703125, where the chi-squared
        // approximation (4.5, p = 0.034) would call the difference significant.
        assert!((mcnemar_exact(1, 7) - 0.0703125).abs() < 1e-12);
        // Large counts do not underflow: b = 600, c = 400.
        let p = mcnemar_exact(600, 400);
        assert!(p > 0.0 && p < 1e-9, "{p}");
    }

    #[test]
    fn bootstrap_intervals_are_seeded_and_near_the_normal_approximation() {
        let mean = |sample: &[f64]| sample.iter().sum::<f64>() / sample.len() as f64;
        let bootstrap_interval =
            |v: &[f64], n, level, seed| bootstrap_interval_of(v, n, level, seed, mean);
        let outcomes: Vec<f64> = (0..1000).map(|i| f64::from(u8::from(i % 5 != 0))).collect(); // p = 0.8
        let a = bootstrap_interval(&outcomes, 2000, 0.95, 7).unwrap();
        assert_eq!(Some(a), bootstrap_interval(&outcomes, 2000, 0.95, 7));
        // 0.8 +- 1.96 sqrt(0.8 * 0.2 / 1000) = [0.7752, 0.8248].
        assert!(
            (a.low - 0.7752).abs() < 0.006 && (a.high - 0.8248).abs() < 0.006,
            "{a:?}"
        );
        let all = bootstrap_interval(&[1.0; 40], 500, 0.95, 1).unwrap();
        assert_eq!((all.low, all.high), (1.0, 1.0));
        assert_eq!(bootstrap_interval(&[], 500, 0.95, 1), None);
    }

    #[test]
    fn discordant_pairs_are_counted_each_way() {
        let a = [true, true, false, false, true];
        let b = [true, false, true, false, false];
        assert_eq!(discordant(&a, &b), (2, 1));
    }
}
