//! The findings of RAS §3 and §4 as checkable criteria, evaluated under every combination
//! of the readings the paper leaves open (issue 11, items 3 and 4).
//!
//! The runs themselves are made by the caller (in parallel, with the same seeds for every
//! set-up); this module names the set-ups, applies the readings and turns the epoch test
//! costs into verdicts. Pure: no I/O.

use std::fmt::Write as _;

use crate::learn::nac::NacReward;
use crate::learn::pi2::{NoiseReading, Pi2Average};
use crate::learn::schedule::{ScheduleConfig, ShapeConfig};

use super::learning::{compare_methods, fig5_rows};
use super::summary::quartiles;

/// One combination of the open readings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Readings {
    /// PI² step 5.
    pub average: Pi2Average,
    /// σ_P as standard deviation or variance.
    pub sigma_reading: NoiseReading,
    /// σ_P of the y and z weights in the redundant set-up (φ keeps 30).
    pub redundant_yz_sigma: f64,
    /// NAC's immediate reward.
    pub nac_reward: NacReward,
}

impl Readings {
    /// The defaults of the learners' configurations (see README).
    pub fn default_readings() -> Self {
        let pi2 = crate::learn::pi2::Pi2Config::default();
        Self {
            average: pi2.average,
            sigma_reading: pi2.sigma_reading,
            redundant_yz_sigma: 3.0,
            nac_reward: crate::learn::nac::NacConfig::default().reward,
        }
    }

    /// All 16 combinations, the defaults first.
    pub fn all() -> Vec<Self> {
        let mut out = Vec::new();
        for average in [Pi2Average::Ras, Pi2Average::KernelActivation] {
            for sigma_reading in [NoiseReading::StdDev, NoiseReading::Variance] {
                for redundant_yz_sigma in [3.0, 0.3] {
                    for nac_reward in [NacReward::PouredPerStep, NacReward::NegativeCost] {
                        out.push(Self { average, sigma_reading, redundant_yz_sigma, nac_reward });
                    }
                }
            }
        }
        out
    }

    /// Short label, e.g. `ras/sd/yz3/negcost`.
    pub fn label(&self) -> String {
        format!(
            "{}/{}/yz{}/{}",
            match self.average {
                Pi2Average::Ras => "ras",
                Pi2Average::KernelActivation => "theodorou",
            },
            match self.sigma_reading {
                NoiseReading::StdDev => "sd",
                NoiseReading::Variance => "var",
            },
            self.redundant_yz_sigma,
            match self.nac_reward {
                NacReward::NegativeCost => "negcost",
                NacReward::PouredPerStep => "poured",
            }
        )
    }

    /// `cfg` under these readings.
    pub fn apply(&self, cfg: &ScheduleConfig) -> ScheduleConfig {
        let mut c = cfg.clone();
        match &mut c.shape {
            ShapeConfig::Pi2(p) => {
                p.average = self.average;
                p.sigma_reading = self.sigma_reading;
            }
            ShapeConfig::Nac(n) => n.reward = self.nac_reward,
            _ => {}
        }
        c.redundant_sigma[0] = self.redundant_yz_sigma;
        c.redundant_sigma[1] = self.redundant_yz_sigma;
        c
    }
}

/// The set-ups the findings need: fig5 rows 1–10 (`row1` … `row10`) and PoWER of
/// `compare` (`power`).
pub fn setups() -> Vec<(String, ScheduleConfig)> {
    let mut v: Vec<(String, ScheduleConfig)> =
        fig5_rows().into_iter().map(|r| (format!("row{}", r.row), r.config)).collect();
    if let Some((_, power)) = compare_methods().into_iter().find(|(n, _)| *n == "power") {
        v.push(("power".into(), power));
    }
    v
}

/// Epoch test costs of every run of every set-up: `(setup, runs[epoch])`.
pub type SetupTests = [(String, Vec<Vec<Option<f64>>>)];

/// One finding's verdict under one combination of readings.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    /// Short id (`F1` …).
    pub id: &'static str,
    /// The claim of RAS.
    pub claim: &'static str,
    /// The checkable criterion.
    pub criterion: &'static str,
    /// The numbers behind the verdict.
    pub numbers: String,
    /// Whether the criterion holds.
    pub holds: bool,
}

struct View<'a>(&'a SetupTests);

