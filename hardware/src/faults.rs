//! Fault injection for the device simulators: the `--faults SPEC` grammar and the plan a
//! simulator asks "does this fault fire now?".
//!
//! A spec is a comma-separated list of items:
//!
//! * `name=P` — the fault fires at each opportunity with probability `P` in `[0, 1]`
//!   (`false-zero=0.05`: one reading in twenty is a false zero);
//! * `name@N` or `name@N+M+…` — it fires at the `N`-th (and `M`-th, …) opportunity,
//!   counted from 1 (`estop@2`: during the second trajectory);
//! * `name` — it always fires (modes such as `cr-only`);
//! * `name:X` — a numeric setting rather than a fault (`noise-g:10`, `late-s:3`).
//!
//! Which names exist is the simulator's business: it parses with its own list, and an
//! unknown name is an error that names the closest known one. Every draw comes from
//! `pourlab::rng::stream(seed, fault, opportunity)`, so a simulator given the same seed and
//! the same requests injects the same faults.

use std::collections::BTreeMap;
use std::fmt;

use pourlab::rng;

/// When a fault fires.
#[derive(Debug, Clone, PartialEq)]
pub enum When {
    /// At each opportunity with this probability.
    Rate(f64),
    /// At these opportunities (1-based).
    Nth(Vec<u64>),
}

/// A parsed `--faults` spec.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FaultSpec {
    faults: BTreeMap<String, When>,
    settings: BTreeMap<String, f64>,
}

/// A `--faults` spec that could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("--faults item {index} `{item}`: {problem}")]
pub struct FaultSpecError {
    /// 1-based position of the item in the list.
    pub index: usize,
    /// The item as written.
    pub item: String,
    /// What is wrong with it.
    pub problem: String,
}

/// A name a simulator knows: a fault, or a numeric setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Known {
    /// A fault (`name`, `name=P`, `name@N`).
    Fault(&'static str),
    /// A numeric setting (`name:X`).
    Setting(&'static str),
}

impl Known {
    fn name(self) -> &'static str {
        match self {
            Self::Fault(n) | Self::Setting(n) => n,
        }
    }
}

impl FaultSpec {
    /// Parses `spec` against the names a simulator knows. An empty spec (or `none`)
    /// injects nothing beyond the simulator's defaults.
    pub fn parse(spec: &str, known: &[Known]) -> Result<Self, FaultSpecError> {
        let mut out = Self::default();
        let spec = spec.trim();
        if spec.is_empty() || spec == "none" {
            return Ok(out);
        }
        for (i, raw) in spec.split(',').enumerate() {
            let item = raw.trim();
            let err = |problem: String| FaultSpecError { index: i + 1, item: item.to_string(), problem };
            if item.is_empty() {
                return Err(err("empty item (two commas in a row?)".into()));
            }
            let split_at = item.find(['=', '@', ':']);
            let (name, rest) = match split_at {
                Some(k) => (&item[..k], Some((&item[k..k + 1], &item[k + 1..]))),
                None => (item, None),
            };
            let Some(kind) = known.iter().copied().find(|k| k.name() == name) else {
                let names: Vec<&str> = known.iter().map(|k| k.name()).collect();
                let hint = match pourlab::error::closest(name, &names) {
                    Some(c) => format!(" — did you mean `{c}`?"),
                    None => String::new(),
                };
                return Err(err(format!("unknown name `{name}`{hint} (known: {})", names.join(", "))));
            };
            match (kind, rest) {
                (Known::Fault(_), None) => {
                    out.faults.insert(name.into(), When::Rate(1.0));
                }
                (Known::Fault(_), Some(("=", v))) => {
                    let p: f64 = v.parse().map_err(|_| err(format!("`{v}` is not a probability")))?;
                    if !(0.0..=1.0).contains(&p) {
                        return Err(err(format!("probability {p} is outside [0, 1]")));
                    }
                    out.faults.insert(name.into(), When::Rate(p));
                }
                (Known::Fault(_), Some(("@", v))) => {
                    let mut at = Vec::new();
                    for n in v.split('+') {
                        let k: u64 =
                            n.parse().map_err(|_| err(format!("`{n}` is not an opportunity number (1, 2, …)")))?;
                        if k == 0 {
                            return Err(err("opportunities are counted from 1".into()));
                        }
                        at.push(k);
                    }
                    out.faults.insert(name.into(), When::Nth(at));
                }
                (Known::Fault(_), Some((_, _))) => {
                    return Err(err(format!("`{name}` is a fault: write `{name}=P`, `{name}@N` or `{name}`")));
                }
                (Known::Setting(_), Some((":", v))) => {
                    let x: f64 = v.parse().map_err(|_| err(format!("`{v}` is not a number")))?;
                    if !x.is_finite() || x < 0.0 {
                        return Err(err(format!("{x} must be a finite number ≥ 0")));
                    }
                    out.settings.insert(name.into(), x);
                }
                (Known::Setting(_), _) => {
                    return Err(err(format!("`{name}` is a setting: write `{name}:X`")));
                }
            }
        }
        Ok(out)
    }

