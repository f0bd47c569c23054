//! Stable hashes for seeding: the same input gives the same seed on every platform and
//! Rust version (unlike `DefaultHasher`), so props, episodes and captures reproduce.

/// FNV-1a, 64-bit.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    Fnv1a::default().bytes(bytes).finish()
}

/// FNV-1a fed piece by piece: the hash of the pieces' concatenation, without building it.
#[derive(Debug, Clone, Copy)]
pub struct Fnv1a(u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv1a {
    /// The hash after `bytes` more.
    pub fn bytes(self, bytes: &[u8]) -> Self {
        Self(bytes.iter().fold(self.0, |h, &b| {
            (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
        }))
    }

    /// The hash so far.
    pub fn finish(self) -> u64 {
        self.0
    }
}

/// SplitMix64's finaliser: spreads similar inputs over all 64 bits (FNV alone leaves the
/// high bits of similar short strings nearly equal).
pub fn splitmix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// An independent stream `stream` of `seed` (SplitMix64 of the pair).
pub fn stream(seed: u64, stream: u64) -> u64 {
    splitmix(seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values() {
        // FNV-1a test vectors: "" and "a".
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_ne!(stream(1, 1), stream(1, 2));
    }
}
