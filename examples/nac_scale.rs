//! Is NAC held back in the pouring model by its step size? Runs fig5 row 7 (NAC,
//! combined, 6 epochs, 20 runs, seed 1) with learning-rate probing intervals from the
//! paper's [0.1, 1] up to 10⁵ times that, and with σ_N = 3 and 30 besides the paper's 10.
//! Every line under each Fisher-matrix reading (`NacConfig.fisher`: `Σ ηηᵀ`, the printed
//! `Σ ηδᵀ`, the episodic regression). Prints the median test cost after 2 and 4 epochs,
//! the median [q1, q3] after 6 (quartiles as in `pourlab experiment fig5`) and how many
//! runs end ≤ 0.5.
//! `cargo run --release --example nac_scale` (README, "Results").

// an example of the core, not the core: it may read files, print and time (clippy.toml)
#![allow(clippy::disallowed_methods, clippy::disallowed_types, clippy::disallowed_macros)]

use pourlab::experiments::{learning, summary};
use pourlab::learn::nac::{NacConfig, NacFisher};
use pourlab::learn::schedule::{ScheduleConfig, ShapeConfig};

const RUNS: u64 = 20;
const SEED: u64 = 1;
const EPOCHS: usize = 6;

/// `(γ_min, γ_max, σ_N)` of each line.
const GRID: [(f64, f64, f64); 10] = [
    (0.1, 1.0, 10.0),
    (1.0, 10.0, 10.0),
    (10.0, 100.0, 10.0),
    (100.0, 1000.0, 10.0),
    (1000.0, 10000.0, 10.0),
    (10000.0, 100000.0, 10.0),
    (10.0, 100.0, 30.0),
    (100.0, 1000.0, 30.0),
    (1000.0, 10000.0, 3.0),
    (1000.0, 10000.0, 30.0),
];

/// Test costs of every run after each epoch, `[run][epoch]`.
fn test_costs(lo: f64, hi: f64, sigma: f64, fisher: NacFisher) -> Result<Vec<Vec<f64>>, String> {
    let cfg = ScheduleConfig {
        shape: ShapeConfig::Nac(NacConfig { gamma_min: lo, gamma_max: hi, sigma, fisher, ..NacConfig::default() }),
        epochs: EPOCHS,
        ..ScheduleConfig::default()
    };
    (0..RUNS)
        .map(|r| {
            let res = learning::run(&cfg, SEED, r).map_err(|e| e.to_string())?;
            res.epoch_tests
                .iter()
                .enumerate()
                .map(|(e, c)| c.ok_or_else(|| format!("run {r}: no test cost after epoch {}", e + 1)))
                .collect()
        })
        .collect()
}

fn main() -> Result<(), String> {
    let lines: Vec<(NacFisher, (f64, f64, f64))> =
        NacFisher::ALL.iter().flat_map(|f| GRID.iter().map(move |g| (*f, *g))).collect();
    // one thread per line; each line is deterministic on its own
    let results: Vec<Result<Vec<Vec<f64>>, String>> = std::thread::scope(|s| {
        let handles: Vec<_> =
            lines.iter().map(|&(f, (lo, hi, sigma))| s.spawn(move || test_costs(lo, hi, sigma, f))).collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|_| Err("a worker panicked".into()))).collect()
    });
    for (&(fisher, (lo, hi, sigma)), costs) in lines.iter().zip(results) {
        let costs = costs?;
        let after = |epoch: usize| -> Vec<f64> { costs.iter().filter_map(|run| run.get(epoch - 1).copied()).collect() };
        let (q1, med, q3) = summary::quartiles(&after(EPOCHS));
        let good = after(EPOCHS).iter().filter(|c| **c <= 0.5).count();
        println!(
            "{}: gamma_N [{lo}, {hi}] sigma_N {sigma}: after 2 {:.3}, after 4 {:.3}, after {EPOCHS} {med:.3} [{q1:.3}, {q3:.3}], {good}/{RUNS} runs <= 0.5",
            fisher.name(),
            summary::quartiles(&after(2)).1,
            summary::quartiles(&after(4)).1,
        );
    }
    Ok(())
}
