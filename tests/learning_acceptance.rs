//! Acceptance of the learning experiments against the papers' findings. These run the
//! real fig5 rows in the pouring model with the CLI's default seed, so the README's table
//! and these assertions agree.

use pourlab::experiments::learning::{self, Fig5Row, fig5_rows};
use pourlab::learn::nac::{NacConfig, NacFisher};
use pourlab::learn::schedule::ShapeConfig;

const SEED: u64 = 1;
const RUNS: u64 = 20;

fn final_costs(row: &Fig5Row) -> Vec<f64> {
    let last = row.snapshots[2];
    (0..RUNS)
        .map(|r| {
            let res = learning::run(&row.config, SEED, r).expect("run completes");
            res.epoch_tests[last - 1].expect("simulated readings are never missing")
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    0.5 * (v[v.len() / 2 - 1] + v[v.len() / 2])
}

fn row(n: usize) -> Fig5Row {
    fig5_rows().into_iter().find(|r| r.row == n).expect("row exists")
}

/// RAS Fig. 5 row 5 (σ_P = 30, γ_P = 10, combined): after 9 epochs the median test cost is
/// at most 0.1 and at least 18 of 20 runs are at most 0.5.
#[test]
fn fig5_row5_converges_to_near_zero_spill() {
    let costs = final_costs(&row(5));
    let good = costs.iter().filter(|c| **c <= 0.5).count();
    let m = median(costs.clone());
    assert!(m <= 0.1, "median {m}: {costs:?}");
    assert!(good >= 18, "{good}/20 runs ≤ 0.5: {costs:?}");
}

/// RAS §3.1: NAC does not reach the stable convergence of PI² in the final epochs.
#[test]
fn nac_ends_worse_than_pi2() {
    let nac = median(final_costs(&row(7)));
    let pi2 = median(final_costs(&row(5)));
    assert!(nac > 2.0 * pi2, "NAC {nac} vs PI² {pi2}");
}

/// README, "NAC is worse at the end": with its acceleration noise reaching the rollout,
/// NAC's step size dominates. With RAS's γ_N ∈ [0.1, 1] and RAS's reward (the amount
/// poured per step) it stays near where it started (measured median 1.72 after 6 epochs);
/// with γ_N ∈ [10⁴, 10⁵] it learns (0.95), and still ends worse than PI² (row 5).
#[test]
fn nac_learns_only_with_learning_rates_far_above_the_papers() {
    let paper = median(final_costs(&row(7)));
    let mut large = row(7);
    large.config.shape =
        ShapeConfig::Nac(NacConfig { gamma_min: 10_000.0, gamma_max: 100_000.0, ..NacConfig::default() });
    let large = median(final_costs(&large));
    let pi2 = median(final_costs(&row(5)));
    assert!(paper > 1.5, "NAC with γ_N ∈ [0.1, 1] reached {paper}");
    assert!(large < paper - 0.5, "NAC with γ_N ∈ [10⁴, 10⁵] reached only {large} (paper's γ_N: {paper})");
    assert!(large > pi2, "NAC {large} vs PI² {pi2}");
}

/// README, the Fisher-matrix readings re-measured: with RAS's γ_N ∈ [0.1, 1] no reading
/// learns (1.718, 1.708, 1.710 after 6 epochs), so row 7 and the findings that use it are
/// the same under all three; the printed and the episodic matrices learn at rates far below
/// the default's (γ_N ∈ [100, 1000]: 0.93 and 0.71, the default 1.66).
#[test]
fn every_fisher_reading_needs_rates_far_above_the_papers() {
    let with = |fisher, gamma_min, gamma_max| {
        let mut r = row(7);
        r.config.shape = ShapeConfig::Nac(NacConfig { fisher, gamma_min, gamma_max, ..NacConfig::default() });
        median(final_costs(&r))
    };
    for fisher in NacFisher::ALL {
        let paper = with(fisher, 0.1, 1.0);
        assert!(paper > 1.5, "{}: NAC with γ_N ∈ [0.1, 1] reached {paper}", fisher.name());
    }
    let default = with(NacFisher::BaselineRegression, 100.0, 1000.0);
    for fisher in [NacFisher::Printed, NacFisher::EpisodicRegression] {
        let m = with(fisher, 100.0, 1000.0);
        assert!(m < default - 0.5, "{}: {m} at γ_N ∈ [100, 1000] (default reading {default})", fisher.name());
    }
}

/// RAS §3.1: goal and weight learning together beat goal first, then weights.
#[test]
fn combined_beats_goal_then_shape() {
    let combined = median(final_costs(&row(5)));
    let sequential = median(final_costs(&row(6)));
    assert!(combined < sequential, "combined {combined} vs goal-then-shape {sequential}");
}

/// RAS §3.1: σ_P = 10 is stable but far from optimal.
#[test]
fn small_noise_learns_little() {
    let small = median(final_costs(&row(9)));
    assert!(small > 1.0, "σ_P = 10 reached {small}");
}
