//! Screen deduplication: structure (S_xml over control paths) AND a visual judge AND the
//! package / activity rules.
//!
//! Two observations are the same screen when
//! 1. they belong to the same app package (two apps' stock alert dialogs are structurally
//!    identical, so the package rule is never relaxed);
//! 2. their foreground activities are equal, when both are known;
//! 3. `S_xml(s, s') = |P(s) ∩ P(s')| / |P(s) ∪ P(s')| >= tau_xml`;
//! 4. the [`VisualJudge`] agrees, asked only for screens that passed 1-3.
//!
//! Among the existing screens that pass, the one with the highest S_xml wins (ties: the
//! lowest [`ScreenId`]), so the answer never depends on how the index is organised.
//! [`DedupIndex`] finds the structural candidates sub-linearly and exactly;
//! [`ScreenDeduper`] applies the whole rule per observation.

use std::borrow::Cow;
use std::collections::HashMap;
use std::fmt;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use crate::error::{GraphError, Result};
use crate::graph::{ScreenId, ScreenNode, UiGraph};
use crate::path::ControlPathSet;
use crate::screen::Screen;
use crate::token_map::{HOT_MAX, HotMap, ShardedMap, select};

/// Default structural threshold tau_xml, chosen from measurement on the real dumps (see
/// docs/graph.md "Choosing tau_xml"): recaptures of one screen with changing content
/// score 0.72 and above (Douyin feed, Douban, Futu, a scrolled IVI page), while the
/// closest pair of different screens of one app scores 0.636 (two IVI settings pages
/// sharing a layout); 0.7 sits in that gap.
pub const DEFAULT_TAU_XML: f64 = 0.7;

// ---------------------------------------------------------------------------------------
// Visual judges
// ---------------------------------------------------------------------------------------

/// A screenshot as a judge sees it: encoded image bytes (PNG or JPEG) or a file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Screenshot {
    /// Encoded image bytes (PNG or JPEG), shared cheaply.
    Bytes(Arc<[u8]>),
    /// An image file on disk, read when a judge needs it.
    File(PathBuf),
}

impl Screenshot {
    /// The encoded bytes (reads the file for [`Screenshot::File`]).
    pub fn bytes(&self) -> Result<Cow<'_, [u8]>> {
        match self {
            Screenshot::Bytes(b) => Ok(Cow::Borrowed(b)),
            Screenshot::File(p) => {
                crate::safe_io::read_capped(p, crate::safe_io::MAX_IMAGE_BYTES, "screenshot")
                    .map(Cow::Owned)
            }
        }
    }

    /// A stable cache key: XXH3 of the bytes, or of the path for files.
    pub(crate) fn key(&self) -> u64 {
        match self {
            Screenshot::Bytes(b) => twox_hash::XxHash3_64::oneshot(b),
            Screenshot::File(p) => {
                twox_hash::XxHash3_64::oneshot_with_seed(1, p.to_string_lossy().as_bytes())
            }
        }
    }

    /// Where the screenshot came from, for messages.
    fn describe(&self) -> String {
        match self {
            Screenshot::Bytes(b) => format!("<{} bytes of image data>", b.len()),
            Screenshot::File(p) => p.display().to_string(),
        }
    }

    /// The decoded image; an error names the file (or the size of the bytes).
    pub(crate) fn decode(&self) -> Result<image::DynamicImage> {
        let bytes = self.bytes()?;
        image::load_from_memory(&bytes).map_err(|e| GraphError::Judge {
            message: format!("{}: cannot decode screenshot: {e}", self.describe()),
        })
    }
}

/// The visual half of the dedup rule: are two screenshots the same screen?
///
/// It is asked only about pairs that already passed the structural, package and activity
/// checks, existing representative first. Either screenshot may be missing (XML-only
/// observation); each judge documents what it answers then. Implementations see the
/// encoded images, so a model-based judge (a VLM in the binary) can send both.
pub trait VisualJudge: Send {
    /// Whether `observed` shows the same screen as `existing`.
    fn same(&self, existing: Option<&Screenshot>, observed: Option<&Screenshot>) -> Result<bool>;

    /// A short name for reports (`phash`, `always-same`, ...).
    fn name(&self) -> &str;
}

/// The judge for XML-only use: always agrees, so structure (and package, activity) decide.
#[derive(Clone, Copy, Debug, Default)]
pub struct AlwaysSame;

impl VisualJudge for AlwaysSame {
    fn same(&self, _: Option<&Screenshot>, _: Option<&Screenshot>) -> Result<bool> {
        Ok(true)
    }

    fn name(&self) -> &'static str {
        "always-same"
    }
}

/// The default judge: a 16x16 gradient perceptual hash (256 bits, `image_hasher`) of each
/// screenshot; two screenshots are the same screen when the Hamming distance of their
/// hashes is at most [`PerceptualHashJudge::max_distance`] bits (default
/// [`PerceptualHashJudge::DEFAULT_MAX_DISTANCE`]).
///
/// When either screenshot is missing it agrees (structure decides). Hashes are cached by
/// content (or file path), so each image is decoded once.
pub struct PerceptualHashJudge {
    max_distance: u32,
    hasher: image_hasher::Hasher,
    cache: Mutex<HashMap<u64, image_hasher::ImageHash>>,
}

impl fmt::Debug for PerceptualHashJudge {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PerceptualHashJudge")
            .field("max_distance", &self.max_distance)
            .finish_non_exhaustive()
    }
}

impl Default for PerceptualHashJudge {
    fn default() -> Self {
        Self::new(Self::DEFAULT_MAX_DISTANCE)
    }
}

impl PerceptualHashJudge {
    /// Default threshold in bits (of 256), from measurement on the DroidBot screenshots in
    /// the fixtures (see docs/graph.md "The visual judge"): captures of one screen whose
    /// content changed differ by at most 39 bits, structurally near-identical different
    /// screens by 52 and more (Wikipedia Settings vs Developer settings: 88).
    pub const DEFAULT_MAX_DISTANCE: u32 = 48;

    /// A judge that accepts up to `max_distance` differing bits (of 256).
    pub fn new(max_distance: u32) -> Self {
        PerceptualHashJudge {
            max_distance,
            hasher: image_hasher::HasherConfig::new()
                .hash_size(16, 16)
                .hash_alg(image_hasher::HashAlg::Gradient)
                .to_hasher(),
            cache: Mutex::new(HashMap::new()),
        }
    }

    /// The threshold in bits.
    pub fn max_distance(&self) -> u32 {
        self.max_distance
    }

    /// The Hamming distance (of 256 bits) between the hashes of two screenshots.
    pub fn distance(&self, a: &Screenshot, b: &Screenshot) -> Result<u32> {
        let ha = self.hash(a)?;
        let hb = self.hash(b)?;
        Ok(ha.dist(&hb))
    }

    /// The hash of a decoded image (not cached).
    pub(crate) fn hash_image(&self, img: &image::DynamicImage) -> image_hasher::ImageHash {
        self.hasher.hash_image(img)
    }

    fn hash(&self, shot: &Screenshot) -> Result<image_hasher::ImageHash> {
        let key = shot.key();
        if let Some(h) = self.cache.lock().ok().and_then(|c| c.get(&key).cloned()) {
            return Ok(h);
        }
        let h = self.hash_image(&shot.decode()?);
        if let Ok(mut c) = self.cache.lock() {
            c.insert(key, h.clone());
        }
        Ok(h)
    }
}

impl VisualJudge for PerceptualHashJudge {
    fn same(&self, existing: Option<&Screenshot>, observed: Option<&Screenshot>) -> Result<bool> {
        match (existing, observed) {
            (Some(a), Some(b)) => Ok(self.distance(a, b)? <= self.max_distance),
            _ => Ok(true),
        }
    }

    fn name(&self) -> &'static str {
        "phash"
    }
}

// ---------------------------------------------------------------------------------------
// The structural index
// ---------------------------------------------------------------------------------------

/// Ranks at or above this value are tokens of the frozen (frequency) order; below it are
/// tokens first seen after the last freeze, in order of first appearance.
const FROZEN_BASE: u32 = 1 << 31;

/// How many ids ahead [`DedupIndex::lookup`] prefetches.
const AHEAD: usize = 24;

/// How many ids ahead [`DedupIndex::lookup`] prefetches from the hot map.
const HOT_AHEAD: usize = 16;

/// Ranks [`DedupIndex::ranks_of`] writes per step when it reads the hot tokens back
/// (a step may write past the last one, into this many spare places).
const HOT_SPILL: usize = 4;

/// No posting.
const NONE: u32 = u32::MAX;
/// A `first_posting` value with this bit set is `LIST | i`: the token is in two or more
/// prefixes, listed in `lists[i]`. Without it, the value is the one entry.
const LIST: u32 = 1 << 31;

/// Lists longer than this are kept as runs of one set size each.
const SMALL_LIST: usize = 48;

/// Lists this short are kept inside the list value, without a heap allocation of their
/// own (most tokens in two or more prefixes are in two or three).
const INLINE: usize = 3;

/// The (size, entry) postings of a token in two or more prefixes.
#[derive(Clone, Debug)]
enum PostingList {
    /// The first `len` pairs, sorted by (size, entry).
    Inline {
        len: u8,
        pairs: [(u32, u32); INLINE],
    },
    /// Sorted by (size, entry); an insert moves the tail, which is short.
    Small(Vec<(u32, u32)>),
    /// Runs of one set size, by size ascending, each holding its entries in ascending
    /// order: an insert (always the newest, highest entry) is a push onto its run, however
    /// long the list (the common paths of a much-visited app have thousands of postings).
    Runs(Vec<(u32, Vec<u32>)>),
}

