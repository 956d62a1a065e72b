//! Property test of the safety gate against an independent oracle.
//!
//! Random trajectories of 2–40 samples come from a mix of generators: smooth ones (small
//! steps from a start pose inside the box, `t = i·dt`), ones with NaN / ±inf / huge values
//! injected, time faults (reversed, repeated, shifted, jittered, wrong `dt_s`), single big
//! jumps, values exactly at / just inside / just outside the box edges, and a current pose
//! near or far from the first sample; now and then the limits are tightened or invalid.
//!
//! The oracle below is written from the specification with plain loops and shares no code
//! with the module: `keeps_every_limit` decides pass / refuse, `broken` lists every kind
//! (with first index and count) the trajectory breaks. Properties:
//!
//! * `check(..).is_ok() == keeps_every_limit(..)`;
//! * a refusal is non-empty and lists exactly the kinds the oracle finds broken, in the
//!   documented order, with the same first index and count, and a worst value that really
//!   breaks the limit;
//! * a passing trajectory comes back with exactly the input samples;
//! * (separately) every minimum-jerk move between poses in the box that fits in
//!   `max_samples` passes the gate, from exactly `from` to exactly `to`, with the
//!   closed-form duration.
//!
//! 90 000 + 10 000 = 100 000 cases. `share_of_passing_cases` checks (deterministically)
//! that at least 20 % of the generated trajectories pass (about 29 % do), so the "every
//! good trajectory passes" direction is really exercised; `check_allocates_only_the_violation_list`
//! counts allocations with a counting global allocator.

// a test of the core, not the core: it may read files, print and time (clippy.toml)
#![allow(clippy::disallowed_methods, clippy::disallowed_types, clippy::disallowed_macros)]
// The oracle is written as plain indexed loops, and as `!(a <= b)` so that NaN counts as
// a violation, on purpose.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

use pourlab::session::safety::{
    Axis, AxisLimits, Pose, SafetyLimits, Trajectory, Violation, ViolationKind, check, min_jerk_move,
};
use pourlab::task::Range;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use proptest::prelude::*;
use proptest::strategy::ValueTree;
use proptest::test_runner::{Config, TestRunner};

// ---------------------------------------------------------------------------------------
// The oracle: plain loops straight from the specification.
// ---------------------------------------------------------------------------------------

/// Sample `i` must be within this of `i·dt_s` (s).
const GRID_TOLERANCE_S: f64 = 1e-9;

fn range_of(l: &SafetyLimits, column: usize) -> Range {
    [l.y_m, l.z_m, l.phi_rad][column - 1]
}

fn max_speed_of(l: &SafetyLimits, column: usize) -> f64 {
    [l.max_speed.y, l.max_speed.z, l.max_speed.phi][column - 1]
}

fn max_accel_of(l: &SafetyLimits, column: usize) -> f64 {
    [l.max_accel.y, l.max_accel.z, l.max_accel.phi][column - 1]
}

fn tolerance_of(l: &SafetyLimits, column: usize) -> f64 {
    [l.start_tolerance_m, l.start_tolerance_m, l.start_tolerance_rad][column - 1]
}

fn pose_of(p: Pose, column: usize) -> f64 {
    [p.y_m, p.z_m, p.phi_rad][column - 1]
}

fn limits_are_valid(l: &SafetyLimits) -> bool {
    let mut ok = true;
    for r in [l.y_m, l.z_m, l.phi_rad] {
        ok = ok && r.min.is_finite() && r.max.is_finite() && r.min <= r.max;
    }
    for v in [l.max_speed.y, l.max_speed.z, l.max_speed.phi, l.max_accel.y, l.max_accel.z, l.max_accel.phi] {
        ok = ok && v.is_finite() && v > 0.0;
    }
    ok = ok && l.start_tolerance_m.is_finite() && l.start_tolerance_m >= 0.0;
    ok = ok && l.start_tolerance_rad.is_finite() && l.start_tolerance_rad >= 0.0;
    ok = ok && l.max_duration_s.is_finite() && l.max_duration_s > 0.0;
    ok && l.max_samples >= 2
}

