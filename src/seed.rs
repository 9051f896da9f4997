//! Seed derivation (defined in the contract crate, [`eftb_api::seed`], so learners share it).

pub use eftb_api::seed::derive;

/// The FNV-1a offset basis (64 bits).
pub const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

/// FNV-1a (64 bits) of `bytes`, continuing from the hash state `h` ([`FNV_OFFSET`] to start):
/// run fingerprints (`suite::plan::fnv1a`) and data-drawn bootstrap seeds
/// (`stats::data_seed`) both hash with it.
pub fn fnv1a_extend(mut h: u64, bytes: &[u8]) -> u64 {
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}
