//! The control-path id -> dense token map of [`crate::DedupIndex`].
//!
//! At 1e5 indexed screens the map holds millions of ids, far more than the caches, and a
//! new screen looks up about 300 of them at random places: the index's insert time is
//! mostly these cache misses. Three things keep them cheap:
//!
//! - **One cache line per lookup, usually.** An open-addressing table with the id and its
//!   token side by side in a 12-byte slot, ordered (see [`TokenMap`]) so that a missing id
//!   stops as early as a present one.
//! - **Many misses in flight.** [`Reader::prefetch`] asks for the home slots of ids a
//!   lookup will need a little later, so misses overlap instead of queueing.
//! - **Few TLB misses.** The slots live in anonymous memory maps that ask the kernel for
//!   transparent huge pages (`madvise(MADV_HUGEPAGE)`): with 4 KiB pages every lookup in a
//!   100 MB table also misses the TLB and waits for a page walk, and the few page walkers
//!   of a core become the bottleneck. The map is split into a few shards, each large
//!   enough for 2 MiB pages at the sizes where it matters and small enough that growing
//!   one (which briefly holds the old and the new slots) adds little to peak memory. The
//!   advice is a hint: where huge pages are unavailable the map works the same, slower.

use memmap2::MmapMut;

/// Overflow slots allocated after the home slots of a [`TokenMap`] (doubled whenever an
/// insert finds them full).
const OVERFLOW: usize = 64;

/// Slots from home that a lookup prefetches (two cache lines' worth: almost every id
/// sits within them, and the overflow area keeps them inside the array).
const PREFETCH_SLOTS: usize = 6;

/// Highest load of a [`TokenMap`], in percent of its home slots.
const MAX_LOAD: usize = 90;

/// A full [`TokenMap`] grows its home slots by this fraction (numerator, denominator).
const GROWTH: (usize, usize) = (13, 10);

/// Slots after a missing id's place that a lookup prefetches for its insert: the next
/// two cache lines (the first is read by the lookup itself).
const GAP_PREFETCH: [usize; 2] = [6, 11];

/// Number of shards of a [`ShardedMap`] (the low bits of the id choose one).
const SHARDS: usize = 16;

/// One slot: `[id low half, id high half, token]`; id 0 = empty.
type Slot = [u32; 3];

/// The id stored in `slot` (0 when empty).
#[inline]
fn slot_key(slot: &Slot) -> u64 {
    u64::from(slot[0]) | u64::from(slot[1]) << 32
}

/// Huge page size: maps of at least this size are made a whole number of them.
const HUGE_PAGE: usize = 2 << 20;

/// Page size: smaller maps are made a whole number of these.
const PAGE: usize = 4 << 10;

/// Zeroed slots in an anonymous memory map that asks for transparent huge pages.
#[derive(Default)]
struct SlotMem {
    map: Option<MmapMut>,
}

impl SlotMem {
    /// The number of slots [`SlotMem::zeroed`] makes when asked for at least `n`: the
    /// memory is rounded up to whole pages (whole huge pages from 2 MiB on, which Linux
    /// then places on a huge-page boundary, so that all of it can be huge pages), and
    /// every byte of it is used.
    fn capacity_for(n: usize) -> usize {
        let bytes = n * std::mem::size_of::<Slot>();
        let unit = if bytes >= HUGE_PAGE { HUGE_PAGE } else { PAGE };
        bytes.div_ceil(unit) * unit / std::mem::size_of::<Slot>()
    }

    /// At least `n` empty slots ([`SlotMem::capacity_for`] of them).
    ///
    /// # Panics
    /// When the system cannot map the memory (out of memory, as for a `Vec`).
    fn zeroed(n: usize) -> SlotMem {
        if n == 0 {
            return SlotMem { map: None };
        }
        let bytes = Self::capacity_for(n) * std::mem::size_of::<Slot>();
        let map = MmapMut::map_anon(bytes).unwrap_or_else(|e| {
            panic!("cannot allocate {bytes} bytes for the dedup index's token map: {e}")
        });
        // Only a hint: kernels without transparent huge pages refuse it, and the map
        // works the same on 4 KiB pages.
        #[cfg(target_os = "linux")]
        let _ = map.advise(memmap2::Advice::HugePage);
        SlotMem { map: Some(map) }
    }

