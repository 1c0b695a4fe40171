//! The order in which CPython iterates a set of strings, for the greedy baselines.
//!
//! DroidBot picks its navigation target as the first suitable state of
//! `nx.descendants(G, state)` (`utg.py` `get_reachable_states`), a set comprehension of
//! state strings built in breadth-first order. CPython iterates a set in the order of
//! its hash table's slots, and a string's hash is SipHash-1-3 keyed by a per-process
//! secret that `PYTHONHASHSEED` fixes. This module reproduces both, so that a baseline
//! run with seed S visits its navigation targets in the order DroidBot does under
//! `PYTHONHASHSEED=S`:
//!
//! - the secret: `Python/bootstrap_hash.c` `lcg_urandom` (24 bytes of a linear
//!   congruential generator seeded by `PYTHONHASHSEED`; 0 leaves the secret zero), the
//!   SipHash keys being its first two little-endian 64-bit words;
//! - the hash of a string: `Python/pyhash.c` (`Py_HASH_ALGORITHM` SipHash-1-3, the
//!   default since CPython 3.11; no small-string cutoff), over the string's bytes when
//!   it is ASCII, as DroidBot's state strings (md5 hex digests) are; -1 becomes -2;
//! - the table: `Objects/setobject.c` `set_add_entry` and `set_table_resize` (8 slots
//!   to start, linear probing of 9 more slots when they fit, then the perturbed probe
//!   `i = i * 5 + 1 + perturb`, `perturb >>= 5`; a resize when `fill * 5 >= mask * 3`,
//!   to the smallest power of two above four times the entries, re-inserting in slot
//!   order).
//!
//! Checked against CPython 3.11 (the tests hold hashes and set orders it printed).

use std::hash::Hasher as _;

use siphasher::sip::SipHasher13;

/// `LINEAR_PROBES` of `setobject.c`.
const LINEAR_PROBES: usize = 9;
/// `PERTURB_SHIFT` of `setobject.c`.
const PERTURB_SHIFT: u32 = 5;
/// `PySet_MINSIZE`.
const MIN_SIZE: usize = 8;

/// CPython's string hash under one `PYTHONHASHSEED`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PyStrHash {
    k0: u64,
    k1: u64,
}

impl PyStrHash {
    /// The hash of a process started with `PYTHONHASHSEED=seed` (0 turns the
    /// randomisation off: a zero secret).
    pub fn from_seed(seed: u32) -> Self {
        let mut secret = [0u8; 24];
        if seed != 0 {
            let mut x = seed;
            for b in &mut secret {
                x = x.wrapping_mul(214_013).wrapping_add(2_531_011);
                *b = ((x >> 16) & 0xff) as u8;
            }
        }
        let word = |i: usize| {
            let mut w = [0u8; 8];
            w.copy_from_slice(&secret[i..i + 8]);
            u64::from_le_bytes(w)
        };
        PyStrHash {
            k0: word(0),
            k1: word(8),
        }
    }

    /// `hash(s)` for an ASCII `s` (a non-ASCII string is hashed over its UTF-8 bytes,
    /// which is not what CPython hashes; DroidBot's state strings are ASCII).
    pub fn hash(&self, s: &str) -> i64 {
        if s.is_empty() {
            return 0;
        }
        let mut h = SipHasher13::new_with_keys(self.k0, self.k1);
        h.write(s.as_bytes());
        match h.finish() as i64 {
            -1 => -2,
            x => x,
        }
    }
}

/// The order in which CPython iterates the set built by adding `items` one after
/// another (distinct strings, as `nx.descendants` yields them): indices into `items`.
///
/// # Complexity
/// O(n) expected: each item is placed once per resize, and the table doubles its
/// size at least fourfold per resize.
pub fn set_order(hash: PyStrHash, items: &[String]) -> Vec<usize> {
    let hashes: Vec<u64> = items.iter().map(|s| hash.hash(s) as u64).collect();
    // The slots hold item indices; `usize::MAX` is an unused slot. No item is ever
    // removed, so there are no dummies and `fill == used`.
    let mut table = vec![usize::MAX; MIN_SIZE];
    let mut used = 0usize;
    for (k, &h) in hashes.iter().enumerate() {
        insert(&mut table, h, k);
        used += 1;
        let mask = table.len() - 1;
        if used * 5 >= mask * 3 {
            let min_used = if used > 50_000 { used * 2 } else { used * 4 };
            let mut size = MIN_SIZE;
            while size <= min_used {
                size <<= 1;
            }
            let old = std::mem::replace(&mut table, vec![usize::MAX; size]);
            for k in old.into_iter().filter(|&k| k != usize::MAX) {
                insert(&mut table, hashes[k], k);
            }
        }
    }
    table.into_iter().filter(|&k| k != usize::MAX).collect()
}

