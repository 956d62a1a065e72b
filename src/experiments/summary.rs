//! Statistics the figures and the README tables are made of.

use super::learning::RunResult;

/// `(q1, median, q3)` of the finite values (linear interpolation); NaN when empty.
pub fn quartiles(values: &[f64]) -> (f64, f64, f64) {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| !x.is_nan()).collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    v.sort_by(f64::total_cmp);
    (percentile_of_sorted(&v, 0.25), percentile_of_sorted(&v, 0.5), percentile_of_sorted(&v, 0.75))
}

/// The `p`-quantile, `p` in [0, 1], of non-empty sorted values by linear interpolation
/// between the neighbours of position `p (n − 1)`; when the upper neighbour is infinite, it,
/// whenever the position lies past the lower one.
fn percentile_of_sorted(v: &[f64], p: f64) -> f64 {
    let pos = p * (v.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    if lo == hi || v[hi] == v[lo] || v[hi].is_infinite() {
        if pos - lo as f64 > 0.0 { v[hi] } else { v[lo] }
    } else {
        v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
    }
}

/// `(median, mean)` of `values` (the median of the finite ones, as [`quartiles`]); both
/// NaN when empty.
pub fn median_and_mean(values: &[f64]) -> (f64, f64) {
    let mean = if values.is_empty() { f64::NAN } else { values.iter().sum::<f64>() / values.len() as f64 };
    (quartiles(values).1, mean)
}

/// Quartiles of `values` padded with +∞ up to `total` entries (runs that never got there).
pub fn quartiles_padded(values: &[f64], total: usize) -> (f64, f64, f64) {
    let mut v = values.to_vec();
    v.resize(total.max(values.len()), f64::INFINITY);
    quartiles(&v)
}

/// For every epoch: the number of trials used up to and including its test (1-based),
/// and the epoch's test cost.
pub fn test_trials(res: &RunResult) -> Vec<(usize, Option<f64>)> {
    res.epoch_tests
        .iter()
        .enumerate()
        .map(|(e, c)| {
            let last = res.trials.iter().filter(|t| t.epoch == e).map(|t| t.index + 1).max().unwrap_or(0);
            (last, *c)
        })
        .collect()
}

/// Trials used until the first epoch whose test cost is at most `threshold`.
pub fn trials_to_reach(res: &RunResult, threshold: f64) -> Option<usize> {
    test_trials(res).into_iter().find(|(_, c)| c.is_some_and(|c| c <= threshold)).map(|(t, _)| t)
}

/// Sample efficiency over runs: the median of the trials each run needed to reach a test
/// cost ≤ `threshold` (runs that never do count as +∞, so the median is `None` when half or
/// more never get there), and how many runs reach it.
pub fn reach_over_runs(runs: &[RunResult], threshold: f64) -> (Option<f64>, usize) {
    let reach: Vec<f64> = runs.iter().filter_map(|r| trials_to_reach(r, threshold).map(|t| t as f64)).collect();
    let median = summary_median_padded(&reach, runs.len());
    (median, reach.len())
}

fn summary_median_padded(values: &[f64], total: usize) -> Option<f64> {
    let m = quartiles_padded(values, total).1;
    m.is_finite().then_some(m)
}

/// The 95 % percentile bootstrap interval of the mean of `b − a` over paired samples
/// `pairs` = `(a, b)` (Efron & Tibshirani 1993, *An Introduction to the Bootstrap*, §13.3
/// for the percentile interval, §14.4 for paired data): `resamples` times, the pairs
/// resampled with replacement to their number, the mean of their differences; then the
/// 2.5th and 97.5th percentiles of those means (as [`quartiles`] interpolates). The
/// resampling draws from the core's generator seeded with `seed`, so the interval is the
/// same on every machine. `None` without pairs or with `resamples` 0. With few, skewed
/// samples the percentile interval is only approximate (their BCa interval, ch. 14,
/// corrects for that; it is not done here).
pub fn bootstrap_paired_mean_difference(pairs: &[(f64, f64)], resamples: usize, seed: u64) -> Option<(f64, f64)> {
    if pairs.is_empty() || resamples == 0 {
        return None;
    }
    let n = pairs.len();
    let mut r = crate::rng::seeded(seed);
    let mut d: Vec<f64> = (0..resamples)
        .map(|_| {
            (0..n)
                .map(|_| {
                    let (a, b) = pairs[((crate::rng::uniform(&mut r) * n as f64) as usize).min(n - 1)];
                    b - a
                })
                .sum::<f64>()
                / n as f64
        })
        .collect();
    d.sort_by(f64::total_cmp);
    Some((percentile_of_sorted(&d, 0.025), percentile_of_sorted(&d, 0.975)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pairs that all differ by 2 give 2 at both ends; one pair of 20 differing by 78 g, the
    /// others by 0, gives [0, 11.7] g: a resample leaves that pair out with probability
    /// (19/20)²⁰ = 0.36 (so the 2.5th percentile is 0), and holds it 3 times or more with
    /// 0.075 but 4 times or more with only 0.016 (so the 97.5th is 3 × 78 / 20) — whatever
    /// the pairs' own levels, which a paired resampling cancels. The same seed, the same
    /// interval.
    #[test]
    fn the_paired_bootstrap_interval_by_hand() {
        let shifted: Vec<(f64, f64)> = (0..7).map(|i| (i as f64, i as f64 + 2.0)).collect();
        assert_eq!(bootstrap_paired_mean_difference(&shifted, 100, 1), Some((2.0, 2.0)));
        let mut one_bad: Vec<(f64, f64)> = (0..19).map(|i| (i as f64, i as f64)).collect();
        one_bad.push((5.0, 83.0));
        let (lo, hi) = bootstrap_paired_mean_difference(&one_bad, 10_000, 7).unwrap();
        assert!(lo.abs() < 1e-9, "{lo}");
        assert!((hi - 11.7).abs() < 1e-9, "{hi}");
        assert_eq!(
            bootstrap_paired_mean_difference(&one_bad, 1000, 3),
            bootstrap_paired_mean_difference(&one_bad, 1000, 3)
        );
        assert_eq!(bootstrap_paired_mean_difference(&[], 100, 1), None);
        assert_eq!(bootstrap_paired_mean_difference(&one_bad, 0, 1), None);
    }

    #[test]
    fn quartiles_of_known_values() {
        assert_eq!(quartiles(&[1.0, 2.0, 3.0, 4.0, 5.0]), (2.0, 3.0, 4.0));
        assert_eq!(quartiles(&[4.0, 1.0]), (1.75, 2.5, 3.25));
        assert!(quartiles(&[]).1.is_nan());
        assert_eq!(quartiles_padded(&[1.0], 3).1, f64::INFINITY);
    }

    #[test]
    fn reach_over_runs_counts_runs_and_pads_the_median() {
        use crate::learn::schedule::{Stage, TrialRecord};
        // a run of 3 epochs of 2 trials each with the given test costs
        let run = |tests: [Option<f64>; 3]| RunResult {
            trials: (0..6)
                .map(|i| TrialRecord {
                    index: i,
                    epoch: i / 2,
                    stage: if i % 2 == 1 { Stage::Test } else { Stage::Explore(0) },
                    goal: [0.0; 3],
                    cost: Some(1.0),
                    reward: Some(0.0),
                })
                .collect(),
            epoch_tests: tests.to_vec(),
            before: Vec::new(),
            after: Vec::new(),
            final_goal: [0.0; 3],
            final_weights: [Vec::new(), Vec::new(), Vec::new()],
            vfa: None,
            skipped_updates: Vec::new(),
        };
        let fast = run([Some(0.05), Some(0.01), Some(0.01)]); // reaches after 2 trials
        let slow = run([Some(1.0), None, Some(0.1)]); // after 6 (≤ 0.1 counts)
        let never = run([Some(1.0), Some(0.5), Some(0.2)]);
        assert_eq!(reach_over_runs(&[fast.clone(), slow.clone(), never.clone()], 0.1), (Some(6.0), 2));
        assert_eq!(reach_over_runs(&[fast.clone(), slow], 0.1), (Some(4.0), 2));
        assert_eq!(reach_over_runs(&[fast, never.clone(), never], 0.1), (None, 1));
        assert_eq!(reach_over_runs(&[], 0.1), (None, 0));
    }
}