    fn slots(&self) -> &[Slot] {
        // Page-aligned memory of a whole number of slots: the cast cannot fail.
        self.map.as_deref().map_or(&[], bytemuck::cast_slice)
    }

    fn slots_mut(&mut self) -> &mut [Slot] {
        self.map
            .as_deref_mut()
            .map_or(&mut [], bytemuck::cast_slice_mut)
    }
}

/// An open-addressing map from control-path id to dense token number: 12 bytes a slot
/// (id and token side by side, so a lookup usually reads one cache line), *ordered*
/// linear probing from `id * homes / 2^64` (the id is already a uniform 64-bit hash,
/// and this home slot grows with the id), at most 85% full. Id 0 is kept aside so that
/// 0 can mark empty slots.
///
/// Ordered (Amble and Knuth's ordered hash table): the stored ids ascend along the
/// array. Since the home slot of an id never decreases as the id grows, an id sits at or
/// after its home with only occupied slots between, and a search stops at the first
/// empty slot *or larger id*: a missing id costs about as few probes as a present one
/// (with plain linear probing it costs several times more at this load, and a quarter
/// of the lookups of a new screen are missing ids). The array does not wrap around: the
/// slots after the last home slot take the overflow, and there are more of them when
/// they run out. Growing is one sequential pass (the ids come out in order).
#[derive(Default)]
pub(crate) struct TokenMap {
    mem: SlotMem,
    homes: usize,
    len: usize,
    zero: Option<u32>,
}

impl Clone for TokenMap {
    fn clone(&self) -> Self {
        let mut mem = SlotMem::zeroed(self.mem.slots().len());
        debug_assert_eq!(mem.slots().len(), self.mem.slots().len());
        mem.slots_mut().copy_from_slice(self.mem.slots());
        TokenMap {
            mem,
            homes: self.homes,
            len: self.len,
            zero: self.zero,
        }
    }
}

impl std::fmt::Debug for TokenMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TokenMap")
            .field("len", &self.len)
            .field("homes", &self.homes)
            .field("slots", &self.mem.slots().len())
            .field("zero", &self.zero)
            .finish_non_exhaustive()
    }
}

/// The home slot of `key` among `homes`: `key * homes / 2^64` (uniform for uniform keys,
/// any `homes`, and never smaller for a larger key).
#[inline]
fn home(key: u64, homes: usize) -> usize {
    ((u128::from(key) * homes as u128) >> 64) as usize
}

/// The slot holding `key`, or where it would go: the first slot at or after its home that
/// is empty or holds an id `>= key` (`slots.len()` when none).
#[inline]
fn position(slots: &[Slot], homes: usize, key: u64) -> usize {
    let mut i = home(key, homes);
    while let Some(s) = slots.get(i) {
        let k = slot_key(s);
        if k == 0 || k >= key {
            return i;
        }
        i += 1;
    }
    i
}

impl TokenMap {
    #[cfg(test)]
    fn get(&self, key: u64) -> Option<u32> {
        self.view().get(key)
    }

