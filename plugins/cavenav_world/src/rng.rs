//! Portable draws from a ChaCha stream.
//!
//! The maps must be bit-identical whatever features other crates switch on in `rand` (its
//! `unbiased` feature, for one, changes how `random_range` samples), so the few draws this crate
//! needs are written out here on top of the raw `next_u32` stream.

use rand::RngCore;
use rand_chacha::ChaCha8Rng;

/// A uniform integer in `0..n` (`n > 0`), by Lemire's multiply-and-reject: unbiased, portable.
pub(crate) fn below(rng: &mut ChaCha8Rng, n: u32) -> u32 {
    debug_assert!(n > 0, "below(0) has no value to return");
    if n <= 1 {
        return 0;
    }
    // Values of the low word under `threshold` would make some results more likely: reject them.
    let threshold = n.wrapping_neg() % n;
    loop {
        let product = u64::from(rng.next_u32()) * u64::from(n);
        if (product as u32) >= threshold {
            return (product >> 32) as u32;
        }
    }
}

/// True with probability `p` (24-bit resolution; `p <= 0` never, `p >= 1` always).
pub(crate) fn chance(rng: &mut ChaCha8Rng, p: f32) -> bool {
    let unit = (rng.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32);
    unit < p
}

/// A uniform number in `[0, 1)` (24-bit resolution).
pub(crate) fn unit(rng: &mut ChaCha8Rng) -> f32 {
    (rng.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// Fisher-Yates shuffle driven by [`below`].
pub(crate) fn shuffle<T>(rng: &mut ChaCha8Rng, items: &mut [T]) {
    for i in (1..items.len()).rev() {
        let j = below(rng, i as u32 + 1) as usize;
        items.swap(i, j);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn below_covers_the_range_evenly() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut counts = [0u32; 7];
        for _ in 0..70_000 {
            counts[below(&mut rng, 7) as usize] += 1;
        }
        // Each bucket expects 10 000; 5 sigma is about 470.
        assert!(counts.iter().all(|&c| (9_500..10_500).contains(&c)), "{counts:?}");
        assert_eq!(below(&mut rng, 1), 0);
    }

    #[test]
    fn chance_matches_its_probability() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let hits = (0..100_000).filter(|_| chance(&mut rng, 0.3)).count();
        assert!((29_000..31_000).contains(&hits), "{hits}");
        assert!(!chance(&mut rng, 0.0));
        assert!(chance(&mut rng, 1.0));
    }

    #[test]
    fn shuffle_is_a_permutation_and_reproducible() {
        let draw = |seed| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut v: Vec<u32> = (0..10).collect();
            shuffle(&mut rng, &mut v);
            v
        };
        let a = draw(3);
        assert_eq!(a, draw(3));
        assert_ne!(a, (0..10).collect::<Vec<_>>());
        let mut sorted = a.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..10).collect::<Vec<_>>());
    }
}