impl PostingList {
    /// A list of sorted pairs.
    fn of_sorted(list: Vec<(u32, u32)>) -> PostingList {
        if list.len() <= INLINE {
            let mut pairs = [(0, 0); INLINE];
            pairs[..list.len()].copy_from_slice(&list);
            PostingList::Inline {
                len: list.len() as u8,
                pairs,
            }
        } else if list.len() <= SMALL_LIST {
            let mut list = list;
            list.shrink_to_fit();
            PostingList::Small(list)
        } else {
            PostingList::Runs(Self::runs_of(&list))
        }
    }

    /// The sorted (size, entry) pairs, unless the list is kept as runs.
    fn pairs(&self) -> Option<&[(u32, u32)]> {
        match self {
            PostingList::Inline { len, pairs } => Some(&pairs[..usize::from(*len)]),
            PostingList::Small(list) => Some(list),
            PostingList::Runs(_) => None,
        }
    }

    fn insert(&mut self, m: u32, e: u32) {
        match self {
            PostingList::Inline { len, pairs } => {
                let n = usize::from(*len);
                let at = pairs[..n].partition_point(|x| *x <= (m, e));
                if n < INLINE {
                    pairs.copy_within(at..n, at + 1);
                    pairs[at] = (m, e);
                    *len += 1;
                } else {
                    let mut list = Vec::with_capacity(2 * INLINE);
                    list.extend_from_slice(&pairs[..at]);
                    list.push((m, e));
                    list.extend_from_slice(&pairs[at..]);
                    *self = PostingList::Small(list);
                }
            }
            PostingList::Small(list) => {
                let at = list.partition_point(|x| *x <= (m, e));
                list.insert(at, (m, e));
                if list.len() > SMALL_LIST {
                    *self = PostingList::Runs(Self::runs_of(list));
                }
            }
            PostingList::Runs(runs) => {
                let at = runs.partition_point(|(size, _)| *size < m);
                match runs.get_mut(at) {
                    Some((size, run)) if *size == m => {
                        // An insert posts the newest entry, larger than every entry in
                        // the run: a push (a binary search over a run of thousands
                        // waits on a cache miss at each step).
                        if run.last().is_none_or(|last| *last < e) {
                            run.push(e);
                        } else {
                            let pos = run.partition_point(|x| *x < e);
                            run.insert(pos, e);
                        }
                    }
                    _ => runs.insert(at, (m, vec![e])),
                }
            }
        }
    }

    /// Sorted (size, entry) pairs as runs.
    fn runs_of(list: &[(u32, u32)]) -> Vec<(u32, Vec<u32>)> {
        let mut runs: Vec<(u32, Vec<u32>)> = Vec::new();
        for &(m, e) in list {
            match runs.last_mut() {
                Some((size, run)) if *size == m => run.push(e),
                _ => runs.push((m, vec![e])),
            }
        }
        for (_, run) in &mut runs {
            run.shrink_to_fit();
        }
        runs
    }

    /// Heap bytes, for reports.
    fn bytes(&self) -> usize {
        match self {
            PostingList::Inline { .. } => 0,
            PostingList::Small(list) => list.capacity() * 8,
            PostingList::Runs(runs) => {
                runs.capacity() * 32 + runs.iter().map(|(_, r)| r.capacity() * 4).sum::<usize>()
            }
        }
    }
}

/// One structural candidate: an existing screen and its S_xml with the query.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    /// The existing screen.
    pub id: ScreenId,
    /// S_xml between it and the query.
    pub similarity: f64,
}

#[derive(Clone, Debug)]
struct Entry {
    id: ScreenId,
    /// Token ranks, ascending (rarest first under the order of the last freeze).
    ranks: Box<[u32]>,
}

/// An exact similarity index over control-path sets: "which indexed screens have
/// `S_xml >= tau` with this one?", answered by prefix filtering on a frozen
/// frequency order with exact verification.
///
/// Each set is stored as the ranks of its paths in a global order where rarer paths come
/// first. A set `y` is posted under its first `|y| - ceil(tau |y|) + 1` ranks (its
/// prefix); any set `x` with `J(x, y) >= tau` must share a path with `y` inside both
/// prefixes, so probing the query's prefix finds every candidate; candidates outside the
/// length bounds `tau |x| <= |y| <= |x| / tau` are skipped, and the rest are verified
/// exactly. The order is frozen from document frequencies when the index doubles in size
/// (paths first seen since then rank as rarest), so common paths such as an app's root
/// layout sit at the end of every set and out of the prefixes.
///
/// Memory: per indexed path 4 bytes; per distinct path 18-23 bytes (a 12-byte map
/// slot and its control byte at 69-90% load, a 4-byte first posting); further postings
/// 4-8 bytes each; and a fixed 768 KiB for the map of the most frequent paths.
///
/// The answers are exactly those of [`DedupIndex::brute_force`] (proven by property
/// tests): the order affects speed only.
///
/// # Complexity
/// Insert and query: O(|x| log |x|) to rank and sort the query plus the lengths of the
/// posting lists of its prefix plus O(|x| + |y|) per verified candidate. A re-freeze is
/// O(total paths + distinct paths · log(distinct paths)) and happens at sizes 256, 512,
/// 1024, ... so its amortised cost per insert is O(average set size · log).
#[derive(Clone, Debug)]
pub struct DedupIndex {
    tau: f64,
    /// Control path id -> dense token. Tokens `0..frozen` are the frozen order (token =
    /// position, rarest first); tokens from `frozen` on were first seen since.
    token_of: ShardedMap,
    /// Number of tokens in the frozen order.
    frozen: u32,
    /// Number of tokens.
    tokens: u32,
    /// Token -> the one entry whose prefix holds it, NONE, or `LIST | i`.
    first_posting: Vec<u32>,
    /// (size, entry) of every entry whose prefix holds a token, sorted, for the tokens
    /// in two or more prefixes (most tokens are in one).
    lists: Vec<PostingList>,
    entries: Vec<Entry>,
    /// Entries with an empty path set (they match only each other).
    empty: Vec<u32>,
    frozen_at: usize,
    /// Per-entry query stamp, to count each candidate once per query.
    stamp: Vec<u32>,
    query_no: u32,
    /// The most frequent tokens of the last freeze, `hot_from..frozen`, by path id: asked
    /// before `token_of`, and small enough to stay in cache.
    hot: HotMap,
    /// The first hot token (`frozen` when none is).
    hot_from: u32,
    /// Reused query buffers.
    scratch: Scratch,
}

/// The buffers of one query, reused from query to query (a query allocates nothing but
/// what it keeps).
#[derive(Clone, Debug, Default)]
struct Scratch {
    /// The token of each of the query's paths, in id order (NONE when unknown).
    looked: Vec<u32>,
    /// The ranks of its known paths, ascending.
    q: Vec<u32>,
    /// Positions of the paths the hot map does not hold.
    pending: Vec<u32>,
    /// One bit per hot token, all clear between queries.
    hot_bits: Vec<u64>,
}

impl DedupIndex {
    /// An empty index for threshold `tau` (S_xml >= tau matches). `tau` is clamped to
    /// `[0, 1]` (NaN counts as 1); `tau = 0` matches everything.
    pub fn new(tau: f64) -> Self {
        DedupIndex {
            tau: if tau.is_nan() {
                1.0
            } else {
                tau.clamp(0.0, 1.0)
            },
            token_of: ShardedMap::default(),
            frozen: 0,
            tokens: 0,
            first_posting: Vec::new(),
            lists: Vec::new(),
            entries: Vec::new(),
            empty: Vec::new(),
            frozen_at: 0,
            stamp: Vec::new(),
            query_no: 0,
            hot: HotMap::default(),
            hot_from: 0,
            scratch: Scratch::default(),
        }
    }

    /// The threshold tau.
    pub fn tau(&self) -> f64 {
        self.tau
    }

    /// Number of indexed screens.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the index is empty.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Number of distinct control paths seen.
    pub fn distinct_paths(&self) -> usize {
        self.tokens as usize
    }

    /// Approximate heap bytes held by the index (for reports; the allocator adds a little).
    pub fn heap_bytes(&self) -> usize {
        let entries: usize = self
            .entries
            .iter()
            .map(|e| e.ranks.len() * 4 + std::mem::size_of::<Entry>())
            .sum();
        let more: usize = self.lists.iter().map(PostingList::bytes).sum::<usize>()
            + self.lists.capacity() * std::mem::size_of::<PostingList>();
        self.token_of.bytes()
            + self.hot.bytes()
            + self.first_posting.capacity() * 4
            + more
            + entries
            + self.stamp.capacity() * 4
    }

    /// The rank of a token: fresh tokens first (in order of appearance), then the frozen
    /// order. A pure function of the token number, so no table is needed.
    fn rank(&self, tok: u32) -> u32 {
        select(
            tok >= self.frozen,
            tok.wrapping_sub(self.frozen),
            FROZEN_BASE.wrapping_add(tok),
        )
    }

    fn token_at_rank(&self, r: u32) -> u32 {
        if r >= FROZEN_BASE {
            r - FROZEN_BASE
        } else {
            r + self.frozen
        }
    }

    /// Required overlap for a set of size `n` to reach Jaccard `tau` with anything:
    /// `ceil(tau * n)`, relaxed by a hair so that floating-point rounding in the exact
    /// check can never reject a pair the filter should have kept.
    fn min_overlap(tau: f64, n: usize) -> usize {
        let o = (tau * n as f64 - 1e-9).ceil();
        if o <= 1.0 { 1 } else { o as usize }
    }

    fn prefix_len(tau: f64, n: usize) -> usize {
        if tau <= 0.0 {
            return n;
        }
        (n + 1).saturating_sub(Self::min_overlap(tau, n)).min(n)
    }

