//! The findings of RAS §3 and §4 as checkable criteria, each quoting the sentence it
//! tests, evaluated under every combination of the readings the paper leaves open, with
//! one rule for "learns", "unstable" and "significantly" for every finding
//! ([`evaluate`]); and our own comparisons, kept apart from the paper's claims.
//!
//! The runs themselves are made by the caller (in parallel, with the same seeds for every
//! set-up); this module names the set-ups, applies the readings and turns the epoch test
//! costs into verdicts. Pure: no I/O.

use std::fmt::Write as _;

use crate::learn::nac::NacReward;
use crate::learn::pi2::{NoiseReading, Pi2Average};
use crate::learn::schedule::{Mode, ScheduleConfig, ShapeConfig};

use super::learning::{compare_methods, fig5_rows};
use super::summary::quartiles;

/// One combination of the open readings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Readings {
    /// How PI² step 5 averages the per-time-step updates: RAS as printed or Theodorou 2010.
    pub average: Pi2Average,
    /// σ_P as standard deviation or variance.
    pub sigma_reading: NoiseReading,
    /// σ_P of the y and z weights in the redundant set-up (φ keeps 30).
    pub redundant_yz_sigma: f64,
    /// NAC's immediate reward `r_t`: the volume poured per step or the negative cost.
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
        // read only by the redundant set-up: the others keep their configuration, so that
        // readings that cannot change a set-up do not count as another configuration
        if c.mode == Mode::Redundant {
            c.redundant_sigma[0] = self.redundant_yz_sigma;
            c.redundant_sigma[1] = self.redundant_yz_sigma;
        }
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

/// A verdict, with the rule that makes it (stated in [`evaluate`]'s documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The criterion holds, and the side it favours learns.
    Reproduces,
    /// The criterion does not hold.
    DoesNot,
    /// The criterion holds, but the side it favours does not learn: a comparison of two
    /// failures says nothing about the claim. Never counted as holding.
    Vacuous,
}

impl Verdict {
    /// The word in tables and prose.
    pub fn word(self) -> &'static str {
        match self {
            Self::Reproduces => "reproduces",
            Self::DoesNot => "does not",
            Self::Vacuous => "vacuous",
        }
    }
}

/// One finding's verdict under one combination of readings.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    /// Short id (`F1` …; `C1` … for our comparisons, which are not claims of RAS).
    pub id: &'static str,
    /// The claim, in short.
    pub claim: &'static str,
    /// The sentence of RAS it tests (section and words); empty for our comparisons.
    pub quote: &'static str,
    /// The test in words, over the set-ups' epoch test costs, e.g. "row 10 (γ 15) is unstable
    /// against row 5 (γ 10)".
    pub criterion: &'static str,
    /// The numbers behind the verdict.
    pub numbers: String,
    /// The outcome under the rule of [`evaluate`]; only [`Verdict::Reproduces`] counts as holding.
    pub verdict: Verdict,
    /// The set-ups the verdict reads (for counting distinct configurations).
    pub setups: &'static [&'static str],
}

impl Finding {
    /// True for [`Verdict::Reproduces`] only.
    pub fn holds(&self) -> bool {
        self.verdict == Verdict::Reproduces
    }

