//! Statistics the figures and the README tables are made of.

use super::learning::RunResult;

/// `(q1, median, q3)` of the finite values (linear interpolation); NaN when empty.
pub fn quartiles(values: &[f64]) -> (f64, f64, f64) {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| !x.is_nan()).collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    v.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let pos = p * (v.len() - 1) as f64;
        let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
        if lo == hi || v[hi] == v[lo] || v[hi].is_infinite() {
            if pos - lo as f64 > 0.0 { v[hi] } else { v[lo] }
        } else {
            v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
        }
    };
    (q(0.25), q(0.5), q(0.75))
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quartiles_of_known_values() {
        assert_eq!(quartiles(&[1.0, 2.0, 3.0, 4.0, 5.0]), (2.0, 3.0, 4.0));
        assert_eq!(quartiles(&[4.0, 1.0]), (1.75, 2.5, 3.25));
        assert!(quartiles(&[]).1.is_nan());
        assert_eq!(quartiles_padded(&[1.0], 3).1, f64::INFINITY);
    }
}