    /// The ranks of the known paths of the query whose tokens are `looked` into `ranks`,
    /// ascending, and the number of unknown paths (in no indexed set). Unknown paths are
    /// placed before every known one in the global order: they are in no indexed set, so
    /// their place cannot change which sets share a prefix path with the query, and
    /// putting them first shortens the probe.
    ///
    /// Hot tokens have the highest ranks of all, so only the others are sorted; the hot
    /// ones (most of a typical query) are marked in `hot_bits` and read back in order,
    /// which clears the bits again.
    fn ranks_of(&self, looked: &[u32], ranks: &mut Vec<u32>, hot_bits: &mut Vec<u64>) -> usize {
        let hot_len = self.frozen - self.hot_from;
        let words = (hot_len.div_ceil(64) as usize).max(1);
        if hot_bits.len() < words {
            hot_bits.resize(words, 0);
        }
        // Without a branch on the data: whether a path is unknown, hot or neither is
        // unpredictable from path to path.
        ranks.clear();
        ranks.resize(looked.len() + HOT_SPILL, 0);
        let (mut cold, mut hot_count) = (0, 0);
        for &t in looked {
            let h = t.wrapping_sub(self.hot_from);
            let hot = (h < hot_len) && (t != NONE);
            let w = select(hot, h / 64, 0) as usize;
            hot_bits[w] |= u64::from(hot) << (h % 64);
            hot_count += usize::from(hot);
            ranks[cold] = self.rank(t);
            cold += usize::from(!hot && t != NONE);
        }
        ranks[..cold].sort_unstable();
        // The hot ranks, ascending, from the bits (clearing them), HOT_SPILL at a time.
        let base = FROZEN_BASE + self.hot_from;
        let mut at = cold;
        for (w, word) in hot_bits[..words].iter_mut().enumerate() {
            let mut bits = std::mem::take(word);
            let first = base + (w * 64) as u32;
            let end = at + bits.count_ones() as usize;
            loop {
                for slot in &mut ranks[at..at + HOT_SPILL] {
                    *slot = first + bits.trailing_zeros();
                    bits &= bits.wrapping_sub(1);
                }
                at += HOT_SPILL;
                if at >= end {
                    break;
                }
            }
            at = end;
        }
        ranks.truncate(cold + hot_count);
        looked.len() - cold - hot_count
    }

    /// The token of every path of `paths` (NONE when unknown), in id order, into `out`;
    /// `pending` is a buffer.
    fn lookup(&self, paths: &ControlPathSet, out: &mut Vec<u32>, pending: &mut Vec<u32>) {
        let ids = paths.ids();
        // The common paths first, from the small map that stays in cache, without a
        // branch on the outcome (a quarter of them miss, at random).
        out.clear();
        out.resize(ids.len(), NONE);
        pending.clear();
        pending.resize(ids.len(), 0);
        let mut missed = 0;
        for id in ids.iter().take(HOT_AHEAD) {
            self.hot.prefetch(id.0);
        }
        for (k, (id, t)) in ids.iter().zip(out.iter_mut()).enumerate() {
            if let Some(next) = ids.get(k + HOT_AHEAD) {
                self.hot.prefetch(next.0);
            }
            *t = self.hot.get_or(id.0, NONE);
            pending[missed] = k as u32;
            missed += usize::from(*t == NONE);
        }
        pending.truncate(missed);
        let map = self.token_of.reader();
        // The large map is far larger than the caches and every lookup misses. Two
        // lines of one id are read one after the other (its group's control bytes,
        // then the slot they point to), so the lookups are a pipeline: the control
        // bytes of the id AHEAD places on are asked for, those of the id AHEAD / 2 on
        // (arrived by now) are read to ask for its slot, and this id's lines are in
        // cache. Many misses overlap, and each line arrives just before it is read.
        let id_at = |j: usize| pending.get(j).map(|&k| ids[k as usize].0);
        for j in 0..AHEAD {
            if let Some(id) = id_at(j) {
                map.prefetch(id);
            }
            if let Some(id) = id_at(j.wrapping_sub(AHEAD / 2)) {
                map.prefetch_slot(id);
            }
        }
        for (j, &k) in pending.iter().enumerate() {
            if let Some(id) = id_at(j + AHEAD) {
                map.prefetch(id);
            }
            if let Some(id) = id_at(j + AHEAD / 2) {
                map.prefetch_slot(id);
            }
            out[k as usize] = map.get(ids[k as usize].0).unwrap_or(NONE);
        }
    }

    /// The tokens and ranks of a query into the scratch buffers, taken out of the index
    /// (hand them back with `scratch = ...`), and the number of unknown paths.
    fn look_up_query(&mut self, paths: &ControlPathSet) -> (Scratch, usize) {
        let mut s = std::mem::take(&mut self.scratch);
        self.lookup(paths, &mut s.looked, &mut s.pending);
        let unknown = self.ranks_of(&s.looked, &mut s.q, &mut s.hot_bits);
        (s, unknown)
    }

    /// The size of entry `slot` (`m` when it is the entry `e` being inserted).
    fn entries_len_of(&self, slot: u32, m: u32, e: u32) -> u32 {
        if slot == e {
            m
        } else {
            self.entries[slot as usize].ranks.len() as u32
        }
    }

    /// Posts entry `e` (of size `m`) under `tok`, keeping the list sorted by (size, entry).
    fn post(&mut self, tok: u32, e: u32, m: u32) {
        let slot = self.first_posting[tok as usize];
        if slot == NONE {
            self.first_posting[tok as usize] = e;
            return;
        }
        let list = if slot & LIST != 0 {
            &mut self.lists[(slot & !LIST) as usize]
        } else {
            let slot_len = self.entries_len_of(slot, m, e);
            let k = self.lists.len();
            self.first_posting[tok as usize] = LIST | k as u32;
            let mut pairs = [(0, 0); INLINE];
            pairs[0] = (slot_len, slot);
            self.lists.push(PostingList::Inline { len: 1, pairs });
            &mut self.lists[k]
        };
        list.insert(m, e);
    }

    /// Every indexed screen with `S_xml >= tau` against `paths`, best first (highest
    /// similarity, then lowest id).
    ///
    /// # Complexity
    /// See [`DedupIndex`].
    pub fn candidates(&mut self, paths: &ControlPathSet) -> Vec<Candidate> {
        let (s, unknown) = self.look_up_query(paths);
        let out = self.candidates_of(s.looked.len(), &s.q, unknown);
        self.scratch = s;
        out
    }

    /// The candidates of a query of `n` paths whose known paths have the ascending ranks
    /// `q` (`unknown` paths are in no indexed set).
    fn candidates_of(&mut self, n: usize, q: &[u32], unknown: usize) -> Vec<Candidate> {
        let mut out = Vec::new();
        if self.tau <= 0.0 {
            // Everything matches: no filtering is possible.
            for e in &self.entries {
                let inter = intersect_sorted(q, &e.ranks);
                let union = n + e.ranks.len() - inter;
                out.push(Candidate {
                    id: e.id,
                    similarity: if union == 0 {
                        1.0
                    } else {
                        inter as f64 / union as f64
                    },
                });
            }
            sort_candidates(&mut out);
            return out;
        }
        if n == 0 {
            for &e in &self.empty {
                out.push(Candidate {
                    id: self.entries[e as usize].id,
                    similarity: 1.0,
                });
            }
            sort_candidates(&mut out);
            return out;
        }
        let p = Self::prefix_len(self.tau, n).saturating_sub(unknown);
        self.query_no = self.query_no.wrapping_add(1);
        if self.query_no == 0 {
            self.stamp.iter_mut().for_each(|s| *s = 0);
            self.query_no = 1;
        }
        // Length filter: tau n <= m <= n / tau. Position filter: when x's token at
        // position i is the first one it shares with y, |x ∩ y| <= n - i, and
        // J >= tau needs |x ∩ y| >= tau / (1 + tau) (n + m), so
        // m <= (n - i)(1 + tau) / tau - n. The bound only tightens as i grows, so an
        // entry out of range at its first sighting can never become a candidate.
        let lo = (self.tau * n as f64 - 1e-9).ceil().max(0.0) as u32;
        let hi_len = n as f64 / self.tau;
        let mut cands: Vec<u32> = Vec::new();
        for (k, &r) in q[..p.min(q.len())].iter().enumerate() {
            let i = unknown + k;
            let hi_pos = (n - i) as f64 * (1.0 + self.tau) / self.tau - n as f64;
            let hi_f = hi_len.min(hi_pos) + 1e-9;
            if hi_f < f64::from(lo) {
                break;
            }
            let hi = hi_f.floor() as u32;
            let tok = self.token_at_rank(r);
            let first = self.first_posting[tok as usize];
            if first == NONE {
                continue;
            }
            if first & LIST == 0 {
                let m = self.entries[first as usize].ranks.len() as u32;
                let s = &mut self.stamp[first as usize];
                if *s != self.query_no && m >= lo && m <= hi {
                    *s = self.query_no;
                    cands.push(first);
                }
                continue;
            }
            let list = &self.lists[(first & !LIST) as usize];
            if let Some(pairs) = list.pairs() {
                let start = pairs.partition_point(|(m, _)| *m < lo);
                for &(m, e) in &pairs[start..] {
                    if m > hi {
                        break;
                    }
                    let s = &mut self.stamp[e as usize];
                    if *s != self.query_no {
                        *s = self.query_no;
                        cands.push(e);
                    }
                }
                continue;
            }
            match list {
                PostingList::Inline { .. } | PostingList::Small(_) => {}
                PostingList::Runs(runs) => {
                    let start = runs.partition_point(|(m, _)| *m < lo);
                    for (m, run) in &runs[start..] {
                        if *m > hi {
                            break;
                        }
                        for &e in run {
                            let s = &mut self.stamp[e as usize];
                            if *s != self.query_no {
                                *s = self.query_no;
                                cands.push(e);
                            }
                        }
                    }
                }
            }
        }
        for e in cands {
            let entry = &self.entries[e as usize];
            let m = entry.ranks.len();
            // J >= tau needs |x ∩ y| >= tau (n + m) / (1 + tau): a shade less here, so
            // that rounding cannot drop a pair the exact check below would keep, and the
            // merge stops as soon as that many shared paths are out of reach.
            let need = (self.tau * (n + m) as f64 / (1.0 + self.tau) - 1e-6).floor();
            let Some(inter) = intersect_at_least(q, &entry.ranks, need.max(0.0) as usize) else {
                continue;
            };
            let sim = inter as f64 / (n + m - inter) as f64;
            if sim >= self.tau {
                out.push(Candidate {
                    id: entry.id,
                    similarity: sim,
                });
            }
        }
        sort_candidates(&mut out);
        out
    }