    /// A claim of RAS (not one of our comparisons).
    pub fn is_claim(&self) -> bool {
        !self.quote.is_empty()
    }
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
    /// The learning rule: the final median is at most half the first epoch's.
    fn learns(&self, setup: &str) -> bool {
        self.median(setup, 0) <= 0.5 * self.median(setup, 1)
    }
    /// Runs whose final test cost is more than [`UNSTABLE_MARGIN`] above their own best.
    fn regressed(&self, setup: &str) -> usize {
        self.runs(setup)
            .iter()
            .filter(|r| {
                let v: Vec<f64> = r.iter().map(|c| c.unwrap_or(f64::INFINITY)).collect();
                let best = v.iter().copied().fold(f64::INFINITY, f64::min);
                v.last().is_some_and(|last| *last > best + UNSTABLE_MARGIN)
            })
            .count()
    }
    /// The one definition of "unstable": at least max(2, N/10) runs regressed, and more
    /// than in `stable` (the row the paper holds stable).
    fn unstable_against(&self, setup: &str, stable: &str) -> bool {
        let n = self.n(setup);
        let r = self.regressed(setup);
        r >= (n / 10).max(2) && r > self.regressed(stable)
    }
    fn n(&self, setup: &str) -> usize {
        self.runs(setup).len()
    }
    /// The 95 % bootstrap interval of `median(a) − median(b)` after `epoch` (runs resampled
    /// independently, [`BOOTSTRAP_RESAMPLES`] times, a fixed seed).
    fn median_difference_interval(&self, a: &str, b: &str, epoch: usize) -> (f64, f64) {
        let (xa, xb) = (self.at(a, epoch), self.at(b, epoch));
        if xa.is_empty() || xb.is_empty() {
            return (f64::NAN, f64::NAN);
        }
        let mut rng = crate::rng::seeded(BOOTSTRAP_SEED);
        let mut pick = |x: &[f64]| -> Vec<f64> {
            (0..x.len())
                .map(|_| x[((crate::rng::uniform(&mut rng) * x.len() as f64) as usize).min(x.len() - 1)])
                .collect()
        };
        let mut d: Vec<f64> = (0..BOOTSTRAP_RESAMPLES)
            .map(|_| {
                let (ra, rb) = (pick(&xa), pick(&xb));
                quartiles(&ra).1 - quartiles(&rb).1
            })
            .collect();
        d.sort_by(f64::total_cmp);
        let q = |p: f64| d[((p * (d.len() - 1) as f64).round() as usize).min(d.len() - 1)];
        (q(0.025), q(0.975))
    }
}

/// How far above its own best test cost a run must end to count as regressed.
pub const UNSTABLE_MARGIN: f64 = 0.5;
/// Resamples of the bootstrap behind "significantly".
pub const BOOTSTRAP_RESAMPLES: usize = 2000;
const BOOTSTRAP_SEED: u64 = 0x5EED_B007;

/// `Reproduces` if `criterion` holds and `favoured` learns, `Vacuous` if it holds but the
/// favoured side does not learn, `DoesNot` otherwise.
fn verdict(criterion: bool, favoured_learns: bool) -> Verdict {
    match (criterion, favoured_learns) {
        (true, true) => Verdict::Reproduces,
        (true, false) => Verdict::Vacuous,
        (false, _) => Verdict::DoesNot,
    }
}

