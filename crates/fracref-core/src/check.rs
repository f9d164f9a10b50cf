//! Checks every stage makes of its inputs the same way.

/// The first `(name, actual, expected)` whose two lengths differ: the per-element arrays of a
/// mesh, a crack or a rig must each have one row per element.
pub fn length_mismatch<const N: usize>(
    lengths: [(&'static str, usize, usize); N],
) -> Option<(&'static str, usize, usize)> {
    lengths
        .into_iter()
        .find(|&(_, actual, expected)| actual != expected)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_first_mismatch_is_reported() {
        assert_eq!(
            super::length_mismatch([("a", 3, 3), ("b", 2, 3), ("c", 1, 3)]),
            Some(("b", 2, 3))
        );
        assert_eq!(super::length_mismatch([("a", 3, 3)]), None);
    }
}
