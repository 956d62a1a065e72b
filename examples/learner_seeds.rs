//! Are the sample-efficient learner's parameters tuned to seed 1? Runs the combined task
//! (goal y, z by VFA + shape φ, the `experiment compare` set-up) with the paper's PI²
//! (σ 30, γ 10), PI²-CMA and PI²-CMA without adaptation and reuse under seeds 1–5, 20 runs each (seed 1
//! is the one the parameters were chosen on, 2–5 are held out), and prints per learner
//! and seed the median final test cost and the trials to a test cost ≤ 0.1 (median over
//! runs, runs that never get there counted as never; and how many runs reach it).
//!
//! `cargo run --release --example learner_seeds` (README, "Fewer pours"); a learner can
//! be given as a RON `ShapeConfig` and epoch count instead: `cargo run --release --example
//! learner_seeds -- 'Pi2Cma((sigma: 30))' 9 1,2`.

// an example of the core, not the core: it may read files, print and time (clippy.toml)
#![allow(clippy::disallowed_methods, clippy::disallowed_types, clippy::disallowed_macros)]

use pourlab::experiments::learning::{self, RunResult};
use pourlab::experiments::summary;
use pourlab::learn::schedule::{ScheduleConfig, ShapeConfig};

const RUNS: u64 = 20;
const REACH: f64 = 0.1;

fn runs(cfg: &ScheduleConfig, seed: u64) -> Result<Vec<RunResult>, String> {
    (0..RUNS).map(|r| learning::run(cfg, seed, r).map_err(|e| e.to_string())).collect()
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut learners: Vec<(String, ScheduleConfig)> = learning::efficient_methods()
        .into_iter()
        .filter(|(name, _)| ["pi2", learning::EFFICIENT, "pi2-cma, neither"].contains(name))
        .map(|(n, c)| (n.to_string(), c))
        .collect();
    let mut seeds = vec![1, 2, 3, 4, 5];
    if let Some(shape) = args.first() {
        let shape: ShapeConfig = ron::from_str(shape).map_err(|e| format!("the learner {shape}: {e}"))?;
        let epochs = args.get(1).map_or(Ok(9), |e| e.parse::<usize>()).map_err(|e| e.to_string())?;
        learners = vec![(args[0].clone(), ScheduleConfig { shape, epochs, ..ScheduleConfig::default() })];
    }
    if let Some(list) = args.get(2) {
        seeds = list.split(',').map(|s| s.parse::<u64>().map_err(|e| e.to_string())).collect::<Result<_, _>>()?;
    }
    println!("| learner | seed | median final test cost [q1, q3] | trials to ≤ {REACH} (median) | runs reaching |");
    println!("| --- | --- | --- | --- | --- |");
    for (name, cfg) in &learners {
        for &seed in &seeds {
            let rs = runs(cfg, seed)?;
            let last: Vec<f64> = rs.iter().filter_map(|r| r.epoch_tests.last().copied().flatten()).collect();
            let (q1, med, q3) = summary::quartiles(&last);
            let (reach, reached) = summary::reach_over_runs(&rs, REACH);
            let reach = reach.map_or_else(|| "never".to_string(), |m| format!("{m:.0}"));
            println!("| {name} | {seed} | {med:.3} [{q1:.3}, {q3:.3}] | {reach} | {reached}/{RUNS} |");
        }
    }
    Ok(())
}
