//! Deterministic pseudo-random numbers for the crate's tests, examples and benches (the same
//! sequence on every machine, no dependency): not part of the library's interface.

/// The next number of a 64-bit linear congruential sequence (Knuth's MMIX constants) from `seed`,
/// uniform in [-0.5, 0.5) with 53 random bits; `seed` advances.
#[doc(hidden)]
pub fn lcg(seed: &mut u64) -> f64 {
    *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
}