/// Does the trajectory keep every limit? Written as the plain definition.
fn keeps_every_limit(t: &Trajectory, l: &SafetyLimits, from: Pose) -> bool {
    let s = &t.samples;
    let n = s.len();
    if !limits_are_valid(l) || !t.dt_s.is_finite() || t.dt_s <= 0.0 || n < 2 || n > l.max_samples {
        return false;
    }
    for sample in s {
        for v in sample {
            if !v.is_finite() {
                return false;
            }
        }
    }
    if s[0][0] != 0.0 {
        return false;
    }
    for i in 0..n {
        if (s[i][0] - i as f64 * t.dt_s).abs() > GRID_TOLERANCE_S || s[i][0] > l.max_duration_s {
            return false;
        }
        if i > 0 && s[i][0] <= s[i - 1][0] {
            return false;
        }
    }
    for c in 1..4 {
        let r = range_of(l, c);
        for i in 0..n {
            if s[i][c] < r.min || s[i][c] > r.max {
                return false;
            }
        }
        for i in 0..n - 1 {
            let v = (s[i + 1][c] - s[i][c]) / (s[i + 1][0] - s[i][0]);
            if !(v.abs() <= max_speed_of(l, c)) {
                return false;
            }
        }
        for i in 1..n - 1 {
            let v0 = (s[i][c] - s[i - 1][c]) / (s[i][0] - s[i - 1][0]);
            let v1 = (s[i + 1][c] - s[i][c]) / (s[i + 1][0] - s[i][0]);
            let a = (v1 - v0) / ((s[i + 1][0] - s[i - 1][0]) / 2.0);
            if !(a.abs() <= max_accel_of(l, c)) {
                return false;
            }
        }
        if !((s[0][c] - pose_of(from, c)).abs() <= tolerance_of(l, c)) {
            return false;
        }
    }
    true
}

/// One broken kind as the oracle sees it: a name, first index and count.
#[derive(Debug, Clone, PartialEq)]
struct Broken {
    name: String,
    first_index: usize,
    count: usize,
}

/// Adds `name` with the indices in `hits` (if any).
fn note(out: &mut Vec<Broken>, name: &str, hits: &[usize]) {
    if !hits.is_empty() {
        out.push(Broken { name: name.to_string(), first_index: hits[0], count: hits.len() });
    }
}

fn time_ok(t: f64) -> bool {
    t.is_finite()
}