    fn view(&self) -> View<'_> {
        View {
            slots: self.mem.slots(),
            homes: self.homes,
            zero: self.zero,
        }
    }

    /// Inserts or overwrites.
    pub(crate) fn insert(&mut self, key: u64, val: u32) {
        if key == 0 {
            if self.zero.is_none() {
                self.len += 1;
            }
            self.zero = Some(val);
            return;
        }
        // At most MAX_LOAD% full; growing by GROWTH keeps the load above
        // MAX_LOAD / GROWTH.
        if (self.len + 1) * 100 > self.homes * MAX_LOAD {
            self.rebuild((self.homes * GROWTH.0 / GROWTH.1).max(64), OVERFLOW);
        }
        loop {
            let homes = self.homes;
            let slots = self.mem.slots_mut();
            let i = position(slots, homes, key);
            if let Some(s) = slots.get_mut(i)
                && slot_key(s) == key
            {
                s[2] = val;
                return;
            }
            // Shift the larger ids up to the next empty slot.
            if let Some(off) = slots[i..].iter().position(|s| slot_key(s) == 0) {
                slots.copy_within(i..i + off, i + 1);
                slots[i] = [key as u32, (key >> 32) as u32, val];
                self.len += 1;
                return;
            }
            // No empty slot up to the end: more overflow slots.
            let overflow = slots.len() - homes;
            self.rebuild(homes, overflow * 2);
        }
    }

    /// Moves every id into at least `homes` home slots (more when the memory's rounding
    /// to whole pages leaves room) and `overflow` overflow slots.
    fn rebuild(&mut self, homes: usize, mut overflow: usize) {
        let old = std::mem::take(&mut self.mem);
        'sizes: loop {
            let homes = SlotMem::capacity_for(homes + overflow) - overflow;
            let mut mem = SlotMem::zeroed(homes + overflow);
            let slots = mem.slots_mut();
            // The ids ascend, so each goes to its home or just after the one before.
            let mut next = 0usize;
            for s in old.slots() {
                let k = slot_key(s);
                if k == 0 {
                    continue;
                }
                let i = home(k, homes).max(next);
                let Some(to) = slots.get_mut(i) else {
                    overflow *= 2;
                    continue 'sizes;
                };
                *to = *s;
                next = i + 1;
            }
            self.mem = mem;
            self.homes = homes;
            return;
        }
    }

    /// Replaces every value `v` with `f(v)`, in one pass over the slots.
    fn remap_values(&mut self, f: impl Fn(u32) -> u32) {
        if let Some(v) = &mut self.zero {
            *v = f(*v);
        }
        for s in self.mem.slots_mut() {
            if slot_key(s) != 0 {
                s[2] = f(s[2]);
            }
        }
    }

    /// Every (key, value).
    fn iter(&self) -> impl Iterator<Item = (u64, u32)> + '_ {
        self.zero.map(|v| (0, v)).into_iter().chain(
            self.mem
                .slots()
                .iter()
                .filter(|s| slot_key(s) != 0)
                .map(|s| (slot_key(s), s[2])),
        )
    }

    fn bytes(&self) -> usize {
        std::mem::size_of_val(self.mem.slots())
    }
}

/// A borrowed view of one [`TokenMap`] for lookups.
#[derive(Clone, Copy, Debug)]
struct View<'a> {
    slots: &'a [Slot],
    homes: usize,
    zero: Option<u32>,
}

impl View<'_> {
    /// The token of `key`, or the slot where it would go (`usize::MAX` for id 0 and for
    /// an empty map).
    #[inline]
    fn find(&self, key: u64) -> Result<u32, usize> {
        if key == 0 {
            return self.zero.ok_or(usize::MAX);
        }
        if self.homes == 0 {
            return Err(usize::MAX);
        }
        let i = position(self.slots, self.homes, key);
        match self.slots.get(i) {
            Some(s) if slot_key(s) == key => Ok(s[2]),
            _ => Err(i),
        }
    }

    #[cfg(test)]
    fn get(&self, key: u64) -> Option<u32> {
        self.find(key).ok()
    }

    /// [`View::get`]; when `key` is missing, also prefetches the slots after its place,
    /// which an insert of it shifts up to the next empty slot.
    #[inline]
    fn get_or_prefetch_gap(&self, key: u64) -> Option<u32> {
        match self.find(key) {
            Ok(t) => Some(t),
            Err(i) => {
                for ahead in GAP_PREFETCH {
                    if let Some(s) = self.slots.get(i.saturating_add(ahead)) {
                        prefetch(s);
                    }
                }
                None
            }
        }
    }

    #[inline]
    fn prefetch(&self, key: u64) {
        if self.homes == 0 {
            return;
        }
        let h = home(key, self.homes);
        if let Some(s) = self.slots.get(h..h + PREFETCH_SLOTS) {
            prefetch(&s[0]);
            prefetch(&s[PREFETCH_SLOTS - 1]);
        }
    }
}

