//! The one content hash of `dac`: 64 bits over a byte string, for the
//! checksums of run files (checkpoints, `config.toml`) and the datasets'
//! fingerprints. Not cryptographic: it catches bit-rot, truncation, hand
//! edits and other files, not an adversary.
//!
//! ```text
//! step(h, w) = rotl(h ^ mix(w), 27) * 0x100000001b3 + 0x632be59bd9b4e019
//! mix(w)     = (w ^ (w >> 33)) * 0xff51afd7ed558ccd
//! ```
//!
//! over the little-endian 64-bit words `w_k` of the bytes (the last one
//! zero-padded): four lanes, word `k` of each 32-byte block into lane
//! `k mod 4` (the words after the last whole block, and each string's
//! length, into lane 0), so four independent multiply chains run at once;
//! then the lanes are folded together and avalanched. It runs at several
//! GB/s (BENCHMARKS.md, "Run files").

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
    h: [u64; 4],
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
            h: [
                0x9e37_79b9_7f4a_7c15,
                0xbf58_476d_1ce4_e5b9,
                0x94d0_49bb_1331_11eb,
                0x2545_f491_4f6c_dd1d,
            ],
        }
    }

    #[inline(always)]
    fn step(h: u64, w: u64) -> u64 {
        let m = (w ^ (w >> 33)).wrapping_mul(0xff51_afd7_ed55_8ccd);
        (h ^ m)
            .rotate_left(27)
            .wrapping_mul(0x0000_0100_0000_01b3)
            .wrapping_add(0x632b_e59b_d9b4_e019)
    }

    /// Adds one byte string (its length too).
    pub fn update(&mut self, bytes: &[u8]) {
        let word = |c: &[u8]| u64::from_le_bytes(c.try_into().expect("8 bytes"));
        self.h[0] = Self::step(self.h[0], bytes.len() as u64);
        let mut blocks = bytes.chunks_exact(32);
        for b in &mut blocks {
            for k in 0..4 {
                self.h[k] = Self::step(self.h[k], word(&b[8 * k..8 * k + 8]));
            }
        }
        let tail = blocks.remainder();
        let mut words = tail.chunks_exact(8);
        for c in &mut words {
            self.h[0] = Self::step(self.h[0], word(c));
        }
        let rest = words.remainder();
        if !rest.is_empty() {
            let mut last = [0u8; 8];
            last[..rest.len()].copy_from_slice(rest);
            self.h[0] = Self::step(self.h[0], u64::from_le_bytes(last));
        }
    }

    /// The hash so far.
    pub fn finish(&self) -> u64 {
        let mut x = self.h[0];
        for k in 1..4 {
            x = Self::step(x, self.h[k].rotate_left(16 * k as u32));
        }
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