impl View<'_> {
    fn runs(&self, setup: &str) -> &[Vec<Option<f64>>] {
        self.0.iter().find(|(n, _)| n == setup).map(|(_, r)| r.as_slice()).unwrap_or(&[])
    }
    /// Test costs after `epoch` (1-based; 0 = the last) of every run; a missing test is +∞.
    fn at(&self, setup: &str, epoch: usize) -> Vec<f64> {
        self.runs(setup)
            .iter()
            .map(|r| {
                let e = if epoch == 0 { r.len() } else { epoch };
                r.get(e.wrapping_sub(1)).copied().flatten().unwrap_or(f64::INFINITY)
            })
            .collect()
    }
    fn median(&self, setup: &str, epoch: usize) -> f64 {
        quartiles(&self.at(setup, epoch)).1
    }
    fn count_above(&self, setup: &str, threshold: f64) -> usize {
        self.at(setup, 0).iter().filter(|c| **c > threshold).count()
    }
    /// Runs whose final test cost is more than `margin` above their own best test cost.
    fn regressed(&self, setup: &str, margin: f64) -> usize {
        self.runs(setup)
            .iter()
            .filter(|r| {
                let v: Vec<f64> = r.iter().map(|c| c.unwrap_or(f64::INFINITY)).collect();
                let best = v.iter().copied().fold(f64::INFINITY, f64::min);
                v.last().is_some_and(|last| *last > best + margin)
            })
            .count()
    }
    fn n(&self, setup: &str) -> usize {
        self.runs(setup).len()
    }
}

/// Every finding's verdict from the test costs of [`setups`] run under one combination
/// of readings.
pub fn evaluate(tests: &SetupTests) -> Vec<Finding> {
    let v = View(tests);
    let m = |s: &str| v.median(s, 0);
    let n = v.n("row1");
    let mut out = Vec::new();
    let min_fail = (n / 10).max(2);
    out.push(Finding {
        id: "F1",
        claim: "σ_P = 130 becomes unstable (§3.1)",
        criterion: "row 3 (σ 130, γ 1): at least max(2, N/10) runs end more than 0.5 above their own best test cost",
        numbers: format!(
            "runs regressed > 0.5: row 3 {}/{n} (row 1: {}/{n})",
            v.regressed("row3", 0.5),
            v.regressed("row1", 0.5)
        ),
        holds: v.regressed("row3", 0.5) >= min_fail,
    });
    out.push(Finding {
        id: "F2",
        claim: "γ_P = 15 becomes unstable (§3.1)",
        criterion: "row 10 (γ 15) ends with a higher median than row 5 (γ 10) and more runs above 0.5",
        numbers: format!(
            "median at the end: row 10 {:.3}, row 5 {:.3}; runs > 0.5: {} vs {}",
            m("row10"),
            m("row5"),
            v.count_above("row10", 0.5),
            v.count_above("row5", 0.5)
        ),
        holds: m("row10") > m("row5") && v.count_above("row10", 0.5) > v.count_above("row5", 0.5),
    });
    let meds = [m("row1"), m("row2"), m("row3")];
    let (lo, hi) = meds.iter().fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(*x), b.max(*x)));
    out.push(Finding {
        id: "F3",
        claim: "no essential difference between σ_P = 30, 80, 130 (§3.1)",
        criterion: "the final medians of rows 1–3 lie within a factor 2 of each other",
        numbers: format!("final medians {:.3}, {:.3}, {:.3}", meds[0], meds[1], meds[2]),
        holds: hi <= 2.0 * lo,
    });
    let early = [v.median("row1", 3), v.median("row4", 3), v.median("row5", 3)];
    out.push(Finding {
        id: "F4",
        claim: "a larger γ_P converges faster (§3.1)",
        criterion: "median after 3 epochs falls strictly from row 1 (γ 1) to row 4 (γ 3) to row 5 (γ 10)",
        numbers: format!("after 3 epochs {:.3} → {:.3} → {:.3}", early[0], early[1], early[2]),
        holds: early[0] > early[1] && early[1] > early[2],
    });
    let stable9 = v.regressed("row9", 0.1) == 0;
    out.push(Finding {
        id: "F5",
        claim: "σ_P = 10 is stable but far from optimal (§3.1)",
        criterion: "row 9 (σ 10, γ 1): no run ends more than 0.1 above its own best test cost, and its final median is above row 1's (σ 30, γ 1) and above 0.5",
        numbers: format!("row 9 final median {:.3} (stable: {stable9}), row 1 {:.3}", m("row9"), m("row1")),
        holds: stable9 && m("row9") > m("row1") && m("row9") > 0.5,
    });
    // NAC epochs are 17 trials, PI² 8: NAC after 2 epochs (34 trials) against row 5 after 4 (32)
    let (nac_early, pi2_early) = (v.median("row7", 2), v.median("row5", 4));
    out.push(Finding {
        id: "F6a",
        claim: "NAC is comparatively good early (§3.1)",
        criterion: "NAC's median after 2 epochs (34 trials) ≤ PI² row 5's after 4 epochs (32 trials)",
        numbers: format!("NAC {nac_early:.3}, PI² {pi2_early:.3}"),
        holds: nac_early <= pi2_early,
    });
    out.push(Finding {
        id: "F6b",
        claim: "NAC is worse at the end (§3.1)",
        criterion: "NAC's final median (6 epochs, 102 trials) is above PI² row 5's (9 epochs, 72 trials)",
        numbers: format!("NAC {:.3}, PI² {:.3}", m("row7"), m("row5")),
        holds: m("row7") > m("row5"),
    });
    out.push(Finding {
        id: "F7",
        claim: "goal and shape learned together beat goal first, then shape (§3.1)",
        criterion: "row 5's final median is below row 6's",
        numbers: format!("row 5 {:.3}, row 6 {:.3}", m("row5"), m("row6")),
        holds: m("row5") < m("row6"),
    });
    out.push(Finding {
        id: "F8",
        claim: "the redundant set-up learns about as well as row 5 (§3.2)",
        criterion: "row 8's final median is at most twice row 5's",
        numbers: format!("row 8 {:.3}, row 5 {:.3}", m("row8"), m("row5")),
        holds: m("row8") <= 2.0 * m("row5"),
    });
    let (pw, p5) = (m("power"), m("row5"));
    out.push(Finding {
        id: "F9",
        claim: "PI² and PoWER perform very similarly (§4.3)",
        criterion: "the final medians of PoWER and PI² row 5 lie within a factor 2 of each other",
        numbers: format!("PoWER {pw:.3}, PI² {p5:.3}"),
        holds: pw <= 2.0 * p5 && p5 <= 2.0 * pw,
    });
    out
}