    /// The ids of those of the `entries` (positions in insertion order) whose set is
    /// exactly `paths` (S_xml = 1), lowest first.
    ///
    /// # Complexity
    /// O(|paths| log |paths| + the entries' sizes): the lookups and ranking of one
    /// query, no candidates.
    pub(crate) fn identical_entries(
        &mut self,
        entries: &[u32],
        paths: &ControlPathSet,
    ) -> Vec<ScreenId> {
        let (s, unknown) = self.look_up_query(paths);
        let mut out: Vec<ScreenId> = if unknown == 0 {
            entries
                .iter()
                .filter_map(|&e| self.entries.get(e as usize))
                .filter(|entry| *entry.ranks == *s.q)
                .map(|entry| entry.id)
                .collect()
        } else {
            Vec::new()
        };
        self.scratch = s;
        out.sort_unstable();
        out
    }

    /// The best structural match, if any: `candidates(paths).first()`.
    pub fn best(&mut self, paths: &ControlPathSet) -> Option<Candidate> {
        self.candidates(paths).into_iter().next()
    }

    /// Adds a screen under `id` (ids need not be dense or ordered; ties prefer lower ids).
    ///
    /// # Complexity
    /// O(|x| log |x|) plus the amortised re-freeze (see [`DedupIndex`]).
    pub fn insert(&mut self, id: ScreenId, paths: &ControlPathSet) {
        let (s, _) = self.look_up_query(paths);
        self.insert_looked(id, paths, &s.looked, &s.q);
        self.scratch = s;
    }

    /// Inserts `paths` (tokens `looked`, NONE when new; ranks of the known ones `q`,
    /// ascending).
    fn insert_looked(&mut self, id: ScreenId, paths: &ControlPathSet, looked: &[u32], q: &[u32]) {
        let e = self.entries.len() as u32;
        // New tokens rank after every fresh token so far and before the frozen ones, in
        // order of creation: the ranks come out sorted without a sort.
        let split = q.partition_point(|r| *r < FROZEN_BASE);
        let mut ranks: Vec<u32> = Vec::with_capacity(paths.len());
        ranks.extend_from_slice(&q[..split]);
        for (pid, &known) in paths.ids().iter().zip(looked) {
            if known == NONE {
                let t = self.tokens;
                self.token_of.insert(pid.0, t);
                self.tokens += 1;
                self.first_posting.push(NONE);
                ranks.push(self.rank(t));
            }
        }
        ranks.extend_from_slice(&q[split..]);
        debug_assert!(ranks.is_sorted());
        if ranks.is_empty() {
            self.empty.push(e);
        }
        let m = ranks.len() as u32;
        let p = Self::prefix_len(self.tau, ranks.len());
        for &r in &ranks[..p] {
            let tok = self.token_at_rank(r);
            self.post(tok, e, m);
        }
        self.entries.push(Entry {
            id,
            ranks: ranks.into_boxed_slice(),
        });
        self.stamp.push(0);
        if self.entries.len() >= 256 && self.entries.len() >= 2 * self.frozen_at {
            self.refreeze();
        }
    }

    /// Finds the best structural match of `paths`, or inserts it as `new_id` when there
    /// is none (and returns `None`).
    pub fn insert_or_match(
        &mut self,
        new_id: ScreenId,
        paths: &ControlPathSet,
    ) -> Option<Candidate> {
        let (s, unknown) = self.look_up_query(paths);
        let best = self
            .candidates_of(s.looked.len(), &s.q, unknown)
            .into_iter()
            .next();
        if best.is_none() {
            self.insert_looked(new_id, paths, &s.looked, &s.q);
        }
        self.scratch = s;
        best
    }

    /// Recomputes the token order from the current document frequencies (rarest first,
    /// ties in the order of the tokens before), renumbers the tokens in that order and rebuilds the postings.
    /// Called automatically when the index doubles (from 256 entries on); call it after a
    /// bulk load to make later queries fast.
    ///
    /// # Complexity
    /// O(total paths + distinct paths · log(distinct paths)).
    pub fn refreeze(&mut self) {
        let ntok = self.tokens as usize;
        let mut df = vec![0u32; ntok];
        for e in &self.entries {
            for r in &e.ranks {
                df[self.token_at_rank(*r) as usize] += 1;
            }
        }
        // (df, old token) sorted, packed in one word (half the memory of a tuple with
        // the path id, at the re-freeze that sets the index's peak): the new token
        // number is the position.
        let mut order: Vec<u64> = df
            .iter()
            .enumerate()
            .map(|(t, &d)| u64::from(d) << 32 | t as u64)
            .collect();
        drop(df);
        order.sort_unstable();
        let mut new_tok = vec![0u32; ntok];
        for (pos, key) in order.iter().enumerate() {
            new_tok[(key & u64::from(u32::MAX)) as usize] = pos as u32;
        }
        // The most frequent tokens (the last ones), if in two or more sets, are hot.
        let hot = order
            .iter()
            .rev()
            .take(HOT_MAX)
            .take_while(|key| *key >> 32 >= 2)
            .count();
        drop(order);
        self.hot_from = (ntok - hot) as u32;
        self.token_of.remap_values(|t| new_tok[t as usize]);
        let hot_from = self.hot_from;
        self.hot = HotMap::new(self.token_of.iter().filter(|(_, t)| *t >= hot_from));
        // Map every entry's ranks through old token -> new token -> new rank.
        let old_frozen = self.frozen;
        let old_rank_to_tok = |r: u32| {
            if r >= FROZEN_BASE {
                r - FROZEN_BASE
            } else {
                r + old_frozen
            }
        };
        for e in &mut self.entries {
            for r in &mut e.ranks {
                *r = FROZEN_BASE + new_tok[old_rank_to_tok(*r) as usize];
            }
            e.ranks.sort_unstable();
        }
        drop(new_tok);
        self.frozen = self.tokens;
        self.first_posting.iter_mut().for_each(|p| *p = NONE);
        self.lists = Vec::new();
        let mut building: Vec<Vec<(u32, u32)>> = Vec::new();
        // Entries in index order: each list comes out sorted by entry; sort by size after.
        for i in 0..self.entries.len() {
            let n = self.entries[i].ranks.len();
            let p = Self::prefix_len(self.tau, n);
            for j in 0..p {
                let tok = self.entries[i].ranks[j] - FROZEN_BASE;
                let slot = self.first_posting[tok as usize];
                if slot == NONE {
                    self.first_posting[tok as usize] = i as u32;
                } else if slot & LIST != 0 {
                    building[(slot & !LIST) as usize].push((n as u32, i as u32));
                } else {
                    let first = (self.entries[slot as usize].ranks.len() as u32, slot);
                    self.first_posting[tok as usize] = LIST | building.len() as u32;
                    building.push(vec![first, (n as u32, i as u32)]);
                }
            }
        }
        self.lists = building
            .into_iter()
            .map(|mut list| {
                list.sort_unstable();
                PostingList::of_sorted(list)
            })
            .collect();
        self.frozen_at = self.entries.len();
    }

    /// The brute-force answer [`DedupIndex::candidates`] must equal: every screen of
    /// `sets` (id, set) with `S_xml >= tau`, best first.
    ///
    /// # Complexity
    /// O(n (|x| + |y|)).
    pub fn brute_force(
        tau: f64,
        sets: &[(ScreenId, ControlPathSet)],
        paths: &ControlPathSet,
    ) -> Vec<Candidate> {
        let tau = if tau.is_nan() {
            1.0
        } else {
            tau.clamp(0.0, 1.0)
        };
        let mut out: Vec<Candidate> = sets
            .iter()
            .map(|(id, s)| Candidate {
                id: *id,
                similarity: s.jaccard(paths),
            })
            .filter(|c| c.similarity >= tau)
            .collect();
        sort_candidates(&mut out);
        out
    }
}

fn sort_candidates(v: &mut [Candidate]) {
    v.sort_by(|a, b| {
        b.similarity
            .total_cmp(&a.similarity)
            .then_with(|| a.id.cmp(&b.id))
    });
}

/// |A ∩ B| of two ascending rank lists.
fn intersect_sorted(a: &[u32], b: &[u32]) -> usize {
    let (mut i, mut j, mut n) = (0, 0, 0);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                n += 1;
                i += 1;
                j += 1;
            }
        }
    }
    n
}