/// Every kind the trajectory breaks, in the documented order.
fn broken(t: &Trajectory, l: &SafetyLimits, from: Pose) -> Vec<Broken> {
    let s = &t.samples;
    let n = s.len();
    let dt = t.dt_s;
    let mut out = Vec::new();
    if !limits_are_valid(l) {
        out.push(Broken { name: "InvalidLimits".into(), first_index: 0, count: 0 });
    }
    let dt_ok = dt.is_finite() && dt > 0.0;
    if !dt_ok {
        out.push(Broken { name: "BadSampleSpacing".into(), first_index: 0, count: 0 });
    }
    if n < 2 {
        out.push(Broken { name: "Empty".into(), first_index: 0, count: n });
    }
    if n > l.max_samples {
        out.push(Broken { name: "TooManySamples".into(), first_index: l.max_samples, count: n - l.max_samples });
    }

    let mut hits = Vec::new();
    for i in 0..n {
        if time_ok(s[i][0]) && !(s[i][0] <= l.max_duration_s) {
            hits.push(i);
        }
    }
    note(&mut out, "TooLong", &hits);

    let mut hits = Vec::new();
    for i in 0..n {
        let mut bad = false;
        for v in s[i] {
            if !v.is_finite() {
                bad = true;
            }
        }
        if bad {
            hits.push(i);
        }
    }
    note(&mut out, "NonFinite", &hits);

    if n >= 1 && time_ok(s[0][0]) && s[0][0] != 0.0 {
        out.push(Broken { name: "StartTimeNotZero".into(), first_index: 0, count: 1 });
    }

    let mut hits = Vec::new();
    for i in 1..n {
        if time_ok(s[i - 1][0]) && time_ok(s[i][0]) && !(s[i][0] > s[i - 1][0]) {
            hits.push(i);
        }
    }
    note(&mut out, "TimeNotIncreasing", &hits);

    let mut hits = Vec::new();
    if dt_ok {
        for i in 0..n {
            if time_ok(s[i][0]) && !((s[i][0] - i as f64 * dt).abs() <= GRID_TOLERANCE_S) {
                hits.push(i);
            }
        }
    }
    note(&mut out, "TimeOffGrid", &hits);

    for c in 1..4 {
        let r = range_of(l, c);
        let mut hits = Vec::new();
        for i in 0..n {
            let x = s[i][c];
            if x.is_finite() && !(x >= r.min && x <= r.max) {
                hits.push(i);
            }
        }
        note(&mut out, &format!("OutOfWorkspace.{c}"), &hits);
    }
    for c in 1..4 {
        let mut hits = Vec::new();
        for i in 0..n.saturating_sub(1) {
            let (a, b) = (s[i], s[i + 1]);
            let usable = time_ok(a[0]) && time_ok(b[0]) && b[0] > a[0] && a[c].is_finite() && b[c].is_finite();
            if usable {
                let v = (b[c] - a[c]) / (b[0] - a[0]);
                if !(v.abs() <= max_speed_of(l, c)) {
                    hits.push(i);
                }
            }
        }
        note(&mut out, &format!("TooFast.{c}"), &hits);
    }
    for c in 1..4 {
        let mut hits = Vec::new();
        for i in 1..n.saturating_sub(1) {
            let (a, m, b) = (s[i - 1], s[i], s[i + 1]);
            let times = time_ok(a[0]) && time_ok(m[0]) && time_ok(b[0]) && m[0] > a[0] && b[0] > m[0];
            let values = a[c].is_finite() && m[c].is_finite() && b[c].is_finite();
            if times && values {
                let v0 = (m[c] - a[c]) / (m[0] - a[0]);
                let v1 = (b[c] - m[c]) / (b[0] - m[0]);
                let acc = (v1 - v0) / ((b[0] - a[0]) / 2.0);
                if !(acc.abs() <= max_accel_of(l, c)) {
                    hits.push(i);
                }
            }
        }
        note(&mut out, &format!("TooAbrupt.{c}"), &hits);
    }
    for c in 1..4 {
        if n >= 1 && s[0][c].is_finite() && !((s[0][c] - pose_of(from, c)).abs() <= tolerance_of(l, c)) {
            out.push(Broken { name: format!("StartPoseMismatch.{c}"), first_index: 0, count: 1 });
        }
    }
    out
}

/// Bit-identical (so NaN limits compare equal to themselves).
fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits()
}

/// The oracle's name of a module violation kind, and whether its limit fields and worst
/// value are consistent with the limits (the worst value really breaks the limit).
fn name_and_worst_ok(v: &Violation, t: &Trajectory, l: &SafetyLimits) -> (String, bool) {
    let col = |a: &Axis| match a {
        Axis::Y => 1,
        Axis::Z => 2,
        Axis::Phi => 3,
    };
    let w = v.worst;
    match &v.kind {
        ViolationKind::InvalidLimits { .. } => ("InvalidLimits".into(), true),
        ViolationKind::BadSampleSpacing { dt_s } => ("BadSampleSpacing".into(), same(*dt_s, t.dt_s)),
        ViolationKind::Empty => ("Empty".into(), w == t.samples.len() as f64),
        ViolationKind::TooManySamples { count, max } => {
            ("TooManySamples".into(), *count == t.samples.len() && *max == l.max_samples)
        }
        ViolationKind::TooLong { duration_s, max_s } => {
            ("TooLong".into(), *duration_s == w && w > l.max_duration_s && same(*max_s, l.max_duration_s))
        }
        ViolationKind::NonFinite => ("NonFinite".into(), !w.is_finite()),
        ViolationKind::StartTimeNotZero => ("StartTimeNotZero".into(), w != 0.0 && w == t.samples[0][0]),
        ViolationKind::TimeNotIncreasing => ("TimeNotIncreasing".into(), w <= 0.0),
        ViolationKind::TimeOffGrid { dt_s, tolerance_s } => (
            "TimeOffGrid".into(),
            w.abs() > GRID_TOLERANCE_S && same(*dt_s, t.dt_s) && *tolerance_s == GRID_TOLERANCE_S,
        ),
        ViolationKind::OutOfWorkspace { axis, range } => {
            let c = col(axis);
            let r = range_of(l, c);
            (
                format!("OutOfWorkspace.{c}"),
                same(range.min, r.min) && same(range.max, r.max) && w.is_finite() && (w < r.min || w > r.max),
            )
        }
        ViolationKind::TooFast { axis, max } => {
            let c = col(axis);
            (format!("TooFast.{c}"), same(*max, max_speed_of(l, c)) && !(w.abs() <= *max))
        }
        ViolationKind::TooAbrupt { axis, max } => {
            let c = col(axis);
            (format!("TooAbrupt.{c}"), same(*max, max_accel_of(l, c)) && !(w.abs() <= *max))
        }
        ViolationKind::StartPoseMismatch { axis, tolerance } => {
            let c = col(axis);
            (format!("StartPoseMismatch.{c}"), same(*tolerance, tolerance_of(l, c)) && !(w.abs() <= *tolerance))
        }
        // the oracle's limits have no arm model: a joint violation is always a mismatch
        ViolationKind::Unreachable { .. }
        | ViolationKind::JointOutOfRange { .. }
        | ViolationKind::JointTooFast { .. }
        | ViolationKind::JointTooAbrupt { .. }
        | ViolationKind::NearSingular { .. }
        | ViolationKind::JointCount { .. } => (format!("{:?}", v.kind), false),
    }
}

