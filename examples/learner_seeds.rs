//! Are the sample-efficient learner's parameters tuned to seed 1? Runs the combined task
//! (goal y, z by VFA + shape φ, the `experiment compare` set-up) with the paper's PI²
//! (σ 30, γ 10), the sample-efficient learner (mirrored PI²-CMA with its goal learning, restart and
//! sequential selection)
//! and the paper's PI² with that goal learning and restart under seeds 1–5, 20 runs each
//! (seed 1 is among the seeds the parameters were chosen on, `examples/learner_search.rs`;
//! 2–5 are held out), and prints per learner
//! and seed the median final test cost and the trials to a test cost ≤ 0.1 (median over
//! runs, runs that never get there counted as never; and how many runs reach it).
//!
//! `cargo run --release --example learner_seeds` (README, "Fewer pours"); a learner can
//! be given as a RON `ShapeConfig` and epoch count instead: `cargo run --release --example
//! learner_seeds -- 'Pi2Cma((sigma: 30))' 9 1,2`.
//!
//! `cargo run --release --example learner_seeds -- --ablations` runs every learner of
//! `experiment compare` but NAC on the 20 seeds the parameters were chosen and checked on
//! (1, 11–19, 21–30; 400 runs each) and prints, pooled over them, the runs reaching a test
//! cost ≤ 0.1, the mean over seeds of the median trials to get there, and the mean of the
//! median final test costs: the README's "what makes the difference", with more runs
//! than one seed's 20 can give.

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

/// Seeds 1, 11–19 (the search) and 21–30 (the check of its pick).
const STUDY_SEEDS: [u64; 20] = [1, 11, 12, 13, 14, 15, 16, 17, 18, 19, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30];

fn ablations() -> Result<(), String> {
    println!(
        "| learner | runs reaching {REACH} (of 400) | trials to ≤ {REACH}, mean of the seeds' medians | final test cost, mean of the seeds' medians |"
    );
    println!("| --- | --- | --- | --- |");
    for (name, cfg) in learning::efficient_methods().into_iter().filter(|(n, _)| *n != "nac") {
        let (mut reached, mut trials, mut finals) = (0, 0.0, 0.0);
        let mut never = 0;
        for seed in STUDY_SEEDS {
            let rs = runs(&cfg, seed)?;
            let last: Vec<f64> = rs.iter().filter_map(|r| r.epoch_tests.last().copied().flatten()).collect();
            finals += summary::quartiles(&last).1;
            let (reach, n) = summary::reach_over_runs(&rs, REACH);
            reached += n;
            match reach {
                Some(m) => trials += m,
                None => never += 1,
            }
        }
        let n = STUDY_SEEDS.len() as f64;
        let trials = if never == 0 { format!("{:.1}", trials / n) } else { format!("never on {never} seeds") };
        println!("| {name} | {reached} | {trials} | {:.3} |", finals / n);
    }
    Ok(())
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("--ablations") {
        return ablations();
    }
    let mut learners: Vec<(String, ScheduleConfig)> = learning::efficient_methods()
        .into_iter()
        .filter(|(name, _)| ["pi2", learning::EFFICIENT, "pi2 with pi2-cma's goal learning and restart"].contains(name))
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
            let reach = reach.map_or_else(|| "never".to_string(), |m| format!("{m}"));
            println!("| {name} | {seed} | {med:.3} [{q1:.3}, {q3:.3}] | {reach} | {reached}/{RUNS} |");
        }
    }
    Ok(())
}
