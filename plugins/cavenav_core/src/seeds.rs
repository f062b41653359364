//! Seed streams: every random draw in cavenav comes from a ChaCha stream derived from one
//! master seed, a purpose and an index, so results never depend on thread count or on how many
//! environments run side by side.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// What a derived stream is for. Each purpose gets an independent stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u64)]
pub enum SeedStream {
    /// Per-episode seeds of an evaluation or collection plan.
    Episode = 1,
    /// Map layout.
    Map = 2,
    /// Goal placement.
    Goal = 3,
    /// A driver's own randomness (noise, tie breaks).
    Driver = 4,
    /// Sensor noise.
    Sensor = 5,
    /// Training: shuffling and initialisation.
    Training = 6,
    /// Where an approach episode starts (see `cavenav_world::start_near_goal`).
    Start = 7,
}

#[inline]
fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A seed for `(stream, index)` under `master`: a portable mix, identical on every platform.
pub fn derive_seed(master: u64, stream: SeedStream, index: u64) -> u64 {
    splitmix64(splitmix64(master ^ splitmix64(stream as u64)) ^ index)
}

/// A fresh ChaCha RNG for `stream` of the episode with seed `episode_seed`.
pub fn episode_rng(episode_seed: u64, stream: SeedStream) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(derive_seed(episode_seed, stream, 0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_and_indices_differ() {
        let a = derive_seed(7, SeedStream::Map, 0);
        assert_ne!(a, derive_seed(7, SeedStream::Goal, 0));
        assert_ne!(a, derive_seed(7, SeedStream::Map, 1));
        assert_ne!(a, derive_seed(8, SeedStream::Map, 0));
        assert_eq!(a, derive_seed(7, SeedStream::Map, 0));
    }
}
