pub mod hermite_fe;

/// A reproducible vector with entries uniform in [−scale/2, scale/2) (a 64-bit LCG).
#[allow(dead_code)] // not every test binary uses it
pub fn pseudo_random(len: usize, seed: u64, scale: f64) -> nalgebra::DVector<f64> {
    let mut state = seed;
    nalgebra::DVector::from_fn(len, |_, _| {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        scale * (((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5)
    })
}
