//! Seed derivation: every run, episode and stream gets its own seed from a base seed and an index,
//! so results never depend on scheduling or thread count.

/// A well-mixed seed for stream `index` of base seed `base` (SplitMix64 over both).
pub fn derive(base: u64, index: u64) -> u64 {
    let mut z = base
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(index.wrapping_add(1).wrapping_mul(0xD1B5_4A32_D192_ED03));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    #[test]
    fn streams_differ() {
        let a: Vec<u64> = (0..4).map(|i| super::derive(0, i)).collect();
        let b: Vec<u64> = (0..4).map(|i| super::derive(1, i)).collect();
        assert!(a.iter().all(|x| !b.contains(x)));
        assert_eq!(super::derive(5, 3), super::derive(5, 3));
    }
}