// ---------------------------------------------------------------------------------------
// The generators.
// ---------------------------------------------------------------------------------------

const DTS_S: [f64; 5] = [0.002, 0.005, 0.01, 1.0 / 60.0, 0.02];

/// A smooth trajectory: constant acceleration from a start inside the box, `t = i·dt`.
#[derive(Debug, Clone)]
struct Smooth {
    n: usize,
    dt_index: usize,
    /// Start as a fraction of each range.
    start: [f64; 3],
    /// Start speed as a fraction of the speed limit.
    speed: [f64; 3],
    /// Acceleration as a fraction of the acceleration limit.
    accel: [f64; 3],
}

/// Special values to inject.
const SPECIAL: [f64; 10] =
    [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, -1e300, f64::MAX, -f64::MAX, 5e-324, -0.0, 1e-300];

#[derive(Debug, Clone)]
enum Fault {
    None,
    /// `(sample, column, index into SPECIAL)`.
    Inject(Vec<(usize, usize, usize)>),
    Reverse,
    /// `t[k] = t[k−1]`.
    Repeat(usize),
    /// Every time shifted by this (s).
    Shift(f64),
    /// One time moved by this (s).
    Jitter(usize, f64),
    /// `dt_s` scaled by this.
    WrongDt(f64),
    /// A step (all samples from `k` on) or a spike (sample `k` only) on one axis, of this
    /// many times the speed limit · dt.
    Jump {
        k: usize,
        axis: usize,
        size: f64,
        spike: bool,
    },
    /// One axis put exactly at a range edge (for all samples or from `k` on), nudged by
    /// `nudge` ulps (negative = inside, positive = outside).
    Edge {
        k: usize,
        axis: usize,
        upper: bool,
        nudge: i32,
        all: bool,
    },
}

#[derive(Debug, Clone)]
enum Start {
    /// The first sample.
    Exact,
    /// First sample + `offset · tolerance · 0.99`.
    Near([f64; 3]),
    /// First sample + `offset · tolerance · 10`.
    Far([f64; 3]),
    /// Anywhere in the box (fractions).
    Anywhere([f64; 3]),
    NotFinite,
}

#[derive(Debug, Clone)]
enum Limits {
    Default,
    FewSamples(usize),
    Short(f64),
    /// Speed and acceleration limits scaled by this.
    Tight(f64),
    /// One field made invalid.
    Invalid(usize),
    /// `dt_s` replaced.
    BadDt(usize),
    /// Fewer than 2 samples (keeps the first `n`).
    Truncate(usize),
}

#[derive(Debug, Clone)]
struct Recipe {
    smooth: Smooth,
    fault: Fault,
    from: Start,
    limits: Limits,
}