/// `if cond { a } else { b }` by masks, for a condition that is unpredictable from call
/// to call: a mispredicted branch costs more than both sides (this is what
/// `std::hint::select_unpredictable` does, from Rust 1.88 on).
#[inline]
pub(crate) fn select(cond: bool, a: u32, b: u32) -> u32 {
    let take_a = u32::from(cond).wrapping_neg();
    (a & take_a) | (b & !take_a)
}

/// A software prefetch of the cache line holding `x` (a hint: no load, no fault).
#[inline]
fn prefetch<T>(x: &T) {
    #[cfg(all(
        any(target_arch = "x86", target_arch = "x86_64"),
        target_feature = "sse"
    ))]
    safe_arch::prefetch_t0(x);
    #[cfg(not(all(
        any(target_arch = "x86", target_arch = "x86_64"),
        target_feature = "sse"
    )))]
    let _ = x;
}

/// [`TokenMap`] split into [`SHARDS`] shards by the low bits of the id, so that growing
/// the map never holds two copies of all of it at once (peak memory stays near the live
/// size).
#[derive(Clone, Debug)]
pub(crate) struct ShardedMap {
    shards: Vec<TokenMap>,
}

impl Default for ShardedMap {
    fn default() -> Self {
        ShardedMap {
            shards: (0..SHARDS).map(|_| TokenMap::default()).collect(),
        }
    }
}

/// The shard of `key`.
#[inline]
fn shard(key: u64) -> usize {
    (key as usize) & (SHARDS - 1)
}

impl ShardedMap {
    #[cfg(test)]
    pub(crate) fn get(&self, key: u64) -> Option<u32> {
        self.shards[shard(key)].get(key)
    }

    /// A view for many lookups in a row.
    pub(crate) fn reader(&self) -> Reader<'_> {
        Reader {
            views: std::array::from_fn(|i| self.shards[i].view()),
        }
    }

    pub(crate) fn insert(&mut self, key: u64, val: u32) {
        self.shards[shard(key)].insert(key, val);
    }

    pub(crate) fn remap_values(&mut self, f: impl Fn(u32) -> u32 + Copy) {
        for s in &mut self.shards {
            s.remap_values(f);
        }
    }

    pub(crate) fn iter(&self) -> impl Iterator<Item = (u64, u32)> + '_ {
        self.shards.iter().flat_map(TokenMap::iter)
    }

    /// Bytes of slots (the memory maps round each up to whole pages).
    pub(crate) fn bytes(&self) -> usize {
        self.shards.iter().map(TokenMap::bytes).sum()
    }
}

/// Lookups into a [`ShardedMap`] without re-borrowing its shards each time.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Reader<'a> {
    views: [View<'a>; SHARDS],
}

impl Reader<'_> {
    #[cfg(test)]
    pub(crate) fn get(&self, key: u64) -> Option<u32> {
        self.views[shard(key)].get(key)
    }

    /// [`Reader::get`], also prefetching the slots an insert of a missing `key` moves.
    #[inline]
    pub(crate) fn get_or_prefetch_gap(&self, key: u64) -> Option<u32> {
        self.views[shard(key)].get_or_prefetch_gap(key)
    }

    /// Asks the CPU to fetch the home slots of `key` into cache, without waiting for
    /// them: many such requests are in flight at once.
    #[inline]
    pub(crate) fn prefetch(&self, key: u64) {
        self.views[shard(key)].prefetch(key);
    }
}

/// A small, fixed map of the ids most screens share (an app's root layout, its toolbar),
/// asked before the [`ShardedMap`].
///
/// In an index of many screens of a few apps, most of a new screen's paths are such
/// common ones (at 1e5 screens, 223 of a screen's 312 paths are among the 11,000 paths
/// in 2,048 or more sets), while each of them sits in its own line of the large map, so
/// that each lookup of one is a cache miss. Held together in a map of at most
/// [`HOT_MAX`] ids, at most a quarter full (12 bytes a slot, 768 KiB), they stay in the
/// core's cache.
///
/// The map is built once per re-freeze of the index and never changes between, so it
/// can be made for lookups without a branch: an id sits in one of the [`HOT_WINDOW`]
/// slots from its home (`id >> shift`), and a lookup compares all of them and selects
/// the match. An id that finds its window full is left out, as is id 0 (0 marks empty
/// slots): the map is a cache of the [`ShardedMap`], which holds every id, so a missing
/// id only means a lookup there.
#[derive(Clone, Debug, Default)]
pub(crate) struct HotMap {
    /// A power of two of home slots (or none) and [`HOT_WINDOW`] - 1 more after them.
    slots: Vec<Slot>,
    /// `64 - log2(homes)`: the home of an id is `id >> shift`.
    shift: u32,
    len: usize,
}

