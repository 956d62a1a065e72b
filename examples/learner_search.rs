//! The search that chose the sample-efficient learner's parameters
//! (`experiments::learning::efficient`): reads one `ScheduleConfig` in RON per line from
//! standard input, runs each on the combined task, 20 runs per seed, and prints a
//! tab-separated line: runs that reach a test cost ≤ 0.1 within the run (of 20 × seeds),
//! runs that reach it within 24 trials (the goal's median), the mean over seeds of the
//! median trials to get there (never = 99), the mean of the median final test cost, the
//! configuration, and per seed `final median/q3, trials, runs` (the median unrounded).
//!
//! The candidates came from `examples/learner_search_configs.py` (Python's seeded
//! `random`, ranges in the script), the seeds are the tuning seeds 1 and 11–19 unless
//! `SEEDS` says otherwise; the pick was checked on 21–30, and seeds 2–5 are held out
//! (`examples/learner_seeds.rs`):
//!
//! ```text
//! python3 examples/learner_search_configs.py broad 1 600 > c1.txt
//! python3 examples/learner_search_configs.py focused 2 600 > c2.txt
//! cat c1.txt c2.txt | cargo run --release --example learner_search > tuning.txt   # ≈ 4 min
//! sort -t$'\t' -k1,1nr -k3,3n tuning.txt | head
//! python3 examples/learner_search_configs.py mirrored 5 150 \
//!     | cargo run --release --example learner_search > mirrored.txt   # ≈ 1 min
//! ```
//!
//! The second search chose mirrored sampling with 6 explorations per epoch (the third of
//! its hand-made lines: 193 of 200 runs reach 0.1, in 25.9 trials; the one candidate with
//! more runs, 194, needs 31.5).
//!
//! The ratio of sequential selection was then chosen from that pick's line with
//! `sequential_ratio:R` appended inside its outer parentheses, for R = 0, 0.2, 0.3, 0.4,
//! 0.5, 0.6, 0.8 and 1.0 (README, "Fewer pours").

// an example of the core, not the core: it may read files, print and time (clippy.toml)
#![allow(clippy::disallowed_methods, clippy::disallowed_types, clippy::disallowed_macros)]

use pourlab::experiments::{learning, summary};
use pourlab::learn::schedule::ScheduleConfig;
use std::io::BufRead;

fn main() -> Result<(), String> {
    let seeds: Vec<u64> = std::env::var("SEEDS")
        .unwrap_or_else(|_| "1,11,12,13,14,15,16,17,18,19".into())
        .split(',')
        .map(|s| s.parse().map_err(|e| format!("SEEDS: {s}: {e}")))
        .collect::<Result<_, _>>()?;
    for a in std::io::stdin().lock().lines() {
        let a = a.map_err(|e| e.to_string())?;
        let cfg: ScheduleConfig = match ron::from_str(&a) {
            Ok(c) => c,
            Err(e) => {
                println!("ERR {a} {e}");
                continue;
            }
        };
        let mut line = String::new();
        let mut tot = 0;
        let mut fast = 0;
        let mut meds = vec![];
        let mut finals = vec![];
        for &seed in &seeds {
            let rs = (0..20u64)
                .map(|r| learning::run(&cfg, seed, r))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| format!("{a}: {e}"))?;
            let last: Vec<f64> = rs.iter().filter_map(|r| r.epoch_tests.last().copied().flatten()).collect();
            let (_q1, med, q3) = summary::quartiles(&last);
            let (reach, reached) = summary::reach_over_runs(&rs, 0.1);
            tot += reached;
            fast += rs.iter().filter(|r| summary::trials_to_reach(r, 0.1).is_some_and(|t| t <= 24)).count();
            meds.push(reach.unwrap_or(99.0));
            finals.push(med);
            line += &format!(" s{seed}:{med:.3}/{q3:.3},{},{reached}", reach.map_or("nv".into(), |m| format!("{m}")));
        }
        let n = seeds.len() as f64;
        println!(
            "{tot}\t{fast}\t{:.1}\t{:.4}\t{a}\t{line}",
            meds.iter().sum::<f64>() / n,
            finals.iter().sum::<f64>() / n
        );
    }
    Ok(())
}