fn smooth() -> impl Strategy<Value = Smooth> {
    let unit3 = || prop::array::uniform3(-1.0f64..1.0);
    (2usize..=40, 0..DTS_S.len(), prop::array::uniform3(0.1f64..0.9), unit3(), unit3())
        .prop_map(|(n, dt_index, start, speed, accel)| Smooth { n, dt_index, start, speed, accel })
}

fn fault() -> impl Strategy<Value = Fault> {
    prop_oneof![
        16 => Just(Fault::None),
        3 => prop::collection::vec((0usize..40, 0usize..4, 0..SPECIAL.len()), 1..=3).prop_map(Fault::Inject),
        1 => Just(Fault::Reverse),
        1 => (1usize..40).prop_map(Fault::Repeat),
        1 => prop_oneof![Just(1e-12), Just(5e-324), Just(-1e-3), Just(0.5)].prop_map(Fault::Shift),
        1 => (0usize..40, prop_oneof![Just(5e-10), Just(2e-9), Just(-2e-9), Just(-0.001)])
            .prop_map(|(k, d)| Fault::Jitter(k, d)),
        1 => prop_oneof![Just(2.0), Just(0.5), Just(1.0 + 1e-12)].prop_map(Fault::WrongDt),
        3 => (0usize..40, 0usize..3, -4.0f64..4.0, any::<bool>())
            .prop_map(|(k, axis, size, spike)| Fault::Jump { k, axis, size, spike }),
        3 => (0usize..40, 0usize..3, any::<bool>(), -2i32..=2, any::<bool>())
            .prop_map(|(k, axis, upper, nudge, all)| Fault::Edge { k, axis, upper, nudge, all }),
    ]
}

fn from() -> impl Strategy<Value = Start> {
    let unit3 = || prop::array::uniform3(-1.0f64..1.0);
    prop_oneof![
        6 => Just(Start::Exact),
        3 => unit3().prop_map(Start::Near),
        1 => unit3().prop_map(Start::Far),
        1 => prop::array::uniform3(0.0f64..1.0).prop_map(Start::Anywhere),
        1 => Just(Start::NotFinite),
    ]
}

fn limits() -> impl Strategy<Value = Limits> {
    prop_oneof![
        30 => Just(Limits::Default),
        2 => (2usize..=40).prop_map(Limits::FewSamples),
        2 => (0.01f64..0.8).prop_map(Limits::Short),
        2 => (0.05f64..1.0).prop_map(Limits::Tight),
        1 => (0usize..7).prop_map(Limits::Invalid),
        1 => (0usize..5).prop_map(Limits::BadDt),
        1 => (0usize..2).prop_map(Limits::Truncate),
    ]
}

fn recipe() -> impl Strategy<Value = Recipe> {
    (smooth(), fault(), from(), limits()).prop_map(|(smooth, fault, from, limits)| Recipe {
        smooth,
        fault,
        from,
        limits,
    })
}

/// Walks `x` by `ulps` steps (next_up for positive, next_down for negative).
fn nudge(mut x: f64, ulps: i32) -> f64 {
    for _ in 0..ulps.unsigned_abs() {
        x = if ulps > 0 { x.next_up() } else { x.next_down() };
    }
    x
}

/// The limits the generators are built around (round numbers, independent of the
/// shipped defaults, which may change).
fn base_limits() -> SafetyLimits {
    SafetyLimits {
        y_m: Range::new(-0.35, -0.1),
        z_m: Range::new(-0.1, 0.1),
        phi_rad: Range::new(0.0, 7.0 * std::f64::consts::PI / 9.0),
        max_speed: AxisLimits::new(0.5, 0.5, 4.0),
        max_accel: AxisLimits::new(5.0, 5.0, 40.0),
        start_tolerance_m: 0.005,
        start_tolerance_rad: 0.02,
        max_duration_s: 60.0,
        max_samples: 10_000,
        arm: None,
    }
}