/// Most ids a [`HotMap`] holds.
pub(crate) const HOT_MAX: usize = 16_384;

/// Slots from its home in which a [`HotMap`] id sits.
const HOT_WINDOW: usize = 4;

impl HotMap {
    /// A map of `pairs` (id, value); id 0, ids past the first [`HOT_MAX`] and ids whose
    /// window is full are left out, and a repeated id keeps its first value.
    pub(crate) fn new(pairs: impl IntoIterator<Item = (u64, u32)>) -> HotMap {
        let pairs: Vec<(u64, u32)> = pairs
            .into_iter()
            .filter(|(k, _)| *k != 0)
            .take(HOT_MAX)
            .collect();
        if pairs.is_empty() {
            return HotMap::default();
        }
        let homes = (pairs.len() * 4).next_power_of_two().max(64);
        let mut map = HotMap {
            slots: vec![[0; 3]; homes + HOT_WINDOW - 1],
            shift: 64 - homes.trailing_zeros(),
            len: 0,
        };
        for (key, val) in pairs {
            let h = map.home(key);
            let window = &mut map.slots[h..h + HOT_WINDOW];
            if window.iter().any(|s| slot_key(s) == key) {
                continue;
            }
            if let Some(s) = window.iter_mut().find(|s| slot_key(s) == 0) {
                *s = [key as u32, (key >> 32) as u32, val];
                map.len += 1;
            }
        }
        map
    }

    #[inline]
    fn home(&self, key: u64) -> usize {
        (key >> self.shift) as usize
    }

    /// The value of `key`, or `none` when the map does not hold it: the slots of its
    /// window are all compared and the match selected, without a branch on the data.
    #[inline]
    pub(crate) fn get_or(&self, key: u64, none: u32) -> u32 {
        let h = self.home(key);
        // Id 0 is never held (it would match the empty slots).
        let (Some(window), false) = (self.slots.get(h..h + HOT_WINDOW), key == 0) else {
            return none;
        };
        let mut found = none;
        for s in window {
            found = select(slot_key(s) == key, s[2], found);
        }
        found
    }

    /// Asks the CPU to fetch the window of `key` into cache, without waiting for it.
    #[inline]
    pub(crate) fn prefetch(&self, key: u64) {
        if let Some(s) = self.slots.get(self.home(key)) {
            prefetch(s);
        }
    }

    /// Number of ids held.
    #[cfg(test)]
    pub(crate) fn len(&self) -> usize {
        self.len
    }