/// Every finding's verdict from the test costs of [`setups`] run under one combination
/// of readings, then our comparisons (`C…`, not claims of RAS).
///
/// The rules, the same for every finding:
/// * **learns**: a set-up learns when its final median test cost is at most half its
///   first epoch's. A comparison holds only if the side it favours learns; otherwise the
///   verdict is [`Verdict::Vacuous`].
/// * **unstable**: at least max(2, N/10) runs end more than [`UNSTABLE_MARGIN`] above
///   their own best test cost, and more of them than in the row the paper holds stable
///   (row 1, σ_P = 30, for σ; row 5, γ_P = 10, for γ). "Stable" is its negation.
/// * **significantly**: the 95 % bootstrap interval ([`BOOTSTRAP_RESAMPLES`] resamples of
///   the runs, a fixed seed) of the difference of medians excludes 0.
pub fn evaluate(tests: &SetupTests) -> Vec<Finding> {
    let v = View(tests);
    let m = |s: &str| v.median(s, 0);
    let learns = |s: &str| {
        let (first, last) = (v.median(s, 1), v.median(s, 0));
        if v.learns(s) {
            format!("learns: {first:.3} → {last:.3}")
        } else {
            format!("does not halve its first epoch's median: {first:.3} → {last:.3}")
        }
    };
    let mut out = Vec::new();
    out.push(Finding {
        id: "F1",
        claim: "σ_P = 130 becomes unstable",
        quote: "§3.1: \"with the highest noise (σ_P = 130) instabilities in learning are starting to emerge\"",
        criterion: "row 3 (σ 130, γ 1) is unstable against row 1 (σ 30, γ 1)",
        numbers: format!(
            "runs regressed > 0.5: row 3 {}/{}, row 1 {}/{}",
            v.regressed("row3"),
            v.n("row3"),
            v.regressed("row1"),
            v.n("row1")
        ),
        verdict: if v.unstable_against("row3", "row1") { Verdict::Reproduces } else { Verdict::DoesNot },
        setups: &["row1", "row3"],
    });
    out.push(Finding {
        id: "F2",
        claim: "γ_P = 15 becomes unstable",
        quote: "§3.1: \"learning rate γ_P = 15, which, however, started to lead to instabilities\"",
        criterion: "row 10 (γ 15) is unstable against row 5 (γ 10)",
        numbers: format!(
            "runs regressed > 0.5: row 10 {}/{}, row 5 {}/{}; final medians {:.3}, {:.3}",
            v.regressed("row10"),
            v.n("row10"),
            v.regressed("row5"),
            v.n("row5"),
            m("row10"),
            m("row5")
        ),
        verdict: if v.unstable_against("row10", "row5") { Verdict::Reproduces } else { Verdict::DoesNot },
        setups: &["row5", "row10"],
    });
    let meds = [m("row1"), m("row2"), m("row3")];
    let (lo, hi) = meds.iter().fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(*x), b.max(*x)));
    let any_learns = ["row1", "row2", "row3"].iter().any(|s| v.learns(s));
    out.push(Finding {
        id: "F3",
        claim: "no essential difference between σ_P = 30, 80, 130",
        quote: "§3.1: \"there are no essential differences between learning success in those three cases\"",
        criterion: "the final medians of rows 1–3 lie within a factor 2 of each other, and at least one of them learns",
        numbers: format!(
            "final medians {:.3}, {:.3}, {:.3} (row 1 {}, row 2 {}, row 3 {})",
            meds[0],
            meds[1],
            meds[2],
            learns("row1"),
            learns("row2"),
            learns("row3")
        ),
        verdict: verdict(hi <= 2.0 * lo, any_learns),
        setups: &["row1", "row2", "row3"],
    });
    let early = [v.median("row1", 3), v.median("row4", 3), v.median("row5", 3)];
    let (ci_lo, ci_hi) = v.median_difference_interval("row1", "row5", 3);
    out.push(Finding {
        id: "F4",
        claim: "a larger γ_P significantly increases performance",
        quote: "§3.1: \"learning performance significantly increases with increasing the learning rate\"",
        criterion: "after 3 epochs the medians fall from row 1 (γ 1) to row 4 (γ 3) to row 5 (γ 10), and the 95 % bootstrap interval of median(row 1) − median(row 5) is above 0",
        numbers: format!(
            "after 3 epochs {:.3} → {:.3} → {:.3}; row 1 − row 5: [{ci_lo:.3}, {ci_hi:.3}]; row 5 {}",
            early[0],
            early[1],
            early[2],
            learns("row5")
        ),
        verdict: verdict(early[0] > early[1] && early[1] > early[2] && ci_lo > 0.0, v.learns("row5")),
        setups: &["row1", "row4", "row5"],
    });
    let stable9 = !v.unstable_against("row9", "row1");
    out.push(Finding {
        id: "F5",
        claim: "σ_P = 10 is very stable but far from optimal",
        quote: "§3.1: \"Trials with σ_P = 10 (not shown in the histograms), showed very stable but far from optimal performance\"",
        criterion: "row 9 (σ 10, γ 1) is not unstable against row 1, and its final median is above row 5's (the best row) and above 0.5",
        numbers: format!(
            "row 9: {}/{} runs regressed > 0.5 (row 1 {}), final median {:.3}; row 5 {:.3}",
            v.regressed("row9"),
            v.n("row9"),
            v.regressed("row1"),
            m("row9"),
            m("row5")
        ),
        verdict: if stable9 && m("row9") > m("row5") && m("row9") > 0.5 { Verdict::Reproduces } else { Verdict::DoesNot },
        setups: &["row1", "row5", "row9"],
    });
    // NAC epochs are 17 trials, PI² 8: NAC after 2 epochs (34 trials) against row 5 after 4 (32)
    let (nac_early, pi2_early) = (v.median("row7", 2), v.median("row5", 4));
    out.push(Finding {
        id: "F6a",
        claim: "NAC is comparatively good early",
        quote: "§3.1: \"NAC shows a comparatively good performance in the beginning of learning\"",
        criterion: "NAC's median after 2 epochs (34 trials) ≤ PI² row 5's after 4 epochs (32 trials), and NAC learns",
        numbers: format!("NAC {nac_early:.3}, PI² {pi2_early:.3}; NAC {}", learns("row7")),
        verdict: verdict(nac_early <= pi2_early, v.learns("row7")),
        setups: &["row5", "row7"],
    });
    out.push(Finding {
        id: "F6b",
        claim: "NAC does not converge as stably as PI²",
        quote: "§3.1: \"we did not manage to gain the same stable convergence towards very good pouring in the final epochs as compared to the PI² method\"",
        criterion: "NAC's final median (6 epochs, 102 trials) is above PI² row 5's (9 epochs, 72 trials), and row 5 learns",
        numbers: format!("NAC {:.3} ({}), PI² {:.3} ({})", m("row7"), learns("row7"), m("row5"), learns("row5")),
        verdict: verdict(m("row7") > m("row5"), v.learns("row5")),
        setups: &["row5", "row7"],
    });
    out.push(Finding {
        id: "F7",
        claim: "goal and shape learned together beat goal first, then shape",
        quote: "§3.1: \"goal and weight learning performed together (Fig. 5, row 5) produced better results as compared to first goal than weight learning (Fig. 5, row 6)\"",
        criterion: "row 5's final median is below row 6's, and row 5 learns",
        numbers: format!("row 5 {:.3}, row 6 {:.3}; row 5 {}", m("row5"), m("row6"), learns("row5")),
        verdict: verdict(m("row5") < m("row6"), v.learns("row5")),
        setups: &["row5", "row6"],
    });
    out.push(Finding {
        id: "F8",
        claim: "the redundant set-up learns about as well as row 5",
        quote: "§3.2: \"learning results are similar to the best non-redundant setup in row 5\"",
        criterion: "row 8's final median is at most twice row 5's, and row 8 learns",
        numbers: format!("row 8 {:.3}, row 5 {:.3}; row 8 {}", m("row8"), m("row5"), learns("row8")),
        verdict: verdict(m("row8") <= 2.0 * m("row5"), v.learns("row8")),
        setups: &["row5", "row8"],
    });
    let (pw, p5) = (m("power"), m("row5"));
    out.push(Finding {
        id: "C1",
        claim: "PoWER and PI² end alike (our comparison: RAS never runs PoWER; §4.3 compares their formulations)",
        quote: "",
        criterion: "the final medians of PoWER and PI² row 5 lie within a factor 2 of each other, and both learn",
        numbers: format!("PoWER {pw:.3} ({}), PI² {p5:.3} ({})", learns("power"), learns("row5")),
        verdict: verdict(pw <= 2.0 * p5 && p5 <= 2.0 * pw, v.learns("power") && v.learns("row5")),
        setups: &["power", "row5"],
    });
    out
}