/// `|a ∩ b|` for ascending `a` and `b` when it is at least `need`, else `None`, found
/// out as soon as one side has missed too many to reach `need` (each path of `a` not in
/// `b`, or of `b` not in `a`, lowers the most the intersection can still be).
fn intersect_at_least(a: &[u32], b: &[u32], need: usize) -> Option<usize> {
    let mut a_slack = a.len().checked_sub(need)?;
    let mut b_slack = b.len().checked_sub(need)?;
    let (mut i, mut j, mut n) = (0, 0, 0);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Less => {
                a_slack = a_slack.checked_sub(1)?;
                i += 1;
            }
            std::cmp::Ordering::Greater => {
                b_slack = b_slack.checked_sub(1)?;
                j += 1;
            }
            std::cmp::Ordering::Equal => {
                n += 1;
                i += 1;
                j += 1;
            }
        }
    }
    (n >= need).then_some(n)
}

// ---------------------------------------------------------------------------------------
// The whole rule
// ---------------------------------------------------------------------------------------

/// Settings of a [`ScreenDeduper`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DedupConfig {
    /// tau_xml: the least S_xml at which two screens may merge.
    pub tau_xml: f64,
    /// Whether different known foreground activities keep screens apart (default true).
    pub same_activity: bool,
    /// Whether dialogs that say different things are different screens (default true):
    /// two observations merge only when their [`Observed::dialog`] keys are equal (both
    /// `None` for full screens). A confirmation, alert or promo panel is defined by its
    /// text, which a structural rule cannot see (every alert dialog has the same
    /// `message`, `button1`, `button2` tree) and a text-blind visual judge cannot either.
    pub dialog_text: bool,
    /// Whether full screens with different titles are different screens (default true):
    /// two observations that both have a title ([`Observed::title`]) merge only when the
    /// keys are equal; an observation without one (no app bar, a collapsing header
    /// that hides it) is compared by structure and the judge alone. Settings sub-pages, text pages and forms of
    /// one layout have the same control paths and the same layout in a screenshot; the
    /// title in their app bar ([`Screen::title`]) is what tells "Notifications" from
    /// "Storage", while an item's detail page keeps its template's title whatever item
    /// it shows.
    pub title_text: bool,
}

impl Default for DedupConfig {
    fn default() -> Self {
        DedupConfig {
            tau_xml: DEFAULT_TAU_XML,
            same_activity: true,
            dialog_text: true,
            title_text: true,
        }
    }
}

/// One observation handed to [`ScreenDeduper::observe`].
#[derive(Clone, Copy, Debug)]
pub struct Observed<'a> {
    /// P(s) of the observed screen.
    pub paths: &'a ControlPathSet,
    /// The screenshot, when one was taken.
    pub screenshot: Option<&'a Screenshot>,
    /// The app package (usually [`Screen::package`]); screens of different packages never
    /// merge.
    pub package: &'a str,
    /// The foreground activity, when known.
    pub activity: Option<&'a str>,
    /// The text identity of a dialog ([`Screen::dialog_text_key`]), `None` for a full
    /// screen or when unknown.
    pub dialog: Option<u64>,
    /// The title of a full screen ([`Screen::title_key`]), `None` for a dialog, a screen
    /// without a title, or when unknown.
    pub title: Option<u64>,
}

/// What [`ScreenDeduper::observe`] decided.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DedupOutcome {
    /// The observation is this existing screen.
    Existing(ScreenId),
    /// The observation is a new screen, now known under this id.
    New(ScreenId),
}

impl DedupOutcome {
    /// The screen id either way.
    pub fn id(self) -> ScreenId {
        match self {
            DedupOutcome::Existing(id) | DedupOutcome::New(id) => id,
        }
    }

    /// Whether a new screen was created.
    pub fn is_new(self) -> bool {
        matches!(self, DedupOutcome::New(_))
    }
}

#[derive(Clone, Debug, Default)]
struct Representative {
    activity: Option<String>,
    screenshot: Option<Screenshot>,
    dialog: Option<u64>,
    title: Option<u64>,
}

/// The dedup rule of the method, applied one observation at a time: package rule,
/// activity rule, `S_xml >= tau_xml` through a [`DedupIndex`] (one per package), then the
/// [`VisualJudge`] on the structural candidates only, best first.
///
/// Screen ids are dense from 0 in creation order, so they line up with
/// [`UiGraph::add_screen`]; [`ScreenDeduper::observe_into`] keeps a graph in step, and
/// [`ScreenDeduper::from_graph`] resumes from an existing graph.
///
/// # Complexity
/// Per observation: one [`DedupIndex`] query and insert in the package's index, plus one
/// judge call per structural candidate until one agrees.
pub struct ScreenDeduper {
    config: DedupConfig,
    judge: Box<dyn VisualJudge>,
    by_package: HashMap<String, PackageIndex>,
    reps: Vec<Representative>,
    judge_calls: u64,
}

/// One package's representatives: the similarity index, and a shortcut to those whose
/// path set a new observation repeats exactly (a recapture of an unchanged screen).
struct PackageIndex {
    index: DedupIndex,
    /// [`set_key`] -> the representatives (positions in `index`) with such a set; a key
    /// only narrows the search, [`DedupIndex::identical_entries`] decides.
    identical: HashMap<u64, Vec<u32>>,
}

/// A cheap key of a path set for [`PackageIndex::identical`]: its size and the wrapping
/// sum of its ids (the ids are hashes, so sums of different sets rarely meet).
fn set_key(paths: &ControlPathSet) -> u64 {
    paths
        .ids()
        .iter()
        .fold(paths.len() as u64, |h, id| h.wrapping_add(id.0))
}

impl fmt::Debug for ScreenDeduper {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ScreenDeduper")
            .field("config", &self.config)
            .field("judge", &self.judge.name())
            .field("screens", &self.reps.len())
            .finish_non_exhaustive()
    }
}

impl ScreenDeduper {
    /// A deduper with `config` and `judge`.
    pub fn new(config: DedupConfig, judge: Box<dyn VisualJudge>) -> Self {
        ScreenDeduper {
            config,
            judge,
            by_package: HashMap::new(),
            reps: Vec::new(),
            judge_calls: 0,
        }
    }

    /// XML-only dedup ([`AlwaysSame`]) at threshold `tau_xml`.
    pub fn xml_only(tau_xml: f64) -> Self {
        Self::new(
            DedupConfig {
                tau_xml,
                ..DedupConfig::default()
            },
            Box::new(AlwaysSame),
        )
    }

    /// A deduper that already knows every screen of `graph` (ids preserved). Screenshot
    /// references are resolved against `base_dir` (the graph file's folder).
    pub fn from_graph(
        graph: &UiGraph,
        config: DedupConfig,
        judge: Box<dyn VisualJudge>,
        base_dir: Option<&std::path::Path>,
    ) -> Self {
        let mut d = Self::new(config, judge);
        for (id, node) in graph.screens() {
            let shot = node.screenshot.as_ref().map(|s| {
                Screenshot::File(base_dir.map_or_else(|| PathBuf::from(s), |b| b.join(s)))
            });
            if node.paths.is_empty() && node.screen.nodes.is_empty() {
                // A screen known without its view tree (e.g. from a DroidBot utg.js
                // node): keep its id, but it must not absorb other tree-less screens.
                d.reserve_id(id);
            } else {
                let obs = Observed {
                    paths: &node.paths,
                    screenshot: None,
                    package: &node.package,
                    activity: node.activity.as_deref(),
                    dialog: node.screen.dialog_text_key(),
                    title: node.screen.title_key(),
                };
                d.add(id, &obs, shot);
            }
        }
        d
    }

    /// The settings.
    pub fn config(&self) -> &DedupConfig {
        &self.config
    }

    /// Number of distinct screens so far.
    pub fn screen_count(&self) -> usize {
        self.reps.len()
    }

    /// How many times the visual judge was consulted.
    pub fn judge_calls(&self) -> u64 {
        self.judge_calls
    }

    fn reserve_id(&mut self, id: ScreenId) {
        let i = id.0 as usize;
        if self.reps.len() <= i {
            self.reps.resize_with(i + 1, Representative::default);
        }
    }

    fn add(&mut self, id: ScreenId, obs: &Observed<'_>, screenshot: Option<Screenshot>) {
        let (paths, package, activity) = (obs.paths, obs.package, obs.activity);
        let tau = self.config.tau_xml;
        let pk = self
            .by_package
            .entry(package.to_string())
            .or_insert_with(|| PackageIndex {
                index: DedupIndex::new(tau),
                identical: HashMap::new(),
            });
        let e = pk.index.len() as u32;
        pk.index.insert(id, paths);
        pk.identical.entry(set_key(paths)).or_default().push(e);
        self.reserve_id(id);
        self.reps[id.0 as usize] = Representative {
            activity: activity.map(str::to_string),
            screenshot,
            dialog: obs.dialog,
            title: obs.title,
        };
    }

    /// The existing screen this observation is (best structural candidate of the same
    /// package that passes the activity rule and the judge), without recording anything.
    ///
    /// Representatives with exactly the observation's path set (S_xml = 1, the first in
    /// that order, lowest id first) are tried before the index is asked for the others,
    /// so a recapture of an unchanged screen skips the candidate search; the order of
    /// the candidates tried, and so the answer and the judge's calls, stay the same.
    pub fn find(&mut self, obs: &Observed<'_>) -> Result<Option<Candidate>> {
        let Some(pk) = self.by_package.get_mut(obs.package) else {
            return Ok(None);
        };
        // (Above a threshold of 1 nothing matches, not even an identical set.)
        let identical = match pk.identical.get(&set_key(obs.paths)) {
            Some(es) if self.config.tau_xml <= 1.0 => pk.index.identical_entries(es, obs.paths),
            _ => Vec::new(),
        };
        for &id in &identical {
            if self.accepts(id, obs)? {
                return Ok(Some(Candidate {
                    id,
                    similarity: 1.0,
                }));
            }
        }
        let Some(pk) = self.by_package.get_mut(obs.package) else {
            return Ok(None);
        };
        for c in pk.index.candidates(obs.paths) {
            if !identical.contains(&c.id) && self.accepts(c.id, obs)? {
                return Ok(Some(c));
            }
        }
        Ok(None)
    }