/// The trajectory, limits and current pose of a recipe.
fn build(r: &Recipe) -> (Trajectory, SafetyLimits, Pose) {
    let mut l = base_limits();
    match r.limits {
        Limits::FewSamples(m) => l.max_samples = m,
        Limits::Short(d) => l.max_duration_s = d,
        Limits::Tight(f) => {
            for v in [&mut l.max_speed.y, &mut l.max_speed.z, &mut l.max_speed.phi] {
                *v *= f;
            }
            for v in [&mut l.max_accel.y, &mut l.max_accel.z, &mut l.max_accel.phi] {
                *v *= f;
            }
        }
        Limits::Invalid(which) => match which {
            0 => l.max_speed.y = f64::INFINITY,
            1 => l.max_accel.phi = f64::NAN,
            2 => l.z_m = Range::new(0.1, -0.1),
            3 => l.start_tolerance_m = -0.001,
            4 => l.max_samples = 1,
            5 => l.max_speed.z = f64::NAN,
            _ => l.max_duration_s = f64::INFINITY,
        },
        _ => {}
    }

    let sm = &r.smooth;
    let dt = DTS_S[sm.dt_index];
    let ranges = [l.y_m, l.z_m, l.phi_rad];
    // Base limits (not the tightened ones), so that tight limits do refuse.
    let base = base_limits();
    let speed = [base.max_speed.y, base.max_speed.z, base.max_speed.phi];
    let accel = [base.max_accel.y, base.max_accel.z, base.max_accel.phi];
    let mut samples = Vec::new();
    for i in 0..sm.n {
        let t = i as f64 * dt;
        let mut s = [t, 0.0, 0.0, 0.0];
        for a in 0..3 {
            let r0 = [base.y_m, base.z_m, base.phi_rad][a];
            let x0 = r0.min + sm.start[a] * (r0.max - r0.min);
            let v = 0.4 * sm.speed[a] * speed[a];
            let acc = 0.3 * sm.accel[a] * accel[a];
            s[a + 1] = x0 + v * t + 0.5 * acc * t * t;
        }
        samples.push(s);
    }
    let n = samples.len();
    let mut dt_s = dt;

    match &r.fault {
        Fault::None => {}
        Fault::Inject(list) => {
            for &(i, c, v) in list {
                samples[i % n][c] = SPECIAL[v];
            }
        }
        Fault::Reverse => {
            let times: Vec<f64> = samples.iter().map(|s| s[0]).collect();
            for (i, s) in samples.iter_mut().enumerate() {
                s[0] = times[n - 1 - i];
            }
        }
        Fault::Repeat(k) => {
            let k = 1 + k % (n - 1);
            samples[k][0] = samples[k - 1][0];
        }
        Fault::Shift(d) => {
            for s in &mut samples {
                s[0] += d;
            }
        }
        Fault::Jitter(k, d) => samples[k % n][0] += d,
        Fault::WrongDt(f) => dt_s *= f,
        Fault::Jump { k, axis, size, spike } => {
            let k = k % n;
            let delta = size * speed[*axis] * dt;
            if *spike {
                samples[k][axis + 1] += delta;
            } else {
                for s in &mut samples[k..] {
                    s[axis + 1] += delta;
                }
            }
        }
        Fault::Edge { k, axis, upper, nudge: ulps, all } => {
            let range = ranges[*axis];
            let edge = if *upper { range.max } else { range.min };
            // Positive nudge = outside: up at the upper edge, down at the lower one.
            let value = nudge(edge, if *upper { *ulps } else { -*ulps });
            let first = if *all { 0 } else { k % n };
            for s in &mut samples[first..] {
                s[axis + 1] = value;
            }
        }
    }

    match r.limits {
        Limits::BadDt(which) => dt_s = [0.0, -dt, f64::NAN, f64::INFINITY, 5e-324][which],
        Limits::Truncate(keep) => samples.truncate(keep),
        _ => {}
    }

    let first = samples.first().copied().unwrap_or([0.0, -0.2, 0.0, 1.0]);
    let tol = [l.start_tolerance_m, l.start_tolerance_m, l.start_tolerance_rad];
    let mut pose = [first[1], first[2], first[3]];
    match &r.from {
        Start::Exact => {}
        Start::Near(o) => {
            for a in 0..3 {
                pose[a] += o[a] * tol[a] * 0.99;
            }
        }
        Start::Far(o) => {
            for a in 0..3 {
                pose[a] += o[a] * tol[a] * 10.0;
            }
        }
        Start::Anywhere(f) => {
            for a in 0..3 {
                pose[a] = ranges[a].min + f[a] * (ranges[a].max - ranges[a].min);
            }
        }
        Start::NotFinite => pose[1] = f64::NAN,
    }
    (Trajectory { dt_s, samples }, l, Pose { y_m: pose[0], z_m: pose[1], phi_rad: pose[2] })
}