    /// Parses one `--faults` spec for several devices: `device.name…` items go to that
    /// device only (`scale.disconnect@1`), unprefixed ones to every device that knows the
    /// name. Returns one spec per device, in the order of `devices`.
    pub fn parse_for_devices(spec: &str, devices: &[(&str, &[Known])]) -> Result<Vec<FaultSpec>, FaultSpecError> {
        let mut out = vec![FaultSpec::default(); devices.len()];
        let spec = spec.trim();
        if spec.is_empty() || spec == "none" {
            return Ok(out);
        }
        for (i, raw) in spec.split(',').enumerate() {
            let item = raw.trim();
            let named = devices.iter().position(|(d, _)| item.strip_prefix(d).is_some_and(|r| r.starts_with('.')));
            let targets: Vec<usize> = match named {
                Some(k) => vec![k],
                None => (0..devices.len()).collect(),
            };
            let body = match named {
                Some(k) => &item[devices[k].0.len() + 1..],
                None => item,
            };
            let mut taken = false;
            let mut first_err = None;
            for k in targets {
                match FaultSpec::parse(body, devices[k].1) {
                    Ok(one) => {
                        taken = true;
                        out[k].faults.extend(one.faults);
                        out[k].settings.extend(one.settings);
                    }
                    Err(e) => {
                        first_err.get_or_insert(e);
                    }
                }
            }
            if !taken {
                let all: Vec<Known> = devices.iter().flat_map(|(_, k)| k.iter().copied()).collect();
                let problem = match FaultSpec::parse(body, &all) {
                    Err(e) => e.problem,
                    Ok(_) => first_err.map(|e| e.problem).unwrap_or_else(|| "not known to this device".into()),
                };
                let names: Vec<&str> = devices.iter().map(|(d, _)| *d).collect();
                return Err(FaultSpecError {
                    index: i + 1,
                    item: item.to_string(),
                    problem: format!("{problem} (prefix with {} to pick a device)", names.join(". or ") + "."),
                });
            }
        }
        Ok(out)
    }

    /// This spec with `defaults` filled in for every name it does not mention.
    pub fn with_defaults(mut self, defaults: &FaultSpec) -> Self {
        for (k, v) in &defaults.faults {
            self.faults.entry(k.clone()).or_insert_with(|| v.clone());
        }
        for (k, v) in &defaults.settings {
            self.settings.entry(k.clone()).or_insert(*v);
        }
        self
    }

    /// When fault `name` fires, if the spec has it.
    pub fn fault(&self, name: &str) -> Option<&When> {
        self.faults.get(name)
    }

    /// Setting `name`, if the spec has it.
    pub fn setting(&self, name: &str) -> Option<f64> {
        self.settings.get(name).copied()
    }
}

impl fmt::Display for FaultSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut items: Vec<String> = Vec::new();
        for (k, w) in &self.faults {
            items.push(match w {
                When::Rate(p) if *p == 1.0 => k.clone(),
                When::Rate(p) => format!("{k}={p}"),
                When::Nth(at) => {
                    format!("{k}@{}", at.iter().map(u64::to_string).collect::<Vec<_>>().join("+"))
                }
            });
        }
        for (k, x) in &self.settings {
            items.push(format!("{k}:{x}"));
        }
        if items.is_empty() { f.write_str("none") } else { f.write_str(&items.join(",")) }
    }
}

/// A spec in use: counts the opportunities of each fault and decides, reproducibly,
/// whether it fires.
#[derive(Debug, Clone)]
pub struct FaultPlan {
    spec: FaultSpec,
    seed: u64,
    seen: BTreeMap<String, u64>,
    fired: BTreeMap<String, u64>,
}

impl FaultPlan {
    /// A plan for `spec` drawing from `seed`.
    pub fn new(spec: FaultSpec, seed: u64) -> Self {
        Self { spec, seed, seen: BTreeMap::new(), fired: BTreeMap::new() }
    }

    /// The spec the plan was made from; firing faults does not change it.
    pub fn spec(&self) -> &FaultSpec {
        &self.spec
    }

    /// One opportunity for fault `name`: true when it fires now.
    pub fn fires(&mut self, name: &str) -> bool {
        let n = self.seen.entry(name.to_string()).or_insert(0);
        *n += 1;
        let k = *n;
        let fire = match self.spec.fault(name) {
            None => false,
            Some(When::Nth(at)) => at.contains(&k),
            Some(When::Rate(p)) if *p >= 1.0 => true,
            Some(When::Rate(p)) if *p <= 0.0 => false,
            Some(When::Rate(p)) => rng::uniform(&mut rng::stream(self.seed, name_key(name), k)) < *p,
        };
        if fire {
            *self.fired.entry(name.to_string()).or_insert(0) += 1;
        }
        fire
    }

