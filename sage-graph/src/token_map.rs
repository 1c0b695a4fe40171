//! The control-path id -> dense token map of [`crate::DedupIndex`].
//!
//! At 1e5 indexed screens the map holds millions of ids, far more than the caches, and a
//! new screen looks up about 300 of them at random places: the index's insert time is
//! mostly these cache misses. What keeps them cheap:
//!
//! - **The common ids apart.** Most of a new screen's paths are paths most screens
//!   share; they are looked up first in a small [`HotMap`] that stays in cache, and only
//!   the others come to the large map.
//! - **Few lines per id, no shifting.** The large map ([`TokenMap`]) keeps a byte of
//!   each id's hash per slot in a control array, sixteen slots to a group (as in
//!   SwissTable): a lookup reads the 16 control bytes of its home group, compares them
//!   all at once, and reads the one slot they point to; an id that is missing ends at
//!   the group's first empty slot, where its insert writes it without moving any other.
//! - **Many misses in flight.** [`Reader::prefetch`] asks for the control bytes of ids a
//!   lookup will need a little later, and [`Reader::prefetch_slot`], once those have
//!   arrived, for the slot they point to, so misses overlap instead of queueing.
//! - **Few TLB misses.** Slots and control bytes live in anonymous memory maps that ask
//!   the kernel for transparent huge pages (`madvise(MADV_HUGEPAGE)`): with 4 KiB pages
//!   every lookup in a 100 MB table also misses the TLB and waits for a page walk, and
//!   the few page walkers of a core become the bottleneck. The map is split into a few
//!   shards, each large enough for 2 MiB pages at the sizes where it matters and small
//!   enough that growing one (which briefly holds the old and the new slots) adds little
//!   to peak memory. The advice is a hint: where huge pages are unavailable the map
//!   works the same, slower.

use memmap2::MmapMut;

/// Slots in a group of a [`TokenMap`] (the control bytes one SSE2 comparison covers).
const GROUP: usize = 16;

/// Highest load of a [`TokenMap`], in percent of its slots.
const MAX_LOAD: usize = 90;

/// A full [`TokenMap`] grows its slots by this fraction (numerator, denominator).
const GROWTH: (usize, usize) = (13, 10);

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

/// Bytes a slot takes: the slot and its control byte.
const SLOT_BYTES: usize = std::mem::size_of::<Slot>() + 1;

/// Zeroed slots and control bytes in one anonymous memory map that asks for transparent
/// huge pages: the slots first, then one control byte per slot.
#[derive(Default)]
struct SlotMem {
    map: Option<MmapMut>,
    /// Number of slots (a whole number of groups).
    n: usize,
}

impl SlotMem {
    /// The number of slots [`SlotMem::zeroed`] makes when asked for at least `n`: the
    /// memory is rounded up to whole pages (whole huge pages from 2 MiB on, which Linux
    /// then places on a huge-page boundary, so that all of it can be huge pages), and
    /// the rounding becomes more groups.
    fn capacity_for(n: usize) -> usize {
        let bytes = n.div_ceil(GROUP) * GROUP * SLOT_BYTES;
        let unit = if bytes >= HUGE_PAGE { HUGE_PAGE } else { PAGE };
        bytes.div_ceil(unit) * unit / (GROUP * SLOT_BYTES) * GROUP
    }

    /// At least `n` empty slots ([`SlotMem::capacity_for`] of them).
    ///
    /// # Panics
    /// When the system cannot map the memory (out of memory, as for a `Vec`).
    fn zeroed(n: usize) -> SlotMem {
        if n == 0 {
            return SlotMem { map: None, n: 0 };
        }
        let n = Self::capacity_for(n);
        let bytes = (n * SLOT_BYTES).div_ceil(PAGE) * PAGE;
        let map = MmapMut::map_anon(bytes).unwrap_or_else(|e| {
            panic!("cannot allocate {bytes} bytes for the dedup index's token map: {e}")
        });
        // Only a hint: kernels without transparent huge pages refuse it, and the map
        // works the same on 4 KiB pages.
        #[cfg(target_os = "linux")]
        let _ = map.advise(memmap2::Advice::HugePage);
        SlotMem { map: Some(map), n }
    }