    /// Whether representative `id` passes the activity and dialog rules and the judge
    /// for `obs` (its structure already close enough).
    fn accepts(&mut self, id: ScreenId, obs: &Observed<'_>) -> Result<bool> {
        let rep = &self.reps[id.0 as usize];
        if self.config.same_activity {
            if let (Some(a), Some(b)) = (rep.activity.as_deref(), obs.activity) {
                if a != b {
                    return Ok(false);
                }
            }
        }
        if self.config.dialog_text && rep.dialog != obs.dialog {
            return Ok(false);
        }
        if self.config.title_text {
            if let (Some(a), Some(b)) = (rep.title, obs.title) {
                if a != b {
                    return Ok(false);
                }
            }
        }
        self.judge_calls += 1;
        self.judge.same(rep.screenshot.as_ref(), obs.screenshot)
    }

    /// Applies the rule: the existing screen, or a new id (the next dense one).
    pub fn observe(&mut self, obs: &Observed<'_>) -> Result<DedupOutcome> {
        if let Some(c) = self.find(obs)? {
            return Ok(DedupOutcome::Existing(c.id));
        }
        let id = ScreenId(self.reps.len() as u32);
        self.add(id, obs, obs.screenshot.cloned());
        Ok(DedupOutcome::New(id))
    }

    /// Applies the rule and keeps `graph` in step: a new screen becomes a
    /// [`ScreenNode`] (screenshot reference `screenshot_ref`, relative to the graph file),
    /// an existing one gets one more member.
    ///
    /// `graph` must hold exactly the screens this deduper knows (build it with
    /// [`ScreenDeduper::from_graph`] when resuming).
    pub fn observe_into(
        &mut self,
        graph: &mut UiGraph,
        screen: Screen,
        screenshot: Option<&Screenshot>,
        screenshot_ref: Option<String>,
        activity: Option<&str>,
    ) -> Result<DedupOutcome> {
        self.check_in_step(graph)?;
        let paths = screen.control_paths();
        let package = screen.package().to_string();
        let obs = Observed {
            paths: &paths,
            screenshot,
            package: &package,
            activity,
            dialog: screen.dialog_text_key(),
            title: screen.title_key(),
        };
        if let Some(c) = self.find(&obs)? {
            if let Some(n) = graph.screen_mut(c.id) {
                n.members += 1;
            }
            return Ok(DedupOutcome::Existing(c.id));
        }
        self.add_into(graph, screen, &obs, screenshot_ref)
            .map(DedupOutcome::New)
    }

    /// Adds `screen` to `graph` and to this deduper as a new screen, without asking
    /// whether it is an existing one: for a caller that already asked [`ScreenDeduper::find`]
    /// (and, say, wrote the screenshot to a file in between). `obs` describes `screen`
    /// (its paths, package, activity and dialog key); its screenshot is the one the
    /// deduper keeps for later comparisons; `screenshot_ref` goes into the node.
    ///
    /// # Errors
    /// [`GraphError::Judge`] when `graph` does not hold exactly the screens this deduper
    /// knows.
    pub fn add_into(
        &mut self,
        graph: &mut UiGraph,
        screen: Screen,
        obs: &Observed<'_>,
        screenshot_ref: Option<String>,
    ) -> Result<ScreenId> {
        self.check_in_step(graph)?;
        let node = ScreenNode {
            paths: obs.paths.clone(),
            package: obs.package.to_string(),
            activity: obs.activity.map(str::to_string),
            screenshot: screenshot_ref,
            members: 1,
            screen,
        };
        let id = graph.add_screen(node);
        self.add(id, obs, obs.screenshot.cloned());
        Ok(id)
    }

    /// The graph kept in step must hold exactly the screens this deduper knows.
    fn check_in_step(&self, graph: &UiGraph) -> Result<()> {
        if graph.screen_count() == self.reps.len() {
            return Ok(());
        }
        Err(GraphError::Judge {
            message: format!(
                "the graph has {} screens but the deduper knows {}; build the deduper with ScreenDeduper::from_graph",
                graph.screen_count(),
                self.reps.len()
            ),
        })
    }
}