/// The Markdown table: per finding the criterion, the numbers and verdict under the
/// default readings, and under how many of the combinations it holds (and which fail).
pub fn markdown(per_reading: &[(Readings, Vec<Finding>)], runs: usize, seed: u64) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "`pourlab experiment findings --runs {runs} --seed {seed}` ({} combinations of the readings; labels average/σ_P/yz-σ/NAC-reward):\n",
        per_reading.len()
    );
    let _ = writeln!(s, "| finding | criterion | default readings: numbers | verdict | holds under |");
    let _ = writeln!(s, "| --- | --- | --- | --- | --- |");
    let Some((_, defaults)) = per_reading.first() else {
        return s;
    };
    for (i, f) in defaults.iter().enumerate() {
        let holds: Vec<&Readings> =
            per_reading.iter().filter(|(_, fs)| fs.get(i).is_some_and(|x| x.holds)).map(|(r, _)| r).collect();
        let _ = writeln!(
            s,
            "| {} {} | {} | {} | {} | {}/{} |",
            f.id,
            f.claim,
            f.criterion,
            f.numbers,
            if f.holds { "reproduces" } else { "does not" },
            holds.len(),
            per_reading.len()
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sixteen_combinations_defaults_first() {
        let all = Readings::all();
        assert_eq!(all.len(), 16);
        assert_eq!(all[0], Readings::default_readings());
        let cfg = all[15].apply(&setups()[0].1);
        assert_eq!(cfg.redundant_sigma, [0.3, 0.3, 30.0]);
        match cfg.shape {
            ShapeConfig::Pi2(p) => assert_eq!(p.average, Pi2Average::KernelActivation),
            _ => unreachable!("row 1 is PI²"),
        }
        // the default readings leave every set-up as it is
        for (_, c) in setups() {
            assert_eq!(Readings::default_readings().apply(&c), c);
        }
    }

    #[test]
    fn verdicts_follow_the_numbers() {
        let run = |costs: &[f64]| costs.iter().map(|c| Some(*c)).collect::<Vec<_>>();
        let mut tests: Vec<(String, Vec<Vec<Option<f64>>>)> = Vec::new();
        for (name, _) in setups() {
            // everything flat at 0.5 except what each case sets
            tests.push((name, vec![run(&[0.5; 9]); 4]));
        }
        let set = |tests: &mut Vec<(String, Vec<Vec<Option<f64>>>)>, name: &str, runs: Vec<Vec<Option<f64>>>| {
            if let Some(t) = tests.iter_mut().find(|(n, _)| n == name) {
                t.1 = runs;
            }
        };
        let mut unstable = [0.5; 9];
        unstable[8] = 1.5;
        set(&mut tests, "row3", vec![run(&[0.5; 9]), run(&[0.5; 9]), run(&unstable), run(&unstable)]);
        set(&mut tests, "row6", vec![run(&[0.9; 9]); 4]);
        let f = evaluate(&tests);
        let get = |id: &str| f.iter().find(|x| x.id == id).map(|x| x.holds);
        assert_eq!(get("F1"), Some(true)); // 2 of 4 runs of row 3 end 1.0 above their best
        assert_eq!(get("F5"), Some(false)); // row 9 flat at 0.5: stable, but not above 0.5
        assert_eq!(get("F7"), Some(true)); // 0.5 < 0.9
        assert_eq!(get("F4"), Some(false)); // flat: not strictly falling
        assert_eq!(get("F9"), Some(true));
        let md = markdown(&[(Readings::default_readings(), f)], 4, 1);
        assert!(md.contains("| F1 σ_P = 130 becomes unstable (§3.1) |"));
    }
}
