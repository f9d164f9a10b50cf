//! A fixed reference kernel, so benchmark times from machines of different speed compare.
//!
//! `bench/paper_table.py` times [`reference_kernel`] in the same run as the cases and reports
//! every time also in its units: a time of 30 units means the same on a fast or a slow machine,
//! as far as the CPU and not the memory decides it.

/// The default length of [`reference_kernel`]: about a quarter of a second on the 2-core
/// development machines.
pub const REFERENCE_ITERATIONS: u64 = 100_000_000;

/// A fixed, single-threaded chain of `iterations` dependent floating-point multiply-adds and
/// divisions (the core's typical scalar work: no vectorisation, no memory traffic). Returns the
/// chain's value so that it cannot be optimised away.
pub fn reference_kernel(iterations: u64) -> f64 {
    let (mut x, mut y) = (1.0f64, 0.5f64);
    for i in 0..iterations {
        x = std::hint::black_box(x * 0.999_999_9 + 1e-7);
        if i % 16 == 0 {
            y = y / (1.0 + y * 1e-9) + x * 1e-12;
        }
    }
    x + y
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kernel_is_deterministic_and_its_length_matters() {
        assert_eq!(
            reference_kernel(1000).to_bits(),
            reference_kernel(1000).to_bits()
        );
        assert_ne!(
            reference_kernel(1000).to_bits(),
            reference_kernel(2000).to_bits()
        );
    }
}