/// Groups `sets` greedily in order under the XML-only rule (package rule plus
/// `S_xml >= tau`, best representative first): `result[i]` is the group of `sets[i]`,
/// groups numbered from 0 in order of first appearance. This is what
/// `sage graph dedup` computes.
///
/// # Complexity
/// n index queries; see [`DedupIndex`].
pub fn group_xml_only(tau: f64, sets: &[(&str, &ControlPathSet)]) -> Vec<ScreenId> {
    let mut d = ScreenDeduper::xml_only(tau);
    sets.iter()
        .map(|(package, paths)| {
            let obs = Observed {
                paths,
                screenshot: None,
                package,
                activity: None,
                dialog: None,
                title: None,
            };
            // AlwaysSame never fails, so neither does observe.
            d.observe(&obs).map_or(ScreenId(u32::MAX), DedupOutcome::id)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::path::ControlPathId;
    use proptest::prelude::*;

    fn set(ids: &[u64]) -> ControlPathSet {
        ControlPathSet::from_ids(ids.iter().map(|i| ControlPathId(*i)).collect())
    }

    #[test]
    fn finds_exact_and_near_duplicates_only_above_tau() {
        let mut ix = DedupIndex::new(0.8);
        let a = set(&(0..100).collect::<Vec<_>>());
        ix.insert(ScreenId(0), &a);
        let near = set(&(0..90).chain(1000..1005).collect::<Vec<_>>()); // 90/105
        let far = set(&(0..60).chain(2000..2040).collect::<Vec<_>>()); // 60/140
        assert_eq!(ix.best(&a).map(|c| c.id), Some(ScreenId(0)));
        let c = ix.best(&near).unwrap();
        assert!((c.similarity - 90.0 / 105.0).abs() < 1e-12);
        assert!(ix.best(&far).is_none());
    }

    /// A posting list keeps its pairs sorted by (size, entry) through the change from
    /// inline pairs to a vector and from a vector to runs of one size, whatever the
    /// insertion order (new entries are usually, but not always, the largest).
    #[test]
    fn posting_lists_stay_sorted_through_every_form() {
        let flatten = |l: &PostingList| -> Vec<(u32, u32)> {
            match l {
                PostingList::Runs(runs) => runs
                    .iter()
                    .flat_map(|(m, run)| run.iter().map(move |e| (*m, *e)))
                    .collect(),
                _ => l.pairs().unwrap_or(&[]).to_vec(),
            }
        };
        for order in 0..3u32 {
            let mut l = PostingList::of_sorted(Vec::new());
            let mut want = Vec::new();
            for k in 0..(SMALL_LIST as u32 * 3) {
                let e = match order {
                    0 => k,                  // always the newest entry
                    1 => 10_000 - k,         // always the oldest
                    _ => (k * 7919) % 1_000, // scattered
                };
                let m = 200 + (k * 31) % 5;
                l.insert(m, e);
                want.push((m, e));
                want.sort_unstable();
                assert_eq!(flatten(&l), want, "order {order}, after {} inserts", k + 1);
                let inline = usize::try_from(k).unwrap() < INLINE;
                assert_eq!(matches!(l, PostingList::Inline { .. }), inline);
            }
            assert!(matches!(l, PostingList::Runs(_)));
        }
    }

    #[test]
    fn empty_sets_match_only_each_other() {
        let mut ix = DedupIndex::new(0.5);
        ix.insert(ScreenId(0), &set(&[1, 2]));
        assert!(ix.best(&set(&[])).is_none());
        ix.insert(ScreenId(1), &set(&[]));
        assert_eq!(ix.best(&set(&[])).map(|c| c.id), Some(ScreenId(1)));
        assert_eq!(ix.best(&set(&[1, 2])).map(|c| c.id), Some(ScreenId(0)));
    }

    #[test]
    fn different_packages_never_merge_and_activity_splits() {
        let mut d = ScreenDeduper::xml_only(0.5);
        let s = set(&[1, 2, 3]);
        let o = |package, activity| Observed {
            paths: &s,
            screenshot: None,
            package,
            activity,
            dialog: None,
            title: None,
        };
        assert_eq!(
            d.observe(&o("a", None)).unwrap(),
            DedupOutcome::New(ScreenId(0))
        );
        assert_eq!(
            d.observe(&o("b", None)).unwrap(),
            DedupOutcome::New(ScreenId(1))
        );
        assert_eq!(
            d.observe(&o("a", Some("X"))).unwrap(),
            DedupOutcome::Existing(ScreenId(0))
        );
        let mut d2 = ScreenDeduper::xml_only(0.5);
        d2.observe(&o("a", Some("X"))).unwrap();
        assert_eq!(
            d2.observe(&o("a", Some("Y"))).unwrap(),
            DedupOutcome::New(ScreenId(1))
        );
        assert_eq!(
            d2.observe(&o("a", Some("Y"))).unwrap(),
            DedupOutcome::Existing(ScreenId(1))
        );
    }

    #[derive(Debug)]
    struct Never;
    impl VisualJudge for Never {
        fn same(&self, _: Option<&Screenshot>, _: Option<&Screenshot>) -> Result<bool> {
            Ok(false)
        }
        fn name(&self) -> &'static str {
            "never"
        }
    }

    #[test]
    fn judge_is_asked_only_for_structural_candidates_and_can_veto() {
        let mut d = ScreenDeduper::new(DedupConfig::default(), Box::new(Never));
        let a = set(&(0..50).collect::<Vec<_>>());
        let b = set(&(100..150).collect::<Vec<_>>());
        let o = |paths| Observed {
            paths,
            screenshot: None,
            package: "p",
            activity: None,
            dialog: None,
            title: None,
        };
        assert!(d.observe(&o(&a)).unwrap().is_new());
        assert!(d.observe(&o(&b)).unwrap().is_new());
        assert_eq!(
            d.judge_calls(),
            0,
            "disjoint screens must not reach the judge"
        );
        assert!(
            d.observe(&o(&a)).unwrap().is_new(),
            "the judge vetoed the merge"
        );
        assert_eq!(d.judge_calls(), 1);
    }

    /// Sets drawn from a small universe with a skewed (Zipf-like) frequency, so that
    /// near-duplicates and shared common paths are frequent.
    fn arb_sets() -> impl Strategy<Value = Vec<Vec<u64>>> {
        let one = prop::collection::vec(
            prop_oneof![3 => 0u64..8, 2 => 0u64..40, 1 => 0u64..400],
            0..40,
        );
        prop::collection::vec(one, 1..700)
    }

    /// Chains of near-duplicates: each set is an earlier one with a few paths dropped and
    /// a few added, so many pairs sit right around the threshold.
    fn arb_chains() -> impl Strategy<Value = Vec<(usize, usize, Vec<u64>)>> {
        prop::collection::vec(
            (
                0usize..50,
                0usize..12,
                prop::collection::vec(0u64..5000, 0..12),
            ),
            1..400,
        )
    }

    /// The hot map and the bitmap read-back give every query the tokens and the sorted
    /// ranks a plain lookup and sort give, and leave the bits clear.
    #[test]
    fn hot_tokens_give_the_ranks_of_a_plain_sort() {
        // A skewed universe: ids 1..=400 are in most sets (hot after a freeze), the rest
        // rare, and some sets hold more than HOT_SPILL hot tokens of one bitmap word.
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let sets: Vec<ControlPathSet> = (0..700)
            .map(|_| {
                let mut v: Vec<u64> = (1..=400).filter(|_| next() % 4 != 0).collect();
                v.extend((0..30).map(|_| 1_000 + next() % 20_000));
                set(&v)
            })
            .collect();
        let mut ix = DedupIndex::new(0.7);
        for (i, q) in sets.iter().enumerate() {
            ix.insert(ScreenId(i as u32), q);
        }
        assert!(
            ix.frozen - ix.hot_from > 300,
            "a hot range spanning several words"
        );
        let mut s = Scratch::default();
        for q in sets.iter().step_by(7) {
            ix.lookup(q, &mut s.looked, &mut s.pending);
            let plain: Vec<u32> = q
                .ids()
                .iter()
                .map(|id| ix.token_of.get(id.0).unwrap_or(NONE))
                .collect();
            assert_eq!(s.looked, plain, "tokens, hot map or not");
            let unknown = ix.ranks_of(&s.looked, &mut s.q, &mut s.hot_bits);
            let mut want: Vec<u32> = plain
                .iter()
                .filter(|t| **t != NONE)
                .map(|t| ix.rank(*t))
                .collect();
            want.sort_unstable();
            assert_eq!(s.q, want);
            assert_eq!(unknown, plain.len() - want.len());
            assert!(s.hot_bits.iter().all(|w| *w == 0), "bits cleared");
        }
        // A query of unknown paths only, and an empty one.
        let fresh = set(&[900_001, 900_002]);
        ix.lookup(&fresh, &mut s.looked, &mut s.pending);
        assert_eq!(ix.ranks_of(&s.looked, &mut s.q, &mut s.hot_bits), 2);
        assert!(s.q.is_empty());
        ix.lookup(&set(&[]), &mut s.looked, &mut s.pending);
        assert_eq!(ix.ranks_of(&s.looked, &mut s.q, &mut s.hot_bits), 0);
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]
        #[test]
        fn index_equals_brute_force_on_near_duplicates(steps in arb_chains(), tau in 0.3f64..1.0) {
            let mut ix = DedupIndex::new(tau);
            let mut all: Vec<(ScreenId, ControlPathSet)> = Vec::new();
            let mut made: Vec<Vec<u64>> = vec![(10_000..10_080).collect()];
            for (i, (from, drop, add)) in steps.iter().enumerate() {
                let mut v = made[from % made.len()].clone();
                let keep = v.len().saturating_sub(*drop);
                v.truncate(keep);
                v.extend(add);
                made.push(v.clone());
                let q = set(&v);
                prop_assert_eq!(ix.candidates(&q), DedupIndex::brute_force(tau, &all, &q));
                if i % 4 != 3 {
                    ix.insert(ScreenId(i as u32), &q);
                    all.push((ScreenId(i as u32), q));
                }
            }
        }
    }

    /// A judge that calls two screens the same when their screenshot bytes are equal.
    struct SameBytes;

    impl VisualJudge for SameBytes {
        fn same(
            &self,
            existing: Option<&Screenshot>,
            observed: Option<&Screenshot>,
        ) -> Result<bool> {
            Ok(match (existing, observed) {
                (Some(a), Some(b)) => a.bytes()? == b.bytes()?,
                (a, b) => a.is_none() && b.is_none(),
            })
        }

        fn name(&self) -> &'static str {
            "same-bytes"
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]
        /// The deduper, with its shortcut for identical sets, picks what the rule picks
        /// when every representative of the package is tried in the rule's order (highest
        /// S_xml, then lowest id), and calls the judge exactly as often; observations
        /// repeat earlier sets exactly most of the time, as recaptures do.
        #[test]
        fn deduper_equals_the_rule_tried_in_order(
            steps in prop::collection::vec((0usize..1000, 0u8..3, 0usize..4, prop::collection::vec(0u64..300, 0..6), 0u8..2), 1..120),
            tau in prop_oneof![Just(0.0), Just(1.0), 0.3f64..1.0],
        ) {
            let mut dedup = ScreenDeduper::new(DedupConfig { tau_xml: tau, ..DedupConfig::default() }, Box::new(SameBytes));
            let mut reps: Vec<(u8, ControlPathSet, u8)> = Vec::new();
            let mut made: Vec<Vec<u64>> = vec![(1000..1040).collect()];
            let mut calls = 0u64;
            for (from, package, drop, add, shot) in &steps {
                // Usually an earlier set exactly, otherwise one with a few paths changed.
                let mut v = made[from % made.len()].clone();
                if from % 4 == 0 {
                    v.truncate(v.len().saturating_sub(*drop));
                    v.extend(add);
                }
                made.push(v.clone());
                let paths = set(&v);
                let pkg = format!("p{package}");
                let shot_bytes = Screenshot::Bytes(Arc::from(vec![*shot]));
                let obs = Observed { paths: &paths, screenshot: Some(&shot_bytes), package: &pkg, activity: None, dialog: None, title: None };
                // The rule, tried in order over every representative of the package.
                let mut order: Vec<(f64, usize)> = reps
                    .iter()
                    .enumerate()
                    .filter(|(_, (p, s, _))| p == package && s.jaccard(&paths) >= tau)
                    .map(|(i, (_, s, _))| (s.jaccard(&paths), i))
                    .collect();
                order.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
                let mut want = None;
                for (_, i) in order {
                    calls += 1;
                    if reps[i].2 == *shot {
                        want = Some(i);
                        break;
                    }
                }
                let got = dedup.observe(&obs).unwrap();
                if let Some(i) = want {
                    prop_assert_eq!(got, DedupOutcome::Existing(ScreenId(i as u32)));
                } else {
                    prop_assert_eq!(got, DedupOutcome::New(ScreenId(reps.len() as u32)));
                    reps.push((*package, paths.clone(), *shot));
                }
                prop_assert_eq!(dedup.judge_calls(), calls);
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]
        /// The merge that gives up early answers the full intersection whenever that
        /// reaches `need`, and nothing otherwise.
        #[test]
        fn intersect_at_least_is_the_intersection_when_it_reaches_need(
            a in prop::collection::btree_set(0u32..60, 0..40),
            b in prop::collection::btree_set(0u32..60, 0..40),
            need in 0usize..45,
        ) {
            let (a, b): (Vec<u32>, Vec<u32>) = (a.into_iter().collect(), b.into_iter().collect());
            let inter = intersect_sorted(&a, &b);
            prop_assert_eq!(intersect_at_least(&a, &b, need), (inter >= need).then_some(inter));
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
        /// The index answers exactly like the brute-force scan, for every query, through
        /// re-freezes (more than 256 inserts) and for every threshold.
        #[test]
        fn index_equals_brute_force(sets in arb_sets(), tau in prop_oneof![Just(0.0), Just(1.0), 0.05f64..1.0]) {
            let mut ix = DedupIndex::new(tau);
            let mut all: Vec<(ScreenId, ControlPathSet)> = Vec::new();
            for (i, s) in sets.iter().enumerate() {
                let q = set(s);
                let got = ix.candidates(&q);
                let want = DedupIndex::brute_force(tau, &all, &q);
                prop_assert_eq!(got, want);
                // Insert two sets in three so that queries see both hits and misses.
                if i % 3 != 2 {
                    ix.insert(ScreenId(i as u32), &q);
                    all.push((ScreenId(i as u32), q));
                }
            }
        }
    }
}

#[cfg(test)]
mod dialog_tests {
    use std::fmt::Write as _;

    use super::*;

    /// A confirmation dialog (one window inset from the display edges) saying `message`,
    /// with a scrollable list of `rows` under it.
    fn dialog(message: &str, rows: &[&str]) -> Screen {
        let mut items = String::new();
        for r in rows {
            let _ = write!(
                items,
                r#"<node class="android.widget.TextView" resource-id="p:id/row" text="{r}" package="p" bounds="[40,700][1040,760]"/>"#
            );
        }
        let xml = format!(
            r#"<?xml version="1.0"?><hierarchy rotation="0"><node class="android.widget.FrameLayout" package="p" bounds="[27,600][1053,1300]"><node class="android.widget.TextView" resource-id="android:id/message" text="{message}" package="p" bounds="[40,620][1040,680]"/><node class="android.widget.ListView" resource-id="p:id/list" scrollable="true" package="p" bounds="[40,700][1040,1100]">{items}</node><node class="android.widget.Button" resource-id="android:id/button1" text="OK" package="p" bounds="[800,1200][1000,1280]"/></node></hierarchy>"#
        );
        Screen::parse(&xml, "dialog").unwrap()
    }

    fn observe(d: &mut ScreenDeduper, s: &Screen) -> DedupOutcome {
        let paths = s.control_paths();
        d.observe(&Observed {
            paths: &paths,
            screenshot: None,
            package: s.package(),
            activity: None,
            dialog: s.dialog_text_key(),
            title: s.title_key(),
        })
        .unwrap()
    }

    #[test]
    fn a_dialog_is_keyed_by_its_text_without_digits_or_scrolled_content() {
        let a = dialog("Clear the cache?", &["one", "two"]);
        assert!(a.is_dialog());
        let key = a.dialog_text_key().expect("a dialog has a key");
        assert_eq!(
            dialog("Clear the cache?", &["three"]).dialog_text_key(),
            Some(key),
            "scrolled content is not the dialog's identity"
        );
        assert_ne!(
            dialog("Sign out?", &["one", "two"]).dialog_text_key(),
            Some(key)
        );
        assert_eq!(
            dialog("Deleting 12 of 340 files", &[]).dialog_text_key(),
            dialog("Deleting 7 of 340 files", &[]).dialog_text_key(),
            "digit runs do not count"
        );
        assert_ne!(
            dialog("Deleting 12 files", &[]).dialog_text_key(),
            dialog("Deleting 12 of 340 files", &[]).dialog_text_key()
        );
        let full = Screen::parse(
            r#"<hierarchy><node class="android.widget.FrameLayout" package="p" bounds="[0,63][1080,1920]"><node class="android.widget.TextView" text="Clear the cache?" package="p" bounds="[40,620][1040,680]"/></node></hierarchy>"#,
            "full",
        )
        .unwrap();
        assert!(!full.is_dialog());
        assert_eq!(
            full.dialog_text_key(),
            None,
            "a full screen's text is content"
        );
        assert!(!Screen::default().is_dialog());
    }

    #[test]
    fn dialogs_saying_different_things_stay_apart_unless_the_rule_is_off() {
        let (a, b) = (dialog("Clear the cache?", &[]), dialog("Sign out?", &[]));
        assert_eq!(a.control_paths(), b.control_paths(), "one structure");
        let mut d = ScreenDeduper::xml_only(DEFAULT_TAU_XML);
        assert_eq!(observe(&mut d, &a), DedupOutcome::New(ScreenId(0)));
        assert_eq!(observe(&mut d, &b), DedupOutcome::New(ScreenId(1)));
        assert_eq!(
            observe(&mut d, &dialog("Clear the cache?", &["x"])),
            DedupOutcome::Existing(ScreenId(0))
        );
        let mut off = ScreenDeduper::new(
            DedupConfig {
                dialog_text: false,
                ..DedupConfig::default()
            },
            Box::new(AlwaysSame),
        );
        assert_eq!(observe(&mut off, &a), DedupOutcome::New(ScreenId(0)));
        assert_eq!(observe(&mut off, &b), DedupOutcome::Existing(ScreenId(0)));
    }

    #[test]
    fn a_resumed_deduper_keeps_the_dialog_keys_of_its_graph() {
        let mut g = UiGraph::new("p");
        let mut d = ScreenDeduper::xml_only(DEFAULT_TAU_XML);
        let a = dialog("Clear the cache?", &[]);
        d.observe_into(&mut g, a, None, None, None).unwrap();
        let mut resumed =
            ScreenDeduper::from_graph(&g, DedupConfig::default(), Box::new(AlwaysSame), None);
        assert!(observe(&mut resumed, &dialog("Sign out?", &[])).is_new());
        assert!(!observe(&mut resumed, &dialog("Clear the cache?", &[])).is_new());
    }

    /// A full screen: an app bar with an up button and `title`, a clickable row
    /// labelled `row`, a text `body` under the bar, an edit field showing `typed`, and a
    /// list of `items` (as a RecyclerView's cards).
    fn page(title: &str, row: &str, body: &str, typed: &str, items: &[&str]) -> Screen {
        let mut cards = String::new();
        for (k, t) in items.iter().enumerate() {
            let top = 1000 + 200 * k;
            let _ = write!(
                cards,
                r#"<node class="android.view.ViewGroup" resource-id="p:id/card" clickable="true" package="p" bounds="[0,{top}][1080,{}]"><node class="android.widget.TextView" resource-id="p:id/item_title" text="{t}" package="p" bounds="[40,{}][1040,{}]"/></node>"#,
                top + 200,
                top + 20,
                top + 90
            );
        }
        let xml = format!(
            r#"<hierarchy><node class="android.widget.FrameLayout" package="p" bounds="[0,0][1080,1920]"><node class="android.view.ViewGroup" resource-id="p:id/toolbar" package="p" bounds="[0,63][1080,210]"><node class="android.widget.ImageButton" content-desc="Navigate up" clickable="true" package="p" bounds="[0,63][147,210]"/><node class="android.widget.TextView" text="{title}" package="p" bounds="[187,93][900,180]"/></node><node class="android.widget.LinearLayout" resource-id="p:id/row" clickable="true" package="p" bounds="[0,210][1080,400]"><node class="android.widget.TextView" resource-id="android:id/title" text="{row}" package="p" bounds="[120,230][860,300]"/></node><node class="android.widget.EditText" resource-id="p:id/query" text="{typed}" clickable="true" package="p" bounds="[40,420][1040,520]"/><node class="android.widget.TextView" resource-id="p:id/body" text="{body}" package="p" bounds="[40,560][1040,640]"/><node class="androidx.recyclerview.widget.RecyclerView" resource-id="p:id/list" package="p" bounds="[0,1000][1080,1800]">{cards}</node></node></hierarchy>"#
        );
        Screen::parse(&xml, "page").unwrap()
    }

    #[test]
    fn a_full_screen_is_titled_by_its_app_bar_not_by_its_content() {
        let a = page("Notifications", "Sounds", "3 new", "", &["one", "two"]);
        assert_eq!(a.title().as_deref(), Some("Notifications"));
        // Rows, typed text, body text further down and list items are not the title.
        let b = page("Notifications", "Vibrate", "12 new", "cats", &["three"]);
        assert_eq!(a.title_key(), b.title_key());
        assert_ne!(
            a.title_key(),
            page("Storage", "Sounds", "3 new", "", &["one", "two"]).title_key()
        );
        // Digit runs do not count ("Inbox (3)" and "Inbox (12)" are one page).
        assert_eq!(
            page("Inbox (3)", "", "", "", &[]).title_key(),
            page("Inbox (12)", "", "", "", &[]).title_key()
        );
        // Without an app bar title, a text high on the screen names the page; one lower
        // down (a caption, a body) does not, nor does a list item.
        let no_bar = page("", "Sounds", "Welcome", "", &["one"]);
        assert_eq!(
            no_bar.title(),
            None,
            "the body sits below the upper quarter"
        );
        assert_eq!(dialog("Clear the cache?", &[]).title(), None);
        assert_eq!(Screen::default().title(), None);
    }

    #[test]
    fn pages_of_one_layout_with_other_titles_stay_apart_unless_the_rule_is_off() {
        let (a, b) = (
            page("Notifications", "Sounds", "", "", &[]),
            page("Storage", "Sounds", "", "", &[]),
        );
        assert_eq!(a.control_paths(), b.control_paths(), "one structure");
        let mut d = ScreenDeduper::xml_only(DEFAULT_TAU_XML);
        assert_eq!(observe(&mut d, &a), DedupOutcome::New(ScreenId(0)));
        assert_eq!(observe(&mut d, &b), DedupOutcome::New(ScreenId(1)));
        // An item page of one template: other content, one title, one screen.
        assert_eq!(
            observe(
                &mut d,
                &page("Notifications", "Sounds", "Other body", "x", &["a"])
            ),
            DedupOutcome::Existing(ScreenId(0))
        );
        // A capture whose title is not shown (a collapsed header) is not told apart by it.
        assert_eq!(
            observe(&mut d, &page("", "Sounds", "", "", &[])),
            DedupOutcome::Existing(ScreenId(0))
        );
        let mut off = ScreenDeduper::new(
            DedupConfig {
                title_text: false,
                ..DedupConfig::default()
            },
            Box::new(AlwaysSame),
        );
        assert_eq!(observe(&mut off, &a), DedupOutcome::New(ScreenId(0)));
        assert_eq!(observe(&mut off, &b), DedupOutcome::Existing(ScreenId(0)));
        // A resumed deduper reads the titles from its graph.
        let mut g = UiGraph::new("p");
        let mut first = ScreenDeduper::xml_only(DEFAULT_TAU_XML);
        first
            .observe_into(&mut g, a.clone(), None, None, None)
            .unwrap();
        let mut resumed =
            ScreenDeduper::from_graph(&g, DedupConfig::default(), Box::new(AlwaysSame), None);
        assert!(observe(&mut resumed, &b).is_new());
        assert!(!observe(&mut resumed, &a).is_new());
    }
}