    /// True when fault `name` is on at every opportunity (a mode such as `cr-only`);
    /// does not count an opportunity.
    pub fn always(&self, name: &str) -> bool {
        matches!(self.spec.fault(name), Some(When::Rate(p)) if *p >= 1.0)
    }

    /// Setting `name`, or `default`.
    pub fn setting(&self, name: &str, default: f64) -> f64 {
        self.spec.setting(name).unwrap_or(default)
    }

    /// A uniform draw in `[0, 1)` for `purpose`, reproducible from the seed (noise).
    pub fn uniform(&mut self, purpose: &str) -> f64 {
        let n = self.seen.entry(format!("~{purpose}")).or_insert(0);
        *n += 1;
        rng::uniform(&mut rng::stream(self.seed, name_key(purpose), *n))
    }

    /// How often each fault fired so far.
    pub fn fired(&self) -> &BTreeMap<String, u64> {
        &self.fired
    }
}

/// FNV-1a of a name: the stream key of its draws (stable across versions).
fn name_key(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

#[cfg(test)]
mod tests {
    use super::*;

    const KNOWN: &[Known] =
        &[Known::Fault("false-zero"), Known::Fault("estop"), Known::Fault("cr-only"), Known::Setting("noise-g")];

    #[test]
    fn parses_rates_occurrences_modes_and_settings() {
        let s = FaultSpec::parse("false-zero=0.05, estop@2+5, cr-only, noise-g:10", KNOWN).unwrap();
        assert_eq!(s.fault("false-zero"), Some(&When::Rate(0.05)));
        assert_eq!(s.fault("estop"), Some(&When::Nth(vec![2, 5])));
        assert_eq!(s.fault("cr-only"), Some(&When::Rate(1.0)));
        assert_eq!(s.setting("noise-g"), Some(10.0));
        assert_eq!(s.to_string(), "cr-only,estop@2+5,false-zero=0.05,noise-g:10");
        assert_eq!(FaultSpec::parse(&s.to_string(), KNOWN).unwrap(), s);
    }

    #[test]
    fn errors_name_the_item_and_the_closest_name() {
        let e = FaultSpec::parse("estop@2,false-zer=0.1", KNOWN).unwrap_err();
        assert_eq!(e.index, 2);
        assert!(e.to_string().contains("did you mean `false-zero`"), "{e}");
        for bad in ["estop=2", "estop@0", "estop@x", "noise-g=3", "noise-g:-1", "estop:1", "a,,b"] {
            assert!(FaultSpec::parse(bad, KNOWN).is_err(), "{bad}");
        }
    }

    #[test]
    fn nth_fires_exactly_there_and_rates_are_reproducible() {
        let spec = FaultSpec::parse("estop@2+3,false-zero=0.05", KNOWN).unwrap();
        let mut plan = FaultPlan::new(spec.clone(), 7);
        let fired: Vec<bool> = (0..5).map(|_| plan.fires("estop")).collect();
        assert_eq!(fired, [false, true, true, false, false]);
        let draws = |seed| {
            let mut p = FaultPlan::new(spec.clone(), seed);
            (0..2000).map(|_| p.fires("false-zero")).collect::<Vec<_>>()
        };
        assert_eq!(draws(7), draws(7));
        let n = draws(7).iter().filter(|f| **f).count();
        assert!((60..=140).contains(&n), "{n} of 2000 at p = 0.05");
        assert!(!plan.fires("cr-only"));
    }

    #[test]
    fn one_spec_splits_by_device_prefix_or_by_who_knows_the_name() {
        const SCALE: &[Known] = &[Known::Fault("false-zero"), Known::Fault("disconnect")];
        const ROBOT: &[Known] = &[Known::Fault("estop"), Known::Fault("disconnect")];
        let devices = [("scale", SCALE), ("robot", ROBOT)];
        let v = FaultSpec::parse_for_devices("false-zero=0.1,estop@2,robot.disconnect@1", &devices).unwrap();
        assert_eq!(v[0].to_string(), "false-zero=0.1");
        assert_eq!(v[1].to_string(), "disconnect@1,estop@2");
        let v = FaultSpec::parse_for_devices("disconnect@3", &devices).unwrap();
        assert_eq!((v[0].to_string(), v[1].to_string()), ("disconnect@3".into(), "disconnect@3".into()));
        let e = FaultSpec::parse_for_devices("estop@1,estp@2", &devices).unwrap_err();
        assert!(e.index == 2 && e.to_string().contains("did you mean `estop`"), "{e}");
        assert!(FaultSpec::parse_for_devices("scale.estop@1", &devices).is_err());
    }

    #[test]
    fn defaults_fill_only_what_is_not_given() {
        let d = FaultSpec::parse("false-zero=0.05,noise-g:10", KNOWN).unwrap();
        let s = FaultSpec::parse("false-zero=0", KNOWN).unwrap().with_defaults(&d);
        assert_eq!(s.fault("false-zero"), Some(&When::Rate(0.0)));
        assert_eq!(s.setting("noise-g"), Some(10.0));
    }
}
