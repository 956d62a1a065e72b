//! Writes `sessions/demo-pour.csv`: the *synthetic* pouring movement used as the fixed
//! second phase of the Humanoids 2009 two-phase trial (`experiment hoap3`).
//!
//! There is no motion-capture recording in this repository (the paper captured a human
//! pour with an optical tracker and markers on the container, Fig. 3). This stands in
//! for one, shaped by hand in the HOAP-3 frame (x forward, y to the side, z up; the
//! stream leaves towards −y):
//!
//! * 4 s at ≈ 60 Hz; the timestamps are jittered (each step 1/60 s ± 20 %, uniform, from
//!   `rng::stream(2009, 0, 0)`), the last one is exactly 4 s;
//! * wrist y: +1.2 cm (back, away from the side the stream leaves towards) and wrist z:
//!   −0.8 cm, both minimum-jerk over the first 2 s — the hand follows the bottle down and
//!   back as it tips;
//! * tilt φ: 0 → 2.3 rad, minimum-jerk from 0.2 s to 3.0 s, then held;
//! * values rounded to 0.1 mm and 10⁻⁴ rad, as a tracker's output would be; no tremor
//!   noise is added.
//!
//! Run: `cargo run --example make_demo_pour > sessions/demo-pour.csv`.

// an example of the core, not the core: it may read files, print and time (clippy.toml)
#![allow(clippy::disallowed_methods, clippy::disallowed_types, clippy::disallowed_macros)]

use pourlab::rng;

fn min_jerk(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
}

fn main() {
    let (duration_s, rate_hz) = (4.0, 60.0);
    let steps = (duration_s * rate_hz) as usize;
    let mut r = rng::stream(2009, 0, 0);
    let mut t = vec![0.0];
    for _ in 1..steps {
        let prev = t.last().copied().unwrap_or(0.0);
        t.push(prev + (1.0 + 0.4 * (rng::uniform(&mut r) - 0.5)) / rate_hz);
    }
    // rescale so the recording ends at exactly `duration_s`
    let end = t.last().copied().unwrap_or(1.0);
    t.push(end + 1.0 / rate_hz);
    let scale = duration_s / t.last().copied().unwrap_or(1.0);
    println!("t,y,z,phi");
    for ti in t.iter().map(|v| v * scale) {
        let y = -0.14 + 0.012 * min_jerk(ti / 2.0);
        let z = 0.05 - 0.008 * min_jerk(ti / 2.0);
        let phi = 2.3 * min_jerk((ti - 0.2) / 2.8);
        println!("{ti:.4},{y:.4},{z:.4},{phi:.4}");
    }
}
