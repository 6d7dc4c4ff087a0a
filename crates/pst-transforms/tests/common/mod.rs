//! Shared by the integration tests and the kernel benchmark (`benches/kernels.rs` includes
//! this file by path).

/// A deterministic pseudo-random stream in [-1, 1).
pub fn noise(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}