    /// Bytes of slots.
    pub(crate) fn bytes(&self) -> usize {
        self.slots.len() * std::mem::size_of::<Slot>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn finds_every_key_through_growth() {
        let mut m = ShardedMap::default();
        let keys: Vec<u64> = (0..50_000u64)
            .map(|i| twox_hash::XxHash3_64::oneshot(&i.to_le_bytes()))
            .chain([0])
            .collect();
        for (i, k) in keys.iter().enumerate() {
            m.insert(*k, i as u32);
        }
        let r = m.reader();
        for (i, k) in keys.iter().enumerate() {
            assert_eq!(m.get(*k), Some(i as u32));
            assert_eq!(r.get(*k), Some(i as u32));
        }
        assert_eq!(m.get(12345), None);
        assert_eq!(m.iter().count(), keys.len());
        let c = m.clone();
        assert!(
            keys.iter()
                .enumerate()
                .all(|(i, k)| c.get(*k) == Some(i as u32))
        );
        m.remap_values(|v| v + 1);
        assert!(
            keys.iter()
                .enumerate()
                .all(|(i, k)| m.get(*k) == Some(i as u32 + 1))
        );
        assert_eq!(c.get(keys[7]), Some(7), "a clone owns its slots");
    }

    #[test]
    fn hot_map_holds_what_it_was_given_and_nothing_else() {
        const NO: u32 = u32::MAX;
        let keys: Vec<u64> = (0..HOT_MAX as u64 + 10)
            .map(|i| twox_hash::XxHash3_64::oneshot(&i.to_le_bytes()))
            .collect();
        let hot = HotMap::new(
            std::iter::once((0, 99)).chain(keys.iter().enumerate().map(|(i, k)| (*k, i as u32))),
        );
        // At a quarter full, a window of four is seldom full: all but a few are held.
        assert!(
            hot.len() <= HOT_MAX && hot.len() > HOT_MAX - 200,
            "{}",
            hot.len()
        );
        assert_eq!(hot.get_or(0, NO), NO, "id 0 is left out");
        let mut held = 0;
        for (i, k) in keys.iter().enumerate() {
            let got = hot.get_or(*k, NO);
            assert!(got == i as u32 || got == NO, "key {i}: {got}");
            if i >= HOT_MAX {
                assert_eq!(got, NO, "key {i} is past HOT_MAX");
            }
            held += usize::from(got != NO);
        }
        assert_eq!(held, hot.len());
        assert_eq!(hot.get_or(12345, NO), NO);
        assert_eq!(hot.get_or(u64::MAX, 7), 7);
        assert!(
            hot.bytes() <= (8 * HOT_MAX + 3) * 12,
            "a quarter full, 12 bytes a slot"
        );
        let empty = HotMap::new(std::iter::empty());
        assert_eq!(
            (empty.get_or(5, NO), empty.len(), empty.bytes()),
            (NO, 0, 0)
        );
        // Ids crowded into one home: the first HOT_WINDOW are held, the rest left out.
        let crowded = HotMap::new((0..40u64).map(|i| (u64::MAX - i, i as u32)));
        assert_eq!(crowded.len(), HOT_WINDOW);
        assert!((0..HOT_WINDOW as u64).all(|i| crowded.get_or(u64::MAX - i, NO) == i as u32));
        assert_eq!(crowded.get_or(u64::MAX - 39, NO), NO);
        // A repeated id keeps its first value.
        let twice = HotMap::new([(5, 1), (5, 2)]);
        assert_eq!((twice.get_or(5, NO), twice.len()), (1, 1));
    }

    /// Ordered probing keeps the ids ascending along the array (the invariant every
    /// early stop relies on) and every slot at or after its home.
    fn assert_ordered(m: &TokenMap) {
        let mut last = 0u64;
        for (i, s) in m.mem.slots().iter().enumerate() {
            let k = slot_key(s);
            if k != 0 {
                assert!(k > last, "ids out of order at slot {i}");
                assert!(home(k, m.homes) <= i, "id before its home at slot {i}");
                last = k;
            }
        }
    }

    proptest! {
        /// The ordered map agrees with a `HashMap` through inserts, overwrites and
        /// growth, for uniform ids and for ids crowded into the last home slots (which
        /// overflow past the end of the array, where it adds slots).
        #[test]
        fn agrees_with_a_hash_map(
            ops in proptest::collection::vec((any::<u64>(), any::<u32>(), 0u8..4), 1..600),
        ) {
            let mut m = TokenMap::default();
            let mut want = std::collections::HashMap::new();
            for (raw, val, kind) in ops {
                let key = match kind {
                    0 => raw,
                    1 => u64::MAX - (raw % 512), // crowded at the end: overflow
                    2 => raw % 8,                 // crowded at the start, with id 0
                    _ => want.keys().next().copied().unwrap_or(raw), // an overwrite
                };
                m.insert(key, val);
                want.insert(key, val);
                prop_assert_eq!(m.get(key), Some(val));
            }
            assert_ordered(&m);
            for (k, v) in &want {
                prop_assert_eq!(m.get(*k), Some(*v));
            }
            prop_assert_eq!(m.get(u64::MAX - 600), want.get(&(u64::MAX - 600)).copied());
            prop_assert_eq!(m.iter().count(), want.len());
        }
    }
}
