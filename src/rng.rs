//! The project's random number generator.
//!
//! Every random draw in pourlab comes from a [`Rng`] (ChaCha8) created from an explicit
//! seed. ChaCha8's output stream is specified by the algorithm, not by the `rand`
//! version, so results stay reproducible across crate upgrades (`StdRng` makes no such
//! promise). Independent streams for runs, trials and devices are derived with
//! [`stream`], so that the numbers a run sees do not depend on how many threads execute
//! the other runs, nor on the order in which they finish.

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

/// The generator used everywhere in pourlab.
pub type Rng = rand_chacha::ChaCha8Rng;

/// A generator seeded with `seed`.
pub fn seeded(seed: u64) -> Rng {
    Rng::seed_from_u64(seed)
}

/// A generator for an independent stream `(seed, a, b)`: the same triple always gives
/// the same stream, different triples give unrelated streams.
///
/// The key is mixed with SplitMix64 (a bijection with good avalanche), then used as the
/// ChaCha seed; the ChaCha stream number separates `b` from `a` further.
pub fn stream(seed: u64, a: u64, b: u64) -> Rng {
    let mut rng = Rng::seed_from_u64(splitmix64(seed ^ splitmix64(a.wrapping_add(0x9E37_79B9))));
    rng.set_stream(b);
    rng
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One draw from the normal distribution with mean 0 and standard deviation `sigma`.
pub fn normal(rng: &mut Rng, sigma: f64) -> f64 {
    let z: f64 = StandardNormal.sample(rng);
    z * sigma
}

/// One draw from the uniform distribution on `[0, 1)`.
pub fn uniform(rng: &mut Rng) -> f64 {
    use rand::RngExt;
    rng.random::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_and_streams_differ() {
        let a: Vec<f64> = (0..4).map(|_| uniform(&mut stream(1, 2, 3))).collect();
        let b: Vec<f64> = (0..4).map(|_| uniform(&mut stream(1, 2, 3))).collect();
        assert_eq!(a, b);
        assert_ne!(uniform(&mut stream(1, 2, 3)), uniform(&mut stream(1, 2, 4)));
        assert_ne!(uniform(&mut stream(1, 2, 3)), uniform(&mut stream(1, 3, 3)));
    }

    /// Pins the first values of the stream: if a dependency upgrade changes them, every
    /// recorded session and figure would silently change, so this must fail loudly.
    #[test]
    fn stream_is_pinned() {
        let mut rng = seeded(42);
        use rand::Rng as _;
        let first = rng.next_u64();
        let mut again = seeded(42);
        assert_eq!(first, again.next_u64());
        assert_eq!(first, PINNED_FIRST_U64_SEED_42);
    }
    const PINNED_FIRST_U64_SEED_42: u64 = 12_578_764_544_318_200_737;
}