    /// The slots and the control bytes.
    fn parts(&self) -> (&[Slot], &[u8]) {
        let Some(map) = self.map.as_deref() else {
            return (&[], &[]);
        };
        let (slots, rest) = map.split_at(self.n * std::mem::size_of::<Slot>());
        // Page-aligned memory of a whole number of slots: the cast cannot fail.
        (bytemuck::cast_slice(slots), &rest[..self.n])
    }

    fn parts_mut(&mut self) -> (&mut [Slot], &mut [u8]) {
        let n = self.n;
        let Some(map) = self.map.as_deref_mut() else {
            return (&mut [], &mut []);
        };
        let (slots, rest) = map.split_at_mut(n * std::mem::size_of::<Slot>());
        (bytemuck::cast_slice_mut(slots), &mut rest[..n])
    }
}

/// An open-addressing map from control-path id to dense token number, probed by groups
/// of [`GROUP`] slots (SwissTable's layout, with linear probing over groups): a slot is
/// 12 bytes (id and token side by side) and has a control byte, 0 when the slot is
/// empty, else a byte of the id's hash from 1 to 255. An id's home group is
/// `id * groups / 2^64` (the id is already a uniform 64-bit hash); its slot is in the
/// first group from there, wrapping around, that either holds it or has an empty slot,
/// and there the first empty one. Nothing is ever removed, so a lookup stops at the first
/// group with an empty slot. At most [`MAX_LOAD`]% full. Id 0 is kept aside so that 0
/// can mark empty slots.
///
/// A lookup reads one line of control bytes and, for an id that is there, the line of
/// its slot (and another 1 time in 18 or so, for a byte that matches by chance); an
/// insert writes the slot its lookup ended at, moving nothing.
#[derive(Default)]
pub(crate) struct TokenMap {
    mem: SlotMem,
    len: usize,
    zero: Option<u32>,
}

impl Clone for TokenMap {
    fn clone(&self) -> Self {
        let mut mem = SlotMem::zeroed(self.mem.n);
        debug_assert_eq!(mem.n, self.mem.n);
        let (slots, ctrl) = self.mem.parts();
        let (to_slots, to_ctrl) = mem.parts_mut();
        to_slots.copy_from_slice(slots);
        to_ctrl.copy_from_slice(ctrl);
        TokenMap {
            mem,
            len: self.len,
            zero: self.zero,
        }
    }
}

impl std::fmt::Debug for TokenMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TokenMap")
            .field("len", &self.len)
            .field("slots", &self.mem.n)
            .field("zero", &self.zero)
            .finish_non_exhaustive()
    }
}

/// The home group of `key` among `groups`: `key * groups / 2^64`.
#[inline]
fn home_group(key: u64, groups: usize) -> usize {
    ((u128::from(key) * groups as u128) >> 64) as usize
}

/// The control byte of `key`: 1..=255, from bits the home group does not use.
#[inline]
fn tag(key: u64) -> u8 {
    // 255 values: a stray match in a group of 15 other ids 1 time in 17.
    (((key >> 8) & 0xff) % 255) as u8 + 1
}

/// Bit `i` set where byte `i` of `group` is `byte`.
#[inline]
#[cfg(target_arch = "x86_64")]
fn matches(group: &[u8; GROUP], byte: u8) -> u32 {
    use safe_arch::{cmp_eq_mask_i8_m128i, load_unaligned_m128i, move_mask_i8_m128i};
    let v = load_unaligned_m128i(group);
    move_mask_i8_m128i(cmp_eq_mask_i8_m128i(
        v,
        safe_arch::set_splat_i8_m128i(byte as i8),
    )) as u32
}

#[inline]
#[cfg(not(target_arch = "x86_64"))]
fn matches(group: &[u8; GROUP], byte: u8) -> u32 {
    group
        .iter()
        .enumerate()
        .fold(0, |m, (i, &c)| m | u32::from(c == byte) << i)
}

/// The control bytes of group `g`.
#[inline]
fn group_of(ctrl: &[u8], g: usize) -> &[u8; GROUP] {
    ctrl[g * GROUP..g * GROUP + GROUP]
        .try_into()
        .unwrap_or(&[0; GROUP])
}

