//! The one content hash of `dac`: 64 bits over a byte string, for the
//! checksums of run files (checkpoints, `config.toml`) and the datasets'
//! fingerprints. Not cryptographic: it catches bit-rot, truncation, hand
//! edits and other files, not an adversary.
//!
//! ```text
//! h_0 = 0x9e3779b97f4a7c15 ^ len
//! h_{k+1} = rotl(h_k ^ mix(w_k), 27) * 0x100000001b3 + 0x632be59bd9b4e019
//! mix(w) = (w ^ (w >> 33)) * 0xff51afd7ed558ccd
//! ```
//!
//! over the little-endian 64-bit words `w_k` of the bytes (the last one
//! zero-padded), then a final avalanche. Word-wise, so it runs at memory
//! speed (BENCHMARKS.md: run-folder checksums).

/// The hash of `bytes` as 16 lowercase hex digits.
pub fn hex(bytes: &[u8]) -> String {
    format!("{:016x}", hash(bytes))
}

/// The hash of `bytes`.
pub fn hash(bytes: &[u8]) -> u64 {
    let mut h = Hasher::new();
    h.update(bytes);
    h.finish()
}

/// An incremental [`hash`] over several byte strings; the result depends
/// on their concatenation and on where each one ends.
#[derive(Clone, Debug)]
pub struct Hasher {
    h: u64,
}

impl Default for Hasher {
    fn default() -> Self {
        Hasher::new()
    }
}

impl Hasher {
    /// A fresh hasher.
    pub fn new() -> Hasher {
        Hasher {
            h: 0x9e37_79b9_7f4a_7c15,
        }
    }

    fn word(&mut self, w: u64) {
        let m = (w ^ (w >> 33)).wrapping_mul(0xff51_afd7_ed55_8ccd);
        self.h = (self.h ^ m)
            .rotate_left(27)
            .wrapping_mul(0x0000_0100_0000_01b3)
            .wrapping_add(0x632b_e59b_d9b4_e019);
    }

    /// Adds one byte string (its length too).
    pub fn update(&mut self, bytes: &[u8]) {
        self.word(bytes.len() as u64);
        let mut chunks = bytes.chunks_exact(8);
        for c in &mut chunks {
            self.word(u64::from_le_bytes(c.try_into().expect("8 bytes")));
        }
        let rest = chunks.remainder();
        if !rest.is_empty() {
            let mut last = [0u8; 8];
            last[..rest.len()].copy_from_slice(rest);
            self.word(u64::from_le_bytes(last));
        }
    }

    /// The hash so far.
    pub fn finish(&self) -> u64 {
        let mut x = self.h;
        x ^= x >> 33;
        x = x.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
        x ^= x >> 29;
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn any_change_changes_the_hash() {
        let base: Vec<u8> = (0..1000u32).map(|i| (i * 7) as u8).collect();
        let h = hash(&base);
        for i in [0, 7, 8, 500, 999] {
            let mut b = base.clone();
            b[i] ^= 1;
            assert_ne!(hash(&b), h, "bit flip at {i}");
        }
        assert_ne!(hash(&base[..999]), h, "truncation");
        let mut padded = base.clone();
        padded.push(0);
        assert_ne!(hash(&padded), h, "a zero byte appended");
        assert_eq!(hash(&base), h, "deterministic");
        let mut inc = Hasher::new();
        inc.update(&base[..10]);
        inc.update(&base[10..]);
        assert_ne!(inc.finish(), h, "the split counts");
    }
}