/// Checks one case against the oracle; `Err` says what disagrees.
fn agrees(t: Trajectory, l: &SafetyLimits, from: Pose) -> Result<bool, String> {
    let keeps = keeps_every_limit(&t, l, from);
    let expected = broken(&t, l, from);
    if keeps != expected.is_empty() {
        return Err(format!("the oracle disagrees with itself: keeps = {keeps}, broken = {expected:?}"));
    }
    let input = t.clone();
    match check(t, l, from) {
        Ok(safe) => {
            if !keeps {
                return Err(format!("passed, but the oracle finds {expected:?}"));
            }
            let same = safe.samples().len() == input.samples.len()
                && safe.samples().iter().zip(&input.samples).all(|(a, b)| a.map(f64::to_bits) == b.map(f64::to_bits));
            if !same || safe.dt_s().to_bits() != input.dt_s.to_bits() {
                return Err("the safe trajectory differs from the input".into());
            }
        }
        Err(refusal) => {
            if keeps {
                return Err(format!("refused, but the oracle finds nothing broken: {refusal}"));
            }
            if refusal.violations.is_empty() {
                return Err("empty refusal".into());
            }
            let mut found = Vec::new();
            for v in &refusal.violations {
                let (name, worst_ok) = name_and_worst_ok(v, &input, l);
                if !worst_ok {
                    return Err(format!("{name}: limit or worst value does not break the limit: {v:?}"));
                }
                found.push(Broken { name, first_index: v.first_index, count: v.count });
            }
            if found != expected {
                return Err(format!("refusal lists {found:?}, oracle {expected:?}"));
            }
        }
    }
    Ok(keeps)
}

proptest! {
    #![proptest_config(Config { cases: 90_000, ..Config::default() })]

    /// `check` agrees with the oracle on every kind of trajectory.
    #[test]
    fn gate_agrees_with_the_oracle(r in recipe()) {
        let (t, l, from) = build(&r);
        if let Err(why) = agrees(t, &l, from) {
            return Err(TestCaseError::fail(why));
        }
    }
}

proptest! {
    #![proptest_config(Config { cases: 10_000, ..Config::default() })]

    /// A minimum-jerk move between poses in the box passes the gate, from exactly `from`
    /// to exactly `to`, as the oracle agrees.
    #[test]
    fn min_jerk_moves_pass(
        a in prop::array::uniform3(0.0f64..=1.0),
        b in prop::array::uniform3(0.0f64..=1.0),
        dt_index in 0..DTS_S.len(),
        fraction in 0.05f64..=1.0,
        min_duration_s in 0.0f64..2.0,
    ) {
        let l = base_limits();
        let pose = |f: [f64; 3]| Pose {
            y_m: l.y_m.min + f[0] * l.y_m.width(),
            z_m: l.z_m.min + f[1] * l.z_m.width(),
            phi_rad: l.phi_rad.min + f[2] * l.phi_rad.width(),
        };
        let (from, to) = (pose(a), pose(b));
        let dt = DTS_S[dt_index];
        let t = min_jerk_move(from, to, dt, &l, fraction, min_duration_s);
        // Closed form: the shortest duration that keeps 1.875·Δ/T and 5.7735·Δ/T² within
        // `fraction` of the limits; a move that needs more than `max_samples` samples is not made.
        let delta = [to.y_m - from.y_m, to.z_m - from.z_m, to.phi_rad - from.phi_rad];
        let speed = [l.max_speed.y, l.max_speed.z, l.max_speed.phi];
        let accel = [l.max_accel.y, l.max_accel.z, l.max_accel.phi];
        let mut need_s = min_duration_s;
        for a in 0..3 {
            need_s = need_s.max(1.875 * delta[a].abs() / (fraction * speed[a]));
            need_s = need_s.max((5.7735 * delta[a].abs() / (fraction * accel[a])).sqrt());
        }
        let steps = need_s / dt;
        let max_steps = (l.max_samples - 1) as f64;
        if steps > max_steps + 1.0 {
            prop_assert!(t.samples.is_empty(), "{} steps needed", steps);
            return Ok(());
        }
        if steps > max_steps - 1.0 {
            return Ok(()); // At the sample limit: either answer is right.
        }
        prop_assert!(t.samples.len() >= 2);
        let k = (t.samples.len() - 1) as f64;
        prop_assert!(k >= steps - 1e-6 && k < steps.max(1.0) + 1.0 + 1e-3, "{} steps for {} needed", k, steps);
        prop_assert!(t.duration_s() >= min_duration_s);
        prop_assert!(keeps_every_limit(&t, &l, from));
        let safe = check(t, &l, from).map_err(|r| TestCaseError::fail(r.to_string()))?;
        prop_assert_eq!(safe.first_pose(), from);
        prop_assert_eq!(safe.last_pose(), to);
    }
}