/// Where `key` is, `Ok(slot)`, or the slot an insert of it takes, `Err(slot)` (None for
/// a full table, which the load limit never lets happen).
#[inline]
fn find(slots: &[Slot], ctrl: &[u8], key: u64) -> Option<Result<usize, usize>> {
    let groups = slots.len() / GROUP;
    if groups == 0 {
        return None;
    }
    let t = tag(key);
    let mut g = home_group(key, groups);
    for _ in 0..groups {
        let group = group_of(ctrl, g);
        let mut hits = matches(group, t);
        while hits != 0 {
            let i = g * GROUP + hits.trailing_zeros() as usize;
            if slot_key(&slots[i]) == key {
                return Some(Ok(i));
            }
            hits &= hits - 1;
        }
        let empty = matches(group, 0);
        if empty != 0 {
            return Some(Err(g * GROUP + empty.trailing_zeros() as usize));
        }
        g = if g + 1 == groups { 0 } else { g + 1 };
    }
    None
}

impl TokenMap {
    #[cfg(test)]
    fn get(&self, key: u64) -> Option<u32> {
        self.view().get(key)
    }

    fn view(&self) -> View<'_> {
        let (slots, ctrl) = self.mem.parts();
        View {
            slots,
            ctrl,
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
        if (self.len + 1) * 100 > self.mem.n * MAX_LOAD {
            self.rebuild((self.mem.n * GROWTH.0 / GROWTH.1).max(4 * GROUP));
        }
        loop {
            let (slots, ctrl) = self.mem.parts_mut();
            match find(slots, ctrl, key) {
                Some(Ok(i)) => slots[i][2] = val,
                Some(Err(i)) => {
                    slots[i] = [key as u32, (key >> 32) as u32, val];
                    ctrl[i] = tag(key);
                    self.len += 1;
                }
                // A full table (the load limit keeps it from happening): grow.
                None => {
                    self.rebuild((self.mem.n * 2).max(4 * GROUP));
                    continue;
                }
            }
            return;
        }
    }

    /// Moves every id into at least `n` slots (more when the memory's rounding to whole
    /// pages leaves room).
    fn rebuild(&mut self, n: usize) {
        let old = std::mem::take(&mut self.mem);
        let mut mem = SlotMem::zeroed(n);
        let (slots, ctrl) = mem.parts_mut();
        for s in old.parts().0 {
            let k = slot_key(s);
            if k == 0 {
                continue;
            }
            // Every id is new to the table, and `n` is more than their number (the
            // callers grow it): its place is the first empty slot.
            let place = find(slots, ctrl, k);
            debug_assert!(matches!(place, Some(Err(_))), "rebuild into too few slots");
            if let Some(Err(i)) = place {
                slots[i] = *s;
                ctrl[i] = tag(k);
            }
        }
        self.mem = mem;
    }

    /// Replaces every value `v` with `f(v)`, in one pass over the slots.
    fn remap_values(&mut self, f: impl Fn(u32) -> u32) {
        if let Some(v) = &mut self.zero {
            *v = f(*v);
        }
        for s in self.mem.parts_mut().0 {
            if slot_key(s) != 0 {
                s[2] = f(s[2]);
            }
        }
    }

    /// Every (key, value).
    fn iter(&self) -> impl Iterator<Item = (u64, u32)> + '_ {
        self.zero.map(|v| (0, v)).into_iter().chain(
            self.mem
                .parts()
                .0
                .iter()
                .filter(|s| slot_key(s) != 0)
                .map(|s| (slot_key(s), s[2])),
        )
    }

    fn bytes(&self) -> usize {
        self.mem.n * SLOT_BYTES
    }
}

/// A borrowed view of one [`TokenMap`] for lookups.
#[derive(Clone, Copy, Debug)]
struct View<'a> {
    slots: &'a [Slot],
    ctrl: &'a [u8],
    zero: Option<u32>,
}