/// `set_add_entry` of a key not in the table, which is `set_insert_clean`'s walk: the
/// home slot and, when they fit below the mask, the 9 slots after it; then the
/// perturbed next home slot.
fn insert(table: &mut [usize], hash: u64, item: usize) {
    let mask = table.len() - 1;
    let mut perturb = hash;
    let mut i = (hash as usize) & mask;
    loop {
        let probes = if i + LINEAR_PROBES <= mask {
            LINEAR_PROBES
        } else {
            0
        };
        if let Some(slot) = table[i..=i + probes].iter_mut().find(|k| **k == usize::MAX) {
            *slot = item;
            return;
        }
        perturb >>= PERTURB_SHIFT;
        i = (i
            .wrapping_mul(5)
            .wrapping_add(1)
            .wrapping_add(perturb as usize))
            & mask;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explorer::baseline::droidbot_md5 as md5_hex;

    // Printed by CPython 3.11.7:
    //   PYTHONHASHSEED=S python3 -c "import hashlib; print(hash('abc'),
    //     hash(hashlib.md5(b'x').hexdigest()), hash('a'*100))"
    #[test]
    #[allow(clippy::unreadable_literal)] // as CPython printed them
    fn string_hashes_are_cpythons_under_each_hash_seed() {
        let cases: [(u32, [i64; 3]); 4] = [
            (
                0,
                [
                    -4594863902769663758,
                    -8435142490135376262,
                    -2643860352045292050,
                ],
            ),
            (
                1,
                [
                    -4667308735975688587,
                    -4764356334428081849,
                    -8353280118088029196,
                ],
            ),
            (
                7,
                [
                    -7459679063432183616,
                    -7225574624492160513,
                    5937322961160245601,
                ],
            ),
            (
                4294967295,
                [
                    -6122489556238538401,
                    7305916066421846463,
                    -1575199100281223891,
                ],
            ),
        ];
        let x = md5_hex("x");
        let long = "a".repeat(100);
        for (seed, want) in cases {
            let h = PyStrHash::from_seed(seed);
            assert_eq!(
                [h.hash("abc"), h.hash(&x), h.hash(&long)],
                want,
                "PYTHONHASHSEED={seed}"
            );
        }
        assert_eq!(PyStrHash::from_seed(1).hash(""), 0);
    }

    // Printed by CPython 3.11.7:
    //   PYTHONHASHSEED=3 python3 -c "import hashlib
    //   L=[hashlib.md5(('s%d'%i).encode()).hexdigest() for i in range(130)]
    //   for n in (5,40,130): print(n, [L.index(x) for x in {x for x in L[:n]}])"
    #[test]
    fn set_iteration_order_is_cpythons() {
        let items: Vec<String> = (0..130).map(|i| md5_hex(&format!("s{i}"))).collect();
        let h = PyStrHash::from_seed(3);
        assert_eq!(set_order(h, &items[..5]), vec![1, 4, 0, 3, 2]);
        assert_eq!(
            set_order(h, &items[..40]),
            vec![
                5, 27, 34, 20, 19, 29, 38, 2, 12, 13, 33, 1, 23, 0, 32, 6, 25, 18, 28, 24, 17, 22,
                14, 31, 11, 39, 16, 10, 8, 4, 30, 9, 21, 35, 36, 15, 3, 37, 7, 26
            ]
        );
        assert_eq!(
            set_order(h, &items),
            vec![
                124, 74, 129, 94, 0, 42, 75, 82, 24, 41, 113, 64, 128, 122, 16, 62, 95, 4, 88, 78,
                21, 77, 15, 37, 44, 50, 26, 58, 120, 100, 60, 2, 66, 61, 71, 6, 125, 18, 52, 54,
                117, 121, 76, 11, 103, 105, 65, 45, 8, 123, 70, 36, 89, 126, 46, 108, 43, 87, 109,
                20, 29, 38, 67, 107, 73, 33, 80, 1, 23, 32, 91, 92, 25, 57, 90, 17, 102, 22, 31,
                114, 39, 81, 49, 55, 47, 10, 59, 79, 83, 72, 30, 35, 106, 7, 97, 69, 5, 27, 104,
                34, 98, 19, 127, 12, 13, 112, 56, 116, 99, 96, 51, 68, 28, 86, 14, 115, 63, 84, 53,
                110, 111, 85, 101, 9, 48, 40, 119, 118, 3, 93
            ]
        );
        // Another hash seed, another order; the same items.
        let other = set_order(PyStrHash::from_seed(4), &items[..40]);
        assert_ne!(other, set_order(h, &items[..40]));
        let mut sorted = other.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..40).collect::<Vec<_>>());
    }
}