/// At least 20 % of the generated trajectories keep every limit, so the direction "every
/// trajectory that keeps all limits becomes a SafeTrajectory" is really exercised.
#[test]
fn share_of_passing_cases() {
    let mut runner = TestRunner::deterministic();
    let strategy = recipe();
    let total = 20_000;
    let mut passing = 0;
    for _ in 0..total {
        let r = strategy.new_tree(&mut runner).expect("generates").current();
        let (t, l, from) = build(&r);
        match agrees(t, &l, from) {
            Ok(true) => passing += 1,
            Ok(false) => {}
            Err(why) => panic!("{why}: {r:?}"),
        }
    }
    let share = passing as f64 / total as f64;
    println!("share of generated trajectories that keep every limit: {:.1} %", 100.0 * share);
    assert!(share >= 0.2, "only {:.1} % pass", 100.0 * share);
}

// ---------------------------------------------------------------------------------------
// Allocations: a check allocates only the fixed list of violations.
// ---------------------------------------------------------------------------------------

/// The system allocator, counting allocations per thread.
struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: forwards to `System` unchanged; the counter is a const-initialised thread-local `Cell`.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `check` on a trajectory of `n` samples that breaks many limits on
/// every sample.
fn allocations_of_check(n: usize) -> (usize, usize) {
    let samples = (0..n)
        .map(|i| {
            let zigzag = if i % 2 == 0 { 1.0 } else { -1.0 };
            [i as f64 * 0.01 + 1e-6, 0.5 * zigzag, f64::NAN, 9.0 * zigzag]
        })
        .collect();
    let t = Trajectory { dt_s: 0.01, samples };
    let l = SafetyLimits { max_samples: 1_000_000, max_duration_s: 1e4, ..base_limits() };
    let from = Pose { y_m: -0.2, z_m: 0.0, phi_rad: 1.0 };
    let before = ALLOCATIONS.with(Cell::get);
    let refusal = check(t, &l, from).expect_err("refused");
    let after = ALLOCATIONS.with(Cell::get);
    (after - before, refusal.violations.len())
}

#[test]
fn check_allocates_only_the_violation_list() {
    let (small, kinds_small) = allocations_of_check(100);
    let (large, kinds_large) = allocations_of_check(100_000);
    assert_eq!(kinds_small, kinds_large);
    assert!(kinds_large >= 10, "{kinds_large} kinds");
    assert_eq!(small, large, "allocations grow with the number of samples");
    assert_eq!(large, 1, "{large} allocations for {kinds_large} violations");

    // A passing trajectory allocates nothing: it is moved into the SafeTrajectory.
    let l = base_limits();
    let samples = (0..5000).map(|i| [i as f64 * 0.01, -0.2, 0.0, 1.0]).collect();
    let t = Trajectory { dt_s: 0.01, samples };
    let before = ALLOCATIONS.with(Cell::get);
    let safe = check(t, &l, Pose { y_m: -0.2, z_m: 0.0, phi_rad: 1.0 }).expect("passes");
    assert_eq!(ALLOCATIONS.with(Cell::get) - before, 0);
    assert_eq!(safe.samples().len(), 5000);
}