/// The Markdown table: per finding the quoted claim, the criterion, the numbers and the
/// verdict under the default readings, and under how many distinct configurations of the
/// set-ups it reads it reproduces (combinations of readings that leave those set-ups
/// alike count once); then our comparisons; then one line of every verdict, which the
/// README's prose must agree with.
pub fn markdown(per_reading: &[(Readings, Vec<Finding>)], runs: usize, seed: u64) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "`pourlab experiment findings --runs {runs} --seed {seed}` ({} combinations of the readings; labels average/σ_P/yz-σ/NAC-reward; the σ_P-as-variance reading applies to PI² only, PoWER's and NAC's σ are standard deviations in every combination):\n",
        per_reading.len()
    );
    let _ = writeln!(
        s,
        "| finding | what RAS says | criterion | default readings: numbers | verdict | holds under (distinct configurations) |"
    );
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- |");
    let Some((_, defaults)) = per_reading.first() else {
        return s;
    };
    let setups = setups();
    let row = |i: usize, f: &Finding| {
        // combinations that give every set-up the finding reads the same configuration
        // are one configuration; it holds under a configuration when it reproduces there
        let mut seen: Vec<(Vec<ScheduleConfig>, Option<Verdict>)> = Vec::new();
        for (r, fs) in per_reading {
            let key: Vec<ScheduleConfig> = f
                .setups
                .iter()
                .filter_map(|name| setups.iter().find(|(n, _)| n == name).map(|(_, c)| r.apply(c)))
                .collect();
            if !seen.iter().any(|(k, _)| *k == key) {
                seen.push((key, fs.get(i).map(|x| x.verdict)));
            }
        }
        let count = |v: Verdict| seen.iter().filter(|(_, x)| *x == Some(v)).count();
        let (held, vacuous) = (count(Verdict::Reproduces), count(Verdict::Vacuous));
        let vac = if vacuous > 0 { format!(", {vacuous} vacuous") } else { String::new() };
        format!(
            "| {} {} | {} | {} | {} | {} | {held}/{}{vac} |",
            f.id,
            f.claim,
            if f.quote.is_empty() { "— (not a claim of RAS)" } else { f.quote },
            f.criterion,
            f.numbers,
            f.verdict.word(),
            seen.len()
        )
    };
    for (i, f) in defaults.iter().enumerate().filter(|(_, f)| f.is_claim()) {
        let _ = writeln!(s, "{}", row(i, f));
    }
    let _ = writeln!(s, "\nOur comparison (not a finding of RAS):\n");
    let _ = writeln!(
        s,
        "| comparison | | criterion | default readings: numbers | verdict | holds under (distinct configurations) |"
    );
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- |");
    for (i, f) in defaults.iter().enumerate().filter(|(_, f)| !f.is_claim()) {
        let _ = writeln!(s, "{}", row(i, f));
    }
    let words: Vec<String> = defaults.iter().map(|f| format!("{} {}", f.id, f.verdict.word())).collect();
    let _ = writeln!(s, "\nVerdicts under the default readings: {}.", words.join(", "));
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
        let row8 = setups().into_iter().find(|(n, _)| n == "row8").unwrap().1;
        assert_eq!(all[15].apply(&row8).redundant_sigma, [0.3, 0.3, 30.0]);
        let cfg = all[15].apply(&setups()[0].1);
        assert_eq!(cfg.redundant_sigma, [3.0, 3.0, 30.0], "row 1 is not redundant: unchanged");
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
        let get = |id: &str| f.iter().find(|x| x.id == id).map(|x| x.verdict);
        assert_eq!(get("F1"), Some(Verdict::Reproduces)); // 2 of 4 runs of row 3 end 1.0 above their best, none of row 1
        assert_eq!(get("F5"), Some(Verdict::DoesNot)); // row 9 flat at 0.5: stable, but not above 0.5
        // 0.5 < 0.9, but row 5 is flat: it does not learn, so the comparison says nothing
        assert_eq!(get("F7"), Some(Verdict::Vacuous));
        assert_eq!(get("F4"), Some(Verdict::DoesNot)); // flat: not strictly falling
        assert_eq!(get("C1"), Some(Verdict::Vacuous)); // alike, but neither learns
        // a learning row 5 makes F7 reproduce
        let learning: Vec<Option<f64>> = (0..9).map(|e| Some(1.0 / (1.0 + e as f64))).collect();
        set(&mut tests, "row5", vec![learning; 4]);
        let f = evaluate(&tests);
        assert_eq!(f.iter().find(|x| x.id == "F7").map(|x| x.verdict), Some(Verdict::Reproduces));
        assert!(f.iter().filter(|x| x.id.starts_with('F')).all(Finding::is_claim), "every finding quotes RAS");
        let md = markdown(&[(Readings::default_readings(), f)], 4, 1);
        assert!(md.contains("| F1 σ_P = 130 becomes unstable | §3.1: \"with the highest noise"), "{md}");
        assert!(md.contains("Our comparison (not a finding of RAS)") && md.contains("| C1 PoWER and PI² end alike"));
    }
}