impl View<'_> {
    /// The token of `key`, if present.
    #[inline]
    fn get(&self, key: u64) -> Option<u32> {
        if key == 0 {
            return self.zero;
        }
        match find(self.slots, self.ctrl, key) {
            Some(Ok(i)) => Some(self.slots[i][2]),
            _ => None,
        }
    }

    /// Prefetches the control bytes of `key`'s home group.
    #[inline]
    fn prefetch(&self, key: u64) {
        let groups = self.slots.len() / GROUP;
        if groups == 0 {
            return;
        }
        if let Some(c) = self.ctrl.get(home_group(key, groups) * GROUP) {
            prefetch(c);
        }
    }

    /// Reads `key`'s home group (which should be in cache by now) and prefetches the
    /// slot it points to: the slot holding `key`, or the empty one an insert of it
    /// takes (the first byte that matches, or the first empty slot, of the home group).
    #[inline]
    fn prefetch_slot(&self, key: u64) {
        let groups = self.slots.len() / GROUP;
        if groups == 0 {
            return;
        }
        let g = home_group(key, groups);
        let group = group_of(self.ctrl, g);
        let m = matches(group, tag(key)) | matches(group, 0);
        if m != 0 {
            if let Some(s) = self.slots.get(g * GROUP + m.trailing_zeros() as usize) {
                prefetch(s);
            }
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

    /// Bytes of slots and control bytes (the memory maps round each shard's up to whole
    /// pages).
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
    /// The token of `key`, if present.
    #[inline]
    pub(crate) fn get(&self, key: u64) -> Option<u32> {
        self.views[shard(key)].get(key)
    }

    /// Asks the CPU to fetch the control bytes of `key`'s home group into cache,
    /// without waiting for them: many such requests are in flight at once.
    #[inline]
    pub(crate) fn prefetch(&self, key: u64) {
        self.views[shard(key)].prefetch(key);
    }

    /// Once the control bytes [`Reader::prefetch`] asked for are in, asks for the slot
    /// they point to (the one holding `key`, or the one an insert of it writes).
    #[inline]
    pub(crate) fn prefetch_slot(&self, key: u64) {
        self.views[shard(key)].prefetch_slot(key);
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
        };
        for (key, val) in pairs {
            let h = map.home(key);
            let window = &mut map.slots[h..h + HOT_WINDOW];
            if window.iter().any(|s| slot_key(s) == key) {
                continue;
            }
            if let Some(s) = window.iter_mut().find(|s| slot_key(s) == 0) {
                *s = [key as u32, (key >> 32) as u32, val];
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
        self.slots.iter().filter(|s| slot_key(s) != 0).count()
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

    /// Every id sits where a lookup finds it: in the first group from its home that
    /// holds it or has an empty slot (none of the groups before it has one), with its
    /// tag in the control bytes; and the control bytes mark exactly the used slots.
    fn assert_placed(m: &TokenMap) {
        let (slots, ctrl) = m.mem.parts();
        let groups = slots.len() / GROUP;
        for (i, s) in slots.iter().enumerate() {
            let k = slot_key(s);
            assert_eq!(ctrl[i] == 0, k == 0, "control byte of slot {i}");
            if k == 0 {
                continue;
            }
            assert_eq!(ctrl[i], tag(k), "tag of slot {i}");
            let mut g = home_group(k, groups);
            while g != i / GROUP {
                assert_eq!(matches(group_of(ctrl, g), 0), 0, "an empty slot before {i}");
                g = (g + 1) % groups;
            }
        }
    }

    proptest! {
        /// The map agrees with a `HashMap` through inserts, overwrites and growth, for
        /// uniform ids, for ids crowded into the last home group (whose probes wrap
        /// around to the first) and for ids with the same tag.
        #[test]
        fn agrees_with_a_hash_map(
            ops in proptest::collection::vec((any::<u64>(), any::<u32>(), 0u8..5), 1..600),
        ) {
            let mut m = TokenMap::default();
            let mut want = std::collections::HashMap::new();
            for (raw, val, kind) in ops {
                let key = match kind {
                    0 => raw,
                    1 => u64::MAX - (raw % 512), // crowded at the end: wrap around
                    2 => raw % 8,                 // crowded at the start, with id 0
                    3 => (raw & !0xff00) | 0x4200, // one tag for all
                    _ => want.keys().next().copied().unwrap_or(raw), // an overwrite
                };
                m.insert(key, val);
                want.insert(key, val);
                prop_assert_eq!(m.get(key), Some(val));
            }
            assert_placed(&m);
            for (k, v) in &want {
                prop_assert_eq!(m.get(*k), Some(*v));
            }
            prop_assert_eq!(m.get(u64::MAX - 600), want.get(&(u64::MAX - 600)).copied());
            prop_assert_eq!(m.iter().count(), want.len());
        }
    }
}
