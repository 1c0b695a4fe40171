//! XML bytes -> (package, P(s)) without building a [`Screen`]: one forward scan that
//! finds the next `<` with `memchr` and the end of each attribute value with SSE2
//! comparisons of sixteen bytes (on x86-64), takes uiautomator's ten flags as one run,
//! reads only the `class`, `resource-id`, `package` and `bounds` attributes and hashes
//! each control path as its tag opens.
//!
//! The scanner accepts only a plain, conservative subset of XML (the shape every
//! uiautomator and Appium dump has); on anything else (comments, CDATA, a DTD, processing
//! instructions other than the XML declaration, entities in the three key attributes,
//! unusual names or spacing, non-UTF-8 key values, anything near a limit) it hands the
//! text to [`Screen::parse`], so answers and error messages are always those of the full
//! parser.

use memchr::{memchr, memchr2, memchr3, memmem};
use std::hash::Hasher as _;

use twox_hash::XxHash3_64;

use crate::error::Result;
use crate::path::{ControlPathId, ControlPathSet};
use crate::screen::{Bounds, ParseLimits, Screen};

/// The package (as [`Screen::package`]) and control-path set P(s) of a dump, the same as
/// `Screen::parse(text, origin)` followed by `package()` and `control_paths()`, several
/// times faster. For many files, keep one [`PathScanner`] per thread instead.
///
/// # Complexity
/// O(input length + total path length).
pub fn package_and_paths(text: &str, origin: &str) -> Result<(String, ControlPathSet)> {
    PathScanner::new().scan(text.as_bytes(), origin)
}

/// The reusable state of the fast scan: its buffers survive from one dump to the next, so
/// scanning many files allocates only the results.
///
/// ```
/// let mut scanner = sage_graph::PathScanner::new();
/// let xml = br#"<hierarchy><node class="A" package="p"><node class="B"/></node></hierarchy>"#;
/// let (package, paths) = scanner.scan(xml, "<memory>").unwrap();
/// assert_eq!((package.as_str(), paths.len()), ("p", 2));
/// ```
#[derive(Debug, Default)]
pub struct PathScanner {
    /// Open elements: (tag name start, tag name end, canonical length for the children).
    stack: Vec<(u32, u32, u32)>,
    /// The canonical path of the current node.
    canonical: Vec<u8>,
    ids: Vec<ControlPathId>,
    /// Attribute names outside [`KNOWN`] on the current element, for the duplicate check.
    other_names: Vec<(u32, u32)>,
    hashes: PathHashes,
    flag_runs: FlagRuns,
}

/// Paths longer than this many bytes are hashed from their parent's streaming XXH3 state
/// (the same id as hashing the whole path), so that the cost of a deep node is that of
/// its own segment, not of its whole path again.
const STREAM_FROM: usize = 4096;

/// Streaming XXH3 states of the paths of the open elements, by stack level, kept only for
/// long paths; `None` where none is kept.
#[derive(Default)]
struct PathHashes {
    states: Vec<Option<XxHash3_64>>,
}

impl std::fmt::Debug for PathHashes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PathHashes")
            .field("levels", &self.states.len())
            .finish()
    }
}

impl PathHashes {
    /// The element at `level` has no kept state.
    #[inline]
    fn forget(&mut self, level: usize) {
        if let Some(s) = self.states.get_mut(level) {
            *s = None;
        }
    }

    /// XXH3-64 of `canonical` (a path of the element at `level` whose parent's path is
    /// `canonical[..parent_len]`), continued from the parent's state (built on first use
    /// and kept for its other children); the state is kept for this element's children
    /// when `keep`.
    fn hash_long(&mut self, level: usize, canonical: &[u8], parent_len: usize, keep: bool) -> u64 {
        let Some(up) = level.checked_sub(1) else {
            return XxHash3_64::oneshot(canonical);
        };
        if self.states.len() <= level {
            self.states.resize_with(level + 1, || None);
        }
        let mut h = if let Some(parent) = &self.states[up] {
            parent.clone()
        } else {
            let mut parent = XxHash3_64::new();
            parent.write(&canonical[..parent_len]);
            let h = parent.clone();
            self.states[up] = Some(parent);
            h
        };
        h.write(&canonical[parent_len..]);
        let id = h.finish();
        self.states[level] = keep.then_some(h);
        id
    }
}

impl PathScanner {
    /// A scanner with empty buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// The package and P(s) of one dump given as bytes (not necessarily UTF-8: like
    /// [`Screen::parse_file`], bytes that are not UTF-8 read as U+FFFD). `origin` names
    /// the input in errors.
    ///
    /// # Complexity
    /// O(input length + total path length).
    pub fn scan(&mut self, bytes: &[u8], origin: &str) -> Result<(String, ControlPathSet)> {
        if let Some(r) = self.fast(bytes, &ParseLimits::default()) {
            return Ok(r);
        }
        let text = String::from_utf8_lossy(bytes);
        let s = Screen::parse(&text, origin)?;
        Ok((s.package().to_string(), s.control_paths()))
    }

    /// The fast path; `None` means "let the full parser decide".
    fn fast(&mut self, text: &[u8], limits: &ParseLimits) -> Option<(String, ControlPathSet)> {
        if text.len() > limits.max_bytes || text.len() >= u32::MAX as usize {
            return None;
        }
        let start = memchr(b'<', text)?;
        // The full parser skips everything before the first `<` (a BOM, whitespace), but
        // reports a failed dump ("ERROR: could not get idle state") found there.
        if memmem::find(&text[..start], b"ERROR").is_some() {
            return None;
        }
        let end = memmem::rfind(text, b"</hierarchy>")? + b"</hierarchy>".len();
        if end <= start {
            return None;
        }
        let b = &text[start..end];
        let (bad, has_tab_or_newline) = scan_chars(b);
        if bad {
            return None;
        }
        self.stack.clear();
        self.canonical.clear();
        self.ids.clear();
        self.hashes.states.clear();
        let mut packages: Vec<(&[u8], usize)> = Vec::new();
        let mut i = 0usize;
        let mut seen_root = false;
        if b.starts_with(b"<?") {
            i = xml_declaration_len(b)?;
        }
        while i < b.len() {
            let Some(off) = memchr(b'<', &b[i..]) else {
                break;
            };
            let lt = i + off;
            if lt > i {
                let txt = &b[i..lt];
                if self.stack.is_empty() {
                    // Outside the root element only whitespace may appear.
                    if !txt.iter().all(u8::is_ascii_whitespace) {
                        return None;
                    }
                } else if !text_ok(txt) {
                    return None;
                }
            }
            if seen_root && self.stack.is_empty() {
                return None; // a second root element, or markup after the root
            }
            match b.get(lt + 1) {
                Some(b'/') => {
                    let ne = tag_name_end(b, lt + 2)?;
                    let mut j = ne;
                    while j < b.len() && b[j].is_ascii_whitespace() {
                        j += 1;
                    }
                    if b.get(j) != Some(&b'>') {
                        return None;
                    }
                    let (os, oe, _) = self.stack.pop()?;
                    if b[os as usize..oe as usize] != b[lt + 2..ne] {
                        return None;
                    }
                    i = j + 1;
                    continue;
                }
                Some(b'!' | b'?') | None => return None,
                Some(_) => {}
            }
            // A start tag: name, then attributes up to `>` or `/>`.
            let ns = lt + 1;
            let ne = tag_name_end(b, ns)?;
            let (mut class_v, mut rid_v, mut package_v, mut bounds_v) = (None, None, None, None);
            let (mut amp_class, mut amp_rid, mut amp_package) = (false, false, false);
            let mut guess = 0usize;
            let mut seen: u64 = 0;
            let mut count = 0usize;
            self.other_names.clear();
            let mut j = ne;
            let self_closing;
            loop {
                // uiautomator's ten flags, in its order: each ` name="false"` or
                // ` name="true"` as one masked comparison, with the bookkeeping once for
                // the whole run.
                if guess == FIRST_FLAG {
                    let (n, end) = self.flag_runs.run_at(b, j);
                    if n > 0 {
                        let bits = ((1u64 << n) - 1) << FIRST_FLAG;
                        count += n;
                        if seen & bits != 0 || count > limits.max_attributes {
                            return None;
                        }
                        seen |= bits;
                        guess = FIRST_FLAG + n;
                        j = end;
                        continue;
                    }
                }
                // Usually one space, the name uiautomator writes next and `="`: a few
                // masked word comparisons, not a scan.
                let (an, ae, k, (ve, has_amp)) = match PATTERNS.get(guess) {
                    Some(p) if p.matches_at(b, j) => {
                        let ae = j + p.len - 2;
                        // A double quote known here, so its comparisons are constants.
                        (j + 1, ae, Some(guess), value_end(b, ae + 2, b'"')?)
                    }
                    _ => {
                        let before = j;
                        // Any XML whitespace is allowed.
                        while j < b.len() && b[j].is_ascii_whitespace() {
                            j += 1;
                        }
                        match b.get(j) {
                            Some(b'>') => {
                                self_closing = false;
                                j += 1;
                                break;
                            }
                            Some(b'/') if b.get(j + 1) == Some(&b'>') => {
                                self_closing = true;
                                j += 2;
                                break;
                            }
                            Some(_) if j > before => {}
                            // Attributes must be separated by whitespace.
                            _ => return None,
                        }
                        let an = j;
                        let ae = name_end(b, an)?;
                        if b.get(ae) != Some(&b'=') {
                            return None;
                        }
                        let q = *b.get(ae + 1)?;
                        if q != b'"' && q != b'\'' {
                            return None;
                        }
                        let k = KNOWN.iter().position(|k| *k == &b[an..ae]);
                        (an, ae, k, value_end(b, ae + 2, q)?)
                    }
                };
                let vs = ae + 2;
                count += 1;
                if count > limits.max_attributes {
                    return None;
                }
                let name = &b[an..ae];
                if let Some(k) = k {
                    if seen & (1 << k) != 0 {
                        return None; // duplicate attribute: the full parser rejects it
                    }
                    seen |= 1 << k;
                    guess = k + 1;
                    let v = &b[vs..ve];
                    match k {
                        CLASS => (class_v, amp_class) = (Some(v), has_amp),
                        RESOURCE_ID => (rid_v, amp_rid) = (Some(v), has_amp),
                        PACKAGE => (package_v, amp_package) = (Some(v), has_amp),
                        BOUNDS => bounds_v = Some((vs, ve)),
                        _ => {}
                    }
                } else {
                    if self
                        .other_names
                        .iter()
                        .any(|&(s, e)| b[s as usize..e as usize] == *name)
                    {
                        return None;
                    }
                    self.other_names.push((an as u32, ae as u32));
                }
                j = ve + 1;
            }
            i = j;
            let tag = &b[ns..ne];
            if !seen_root {
                if tag != b"hierarchy" || self_closing {
                    return None;
                }
                seen_root = true;
                self.stack.push((ns as u32, ne as u32, 0));
                continue;
            }
            // Values with entities need decoding, and XML turns tabs and line breaks in
            // values into spaces: leave those documents to the full parser.
            if amp_class || amp_rid || amp_package {
                return None;
            }
            let unnormalised = |v: Option<&[u8]>| {
                v.is_some_and(|v| v.iter().any(|c| matches!(c, b'\t' | b'\n' | b'\r')))
            };
            if has_tab_or_newline
                && (unnormalised(class_v) || unnormalised(rid_v) || unnormalised(package_v))
            {
                return None;
            }
            if let Some((vs, ve)) = bounds_v {
                if !plain_bounds_at(b, vs, ve) {
                    Bounds::parse(std::str::from_utf8(&b[vs..ve]).ok()?)?;
                }
            }
            let class = match class_v {
                Some(c) if !c.is_empty() => c,
                // Appium page source: the tag is the class name.
                _ if tag != b"node" => tag,
                _ => b"",
            };
            let rid = rid_v.unwrap_or(b"");
            // The id is defined on UTF-8 text; anything else goes to the full parser.
            if !class.is_ascii() && std::str::from_utf8(class).is_err()
                || !rid.is_ascii() && std::str::from_utf8(rid).is_err()
            {
                return None;
            }
            let parent_len = self.stack.last().map_or(0, |s| s.2) as usize;
            self.canonical.truncate(parent_len);
            if !self.canonical.is_empty() {
                self.canonical.push(b'/');
            }
            self.canonical.extend_from_slice(class);
            self.canonical.push(b'#');
            self.canonical.extend_from_slice(rid);
            // This node's level in the stack (its parent's is one less).
            let level = self.stack.len();
            let id = if self.canonical.len() <= STREAM_FROM {
                self.hashes.forget(level);
                XxHash3_64::oneshot(&self.canonical)
            } else {
                self.hashes
                    .hash_long(level, &self.canonical, parent_len, !self_closing)
            };
            self.ids.push(ControlPathId(id));
            if self.ids.len() > limits.max_nodes as usize {
                return None;
            }
            if let Some(p) = package_v.filter(|p| !p.is_empty()) {
                if let Some(c) = packages.iter_mut().rev().find(|(q, _)| *q == p) {
                    c.1 += 1;
                } else {
                    // Compared as bytes here, as text by the full parser.
                    std::str::from_utf8(p).ok()?;
                    packages.push((p, 1));
                }
            }
            // Near the depth limit, let the full parser decide (and explain).
            if self.stack.len() + 2 > limits.max_depth as usize {
                return None;
            }
            if !self_closing {
                self.stack
                    .push((ns as u32, ne as u32, self.canonical.len() as u32));
            }
        }
        if !seen_root || !self.stack.is_empty() {
            return None;
        }
        // The most frequent package, ties to the first seen (as `Screen::package`).
        let mut best: Option<(&[u8], usize)> = None;
        for (p, c) in packages {
            if best.is_none_or(|(_, bc)| c > bc) {
                best = Some((p, c));
            }
        }
        let package = match best {
            Some((p, _)) => std::str::from_utf8(p).ok()?.to_string(),
            None => String::new(),
        };
        Some((package, ControlPathSet::from_ids(self.ids.clone())))
    }
}

/// Attribute names a dump usually has, in uiautomator's order, for an allocation-free
/// duplicate check (a bit each) and a cheap lookup (the next name is tried first).
const KNOWN: [&[u8]; 32] = [
    b"index",
    b"text",
    b"resource-id",
    b"class",
    b"package",
    b"content-desc",
    b"checkable",
    b"checked",
    b"clickable",
    b"enabled",
    b"focusable",
    b"focused",
    b"scrollable",
    b"long-clickable",
    b"password",
    b"selected",
    b"bounds",
    b"visible-to-user",
    b"drawing-order",
    b"hint",
    b"NAF",
    b"displayed",
    b"rotation",
    b"window-id",
    b"text-entry-key",
    b"showing-hint",
    b"screen-reader-focusable",
    b"live-region",
    b"heading",
    b"dismissable",
    b"context-clickable",
    b"content-invalid",
];
/// Positions in [`KNOWN`] of the attributes the scan reads.
const RESOURCE_ID: usize = 2;
const CLASS: usize = 3;
const PACKAGE: usize = 4;
const BOUNDS: usize = 16;

/// ` name="` (one space first) of a [`KNOWN`] attribute, or ` name="value"` of a flag,
/// as little-endian words and byte masks, so that recognising the expected next
/// attribute is a few word comparisons.
#[derive(Clone, Copy)]
struct NamePattern {
    words: [u64; 4],
    masks: [u64; 4],
    /// Length of the pattern in bytes.
    len: usize,
}

impl NamePattern {
    /// ` name="`.
    const fn new(name: &[u8]) -> Self {
        EMPTY_PATTERN
            .push(b' ')
            .push_all(name)
            .push(b'=')
            .push(b'"')
    }

    /// ` name="value"` (one space first, double quotes).
    const fn with_value(name: &[u8], value: &[u8]) -> Self {
        NamePattern::new(name).push_all(value).push(b'"')
    }

    /// The pattern with `c` after its last byte.
    const fn push(mut self, c: u8) -> Self {
        let i = self.len;
        assert!(i < 32, "a pattern is at most four words");
        self.words[i / 8] |= (c as u64) << (8 * (i % 8));
        self.masks[i / 8] |= 0xff << (8 * (i % 8));
        self.len += 1;
        self
    }

    /// The pattern with `bytes` after its last byte.
    const fn push_all(mut self, bytes: &[u8]) -> Self {
        let mut k = 0;
        while k < bytes.len() {
            self = self.push(bytes[k]);
            k += 1;
        }
        self
    }

    /// The `i`-th byte of the pattern.
    fn byte(&self, i: usize) -> u8 {
        (self.words[i / 8] >> (8 * (i % 8))) as u8
    }

    /// Whether `b[at..]` starts with the pattern.
    // Once per attribute; not inlined, the call cost more than the comparison (measured
    // with callgrind on 1,000 dumps).
    #[allow(clippy::inline_always)]
    #[inline(always)]
    fn matches_at(&self, b: &[u8], at: usize) -> bool {
        if let Some(c) = b.get(at..at + 32) {
            // Always four words, branch-free: the masks of unused words are zero.
            let mut diff = 0;
            for (w, part) in c.chunks_exact(8).enumerate() {
                let x = u64::from_le_bytes(part.try_into().unwrap_or([0; 8]));
                diff |= (x ^ self.words[w]) & self.masks[w];
            }
            diff == 0
        } else {
            at + self.len <= b.len() && (0..self.len).all(|i| b[at + i] == self.byte(i))
        }
    }
}

/// [`NamePattern`] of every [`KNOWN`] name (a static: a `const` array may be rebuilt on
/// the stack where it is used).
/// The pattern of no bytes, which the others grow from.
const EMPTY_PATTERN: NamePattern = NamePattern {
    words: [0; 4],
    masks: [0; 4],
    len: 0,
};

static PATTERNS: [NamePattern; 32] = {
    let mut out = [EMPTY_PATTERN; 32];
    let mut i = 0;
    while i < 32 {
        out[i] = NamePattern::new(KNOWN[i]);
        i += 1;
    }
    out
};

/// Position in [`KNOWN`] of the first of the ten flags uiautomator writes in a row
/// (`checkable` .. `selected`).
const FIRST_FLAG: usize = 6;
const FLAGS: usize = 10;

/// ` name="false"` and ` name="true"` of each of the ten flags.
static FLAG_VALUES: [[NamePattern; 2]; FLAGS] = {
    let mut out = [[EMPTY_PATTERN; 2]; FLAGS];
    let mut i = 0;
    while i < FLAGS {
        out[i] = [
            NamePattern::with_value(KNOWN[FIRST_FLAG + i], b"false"),
            NamePattern::with_value(KNOWN[FIRST_FLAG + i], b"true"),
        ];
        // `flag_run` compares three words.
        assert!(out[i][0].len <= 24 && out[i][1].len <= 24);
        i += 1;
    }
    out
};

/// How many of the ten flags follow at `j` in uiautomator's order, each written
/// ` name="false"` or ` name="true"`, and the position after the last of them.
#[inline]
fn flag_run(b: &[u8], mut j: usize) -> (usize, usize) {
    let mut n = 0;
    while n < FLAGS {
        let [f, t] = &FLAG_VALUES[n];
        let len = if let Some(c) = b.get(j..j + 24) {
            // Every flag pattern fits in three words: load them once for both values.
            let w = [word_at(c, 0), word_at(c, 8), word_at(c, 16)];
            let differs = |p: &NamePattern| {
                (0..3).fold(0, |d, k| d | ((w[k] ^ p.words[k]) & p.masks[k])) != 0
            };
            if !differs(f) {
                f.len
            } else if !differs(t) {
                t.len
            } else {
                break;
            }
        } else if f.matches_at(b, j) {
            f.len
        } else if t.matches_at(b, j) {
            t.len
        } else {
            break;
        };
        j += len;
        n += 1;
    }
    (n, j)
}

/// The two complete runs of the ten flags met last (most recent first), as bytes: most
/// nodes repeat one of them exactly, and one comparison of the bytes then stands for
/// the ten.
#[derive(Debug, Default)]
struct FlagRuns {
    recent: [Vec<u8>; 2],
}

impl FlagRuns {
    /// [`flag_run`] at `j`, answered by a remembered run when the text repeats one.
    fn run_at(&mut self, b: &[u8], j: usize) -> (usize, usize) {
        let rest = &b[j..];
        for slot in 0..2 {
            let run = &self.recent[slot];
            if !run.is_empty() && rest.starts_with(run) {
                let end = j + run.len();
                self.recent.swap(0, slot);
                return (FLAGS, end);
            }
        }
        let (n, end) = flag_run(b, j);
        if n == FLAGS {
            self.recent.swap(0, 1);
            self.recent[0].clear();
            self.recent[0].extend_from_slice(&b[j..end]);
        }
        (n, end)
    }
}

/// The eight bytes at `at` as a little-endian word (`at + 8 <= b.len()`).
#[inline]
fn word_at(b: &[u8], at: usize) -> u64 {
    let mut w = [0u8; 8];
    w.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(w)
}

/// [`name_end`] for a tag name, with uiautomator's `node` (followed by a space, `>` or
/// `/`) recognised at once.
#[inline]
fn tag_name_end(b: &[u8], s: usize) -> Option<usize> {
    if let Some(t) = b.get(s..s + 5) {
        if t[..4] == *b"node" && matches!(t[4], b' ' | b'>' | b'/') {
            return Some(s + 4);
        }
    }
    name_end(b, s)
}

/// The end of the plain name starting at `s` (`[A-Za-z_][A-Za-z0-9._-]*`); `None` when
/// there is none. Names with `:` (namespaces) or non-ASCII letters are not plain.
fn name_end(b: &[u8], s: usize) -> Option<usize> {
    let first = *b.get(s)?;
    if !(first.is_ascii_alphabetic() || first == b'_') {
        return None;
    }
    let mut j = s + 1;
    while j < b.len() && (b[j].is_ascii_alphanumeric() || matches!(b[j], b'.' | b'_' | b'-')) {
        j += 1;
    }
    match b.get(j) {
        Some(b':') | None => None,
        Some(c) if !c.is_ascii() => None,
        Some(_) => Some(j),
    }
}

/// The position of the quote `q` closing the value starting at `vs`, and whether the
/// value has entity references; `None` when the value has `<`, a bad entity or no end.
// Once per attribute: see `NamePattern::matches_at`.
#[allow(clippy::inline_always)]
#[inline(always)]
fn value_end(b: &[u8], vs: usize, q: u8) -> Option<(usize, bool)> {
    // Most values end within 32 bytes and have no entity: two vector comparisons,
    // inlined; the rest is not.
    if let Some(chunk) = b.get(vs..vs + 32) {
        let hits = Hits16::new(q);
        let m = hits.mask(chunk[..16].try_into().unwrap_or(&[0; 16]))
            | hits.mask(chunk[16..].try_into().unwrap_or(&[0; 16])) << 16;
        if m == 0 {
            return value_end_rest(b, vs + 32, q);
        }
        let at = vs + m.trailing_zeros() as usize;
        if b[at] == q {
            return Some((at, false));
        }
        return value_end_rest(b, at, q);
    }
    value_end_rest(b, vs, q)
}

/// Where `q`, `<` or `&` are in sixteen bytes: a bit each (SSE2 comparisons on x86-64,
/// the same answer byte by byte elsewhere).
struct Hits16 {
    #[cfg(not(target_arch = "x86_64"))]
    q: u8,
    #[cfg(target_arch = "x86_64")]
    splats: [safe_arch::m128i; 3],
}

impl Hits16 {
    #[inline]
    fn new(q: u8) -> Self {
        Hits16 {
            #[cfg(not(target_arch = "x86_64"))]
            q,
            // Splats of constants (the quote is one of two), which the compiler keeps
            // as constants instead of building them at run time.
            #[cfg(target_arch = "x86_64")]
            splats: {
                let splat = |c: u8| safe_arch::set_splat_i8_m128i(c as i8);
                let quote = if q == b'"' { splat(b'"') } else { splat(q) };
                [quote, splat(b'<'), splat(b'&')]
            },
        }
    }

    #[inline]
    #[cfg(target_arch = "x86_64")]
    fn mask(&self, chunk: &[u8; 16]) -> u32 {
        use safe_arch::{
            bitor_m128i, cmp_eq_mask_i8_m128i, load_unaligned_m128i, move_mask_i8_m128i,
        };
        let v = load_unaligned_m128i(chunk);
        let [a, b, c] = self.splats.map(|s| cmp_eq_mask_i8_m128i(v, s));
        move_mask_i8_m128i(bitor_m128i(bitor_m128i(a, b), c)) as u32
    }

    #[inline]
    #[cfg(not(target_arch = "x86_64"))]
    fn mask(&self, chunk: &[u8; 16]) -> u32 {
        chunk.iter().enumerate().fold(0, |m, (i, &c)| {
            m | u32::from((c == self.q) | (c == b'<') | (c == b'&')) << i
        })
    }
}

/// [`value_end`] from `k`, where no quote `q`, `<` or `&` of the value came before.
#[inline(never)]
fn value_end_rest(b: &[u8], mut k: usize, q: u8) -> Option<(usize, bool)> {
    let mut amp = false;
    // Sixteen bytes a step: the first `q`, `<` or `&` from the trailing zeros of the
    // mask of where they are.
    let hits = Hits16::new(q);
    while let Some(chunk) = b.get(k..k + 16) {
        let m = hits.mask(chunk.try_into().unwrap_or(&[0; 16]));
        if m != 0 {
            let at = k + m.trailing_zeros() as usize;
            if b[at] == q {
                return Some((at, amp));
            }
            if b[at] == b'<' {
                return None;
            }
            amp = true;
            k = at + entity_len(&b[at..])?;
            continue;
        }
        k += 16;
    }
    loop {
        let at = k + memchr3(q, b'<', b'&', b.get(k..)?)?;
        match b[at] {
            b'<' => return None,
            b'&' => {
                amp = true;
                k = at + entity_len(&b[at..])?;
            }
            _ => return Some((at, amp)),
        }
    }
}

/// The length of the entity reference at the start of `v` (which starts with `&`), when
/// it is one the full parser accepts: the five named ones or a character reference to an
/// XML character.
fn entity_len(v: &[u8]) -> Option<usize> {
    let semi = memchr(b';', &v[1..v.len().min(16)])? + 1;
    let ent = &v[1..semi];
    let ok = match ent {
        b"amp" | b"lt" | b"gt" | b"quot" | b"apos" => true,
        [b'#', b'x', hex @ ..] => {
            !hex.is_empty() && hex.iter().all(u8::is_ascii_hexdigit) && {
                u32::from_str_radix(std::str::from_utf8(hex).ok()?, 16)
                    .ok()
                    .is_some_and(is_xml_char)
            }
        }
        [b'#', dec @ ..] => {
            !dec.is_empty() && dec.iter().all(u8::is_ascii_digit) && {
                std::str::from_utf8(dec)
                    .ok()?
                    .parse::<u32>()
                    .ok()
                    .is_some_and(is_xml_char)
            }
        }
        _ => false,
    };
    ok.then_some(semi + 1)
}

/// XML 1.0 `Char`: tab, newline, carriage return and U+0020.. minus surrogates, U+FFFE
/// and U+FFFF.
fn is_xml_char(c: u32) -> bool {
    matches!(c, 0x9 | 0xA | 0xD | 0x20..=0xD7FF | 0xE000..=0xFFFD | 0x10000..=0x10_FFFF)
}

/// Whether character data between tags is plain: entities the full parser accepts and no
/// `]]>`.
fn text_ok(t: &[u8]) -> bool {
    let mut k = 0;
    while let Some(off) = memchr2(b'&', b']', &t[k..]) {
        let at = k + off;
        if t[at] == b']' {
            if t[at..].starts_with(b"]]>") {
                return false;
            }
            k = at + 1;
        } else {
            match entity_len(&t[at..]) {
                Some(n) => k = at + n,
                None => return false,
            }
        }
    }
    true
}

/// Whether `b` holds a character XML forbids even in text (a control character other than
/// tab, newline and carriage return, or U+FFFE / U+FFFF; bytes that are not UTF-8 become
/// U+FFFD in the full parser, which XML allows), and whether it holds a tab, newline or
/// carriage return at all (when not, no value needs the normalisation check).
fn scan_chars(b: &[u8]) -> (bool, bool) {
    let mut any_ws = false;
    // Blocks of 64 bytes tested for any control character or 0xEF, the first byte of
    // U+FFFE / U+FFFF; the rare blocks with one (line breaks of pretty-printed dumps,
    // some CJK punctuation) are looked at bytewise.
    let blocks = b.chunks_exact(64);
    let rest = blocks.remainder();
    for (k, block) in blocks.chain(std::iter::once(rest)).enumerate() {
        if !may_hold_control_or_ef(block) {
            continue;
        }
        for (off, &c) in block.iter().enumerate() {
            if c < 0x20 {
                if !matches!(c, b'\t' | b'\n' | b'\r') {
                    return (true, true);
                }
                any_ws = true;
            } else if c == 0xEF {
                // EF BF BE / EF BF BF, looked up in the whole text (it may cross blocks).
                let at = k * 64 + off;
                if b.get(at + 1) == Some(&0xBF) && matches!(b.get(at + 2), Some(0xBE | 0xBF)) {
                    return (true, any_ws);
                }
            }
        }
    }
    (false, any_ws)
}

/// Whether `block` (at most 64 bytes) has a byte below 0x20 or 0xEF: SSE2 comparisons
/// of four sixteen-byte parts on x86-64 when it is a whole 64 bytes, byte by byte
/// otherwise.
#[inline]
fn may_hold_control_or_ef(block: &[u8]) -> bool {
    #[cfg(target_arch = "x86_64")]
    if block.len() == 64 {
        use safe_arch::{
            bitand_m128i, bitor_m128i, cmp_eq_mask_i8_m128i, cmp_gt_mask_i8_m128i,
            cmp_lt_mask_i8_m128i, load_unaligned_m128i, move_mask_i8_m128i, set_splat_i8_m128i,
        };
        // Signed bytes: 0x00..0x1F are those at least 0 and below 0x20.
        let (neg, space, ef) = (
            set_splat_i8_m128i(-1),
            set_splat_i8_m128i(0x20),
            set_splat_i8_m128i(0xEF_u8 as i8),
        );
        let hits = block
            .chunks_exact(16)
            .fold(set_splat_i8_m128i(0), |acc, part| {
                let v = load_unaligned_m128i(part.try_into().unwrap_or(&[0; 16]));
                let control =
                    bitand_m128i(cmp_gt_mask_i8_m128i(v, neg), cmp_lt_mask_i8_m128i(v, space));
                bitor_m128i(acc, bitor_m128i(control, cmp_eq_mask_i8_m128i(v, ef)))
            });
        return move_mask_i8_m128i(hits) != 0;
    }
    block.iter().any(|&c| c < 0x20 || c == 0xEF)
}

/// [`plain_bounds`] of `b[vs..ve]`, with a bit per digit from SSE2 comparisons when the
/// value is at most 32 bytes and 32 bytes of `b` follow `vs`: then only the few
/// non-digits are looked at one by one.
#[inline]
fn plain_bounds_at(b: &[u8], vs: usize, ve: usize) -> bool {
    #[cfg(target_arch = "x86_64")]
    if let Some(chunk) = b.get(vs..vs + 32).filter(|_| ve - vs <= 32) {
        use safe_arch::{
            bitand_m128i, cmp_gt_mask_i8_m128i, cmp_lt_mask_i8_m128i, load_unaligned_m128i,
            move_mask_i8_m128i, set_splat_i8_m128i,
        };
        let (below, above) = (
            set_splat_i8_m128i(b'0' as i8 - 1),
            set_splat_i8_m128i(b'9' as i8 + 1),
        );
        let digits = |half: &[u8]| {
            let v = load_unaligned_m128i(half.try_into().unwrap_or(&[0; 16]));
            let d = bitand_m128i(
                cmp_gt_mask_i8_m128i(v, below),
                cmp_lt_mask_i8_m128i(v, above),
            );
            move_mask_i8_m128i(d) as u32
        };
        let len = ve - vs;
        let in_value = u32::MAX.checked_shr(32 - len as u32).unwrap_or(0);
        let others = !(digits(&chunk[..16]) | digits(&chunk[16..]) << 16) & in_value;
        return bounds_shape(&chunk[..len], others);
    }
    plain_bounds(&b[vs..ve])
}

/// Whether `v` (at most 32 bytes) is `[l,t][r,b]` as [`plain_bounds`] reads it, given
/// `others`, a bit for each byte of `v` that is not an ASCII digit.
fn bounds_shape(v: &[u8], mut others: u32) -> bool {
    // The next non-digit, taken off `others`.
    let mut next = || -> Option<usize> {
        if others == 0 {
            return None;
        }
        let p = others.trailing_zeros() as usize;
        others &= others - 1;
        Some(p)
    };
    if next() != Some(0) || v.first() != Some(&b'[') {
        return false;
    }
    let mut start = 1;
    for (i, sep) in [b',', b']', b',', b']'].into_iter().enumerate() {
        let Some(mut p) = next() else {
            return false;
        };
        if p == start && v[p] == b'-' {
            start += 1;
            let Some(q) = next() else {
                return false;
            };
            p = q;
        }
        if p == start || p - start > 9 || v[p] != sep {
            return false;
        }
        start = p + 1;
        if i == 1 {
            // The first `]` is followed by the second `[`.
            if next() != Some(start) || v[start] != b'[' {
                return false;
            }
            start += 1;
        }
    }
    start == v.len() && next().is_none()
}

/// Whether `v` is `[l,t][r,b]` with plain decimal integers of at most 9 digits (so
/// [`Bounds::parse`] accepts it); other forms are checked by `Bounds::parse` itself.
fn plain_bounds(v: &[u8]) -> bool {
    // Straight-line: `[`, number, `,`, number, `]`, `[`, number, `,`, number, `]`.
    fn num(v: &[u8], mut k: usize) -> Option<usize> {
        if v.get(k) == Some(&b'-') {
            k += 1;
        }
        let s = k;
        while k < v.len() && v[k].is_ascii_digit() {
            k += 1;
        }
        (k > s && k - s <= 9).then_some(k)
    }
    fn lit(v: &[u8], k: usize, c: u8) -> Option<usize> {
        (v.get(k) == Some(&c)).then_some(k + 1)
    }
    let parse = || -> Option<usize> {
        let k = num(v, lit(v, 0, b'[')?)?;
        let k = lit(v, num(v, lit(v, k, b',')?)?, b']')?;
        let k = num(v, lit(v, k, b'[')?)?;
        lit(v, num(v, lit(v, k, b',')?)?, b']')
    };
    parse() == Some(v.len())
}

/// The length of a leading XML declaration of a common form (`<?xml version="1.0"`,
/// optional UTF-8 `encoding` and yes/no `standalone`, either quotes); `None` for anything
/// else, which the full parser judges.
fn xml_declaration_len(b: &[u8]) -> Option<usize> {
    // The one `uiautomator dump` writes, at once.
    const UIAUTOMATOR: &[u8] = b"<?xml version='1.0' encoding='UTF-8' standalone='yes' ?>";
    if b.starts_with(UIAUTOMATOR) {
        return Some(UIAUTOMATOR.len());
    }
    let end = memmem::find(b, b"?>")?;
    let body = std::str::from_utf8(&b[..end])
        .ok()?
        .strip_prefix("<?xml ")?;
    let mut parts = body.split_ascii_whitespace();
    let unquote = |s: &str, key: &str| -> Option<String> {
        let v = s.strip_prefix(key)?.strip_prefix('=')?;
        let q = v.chars().next()?;
        if q != '"' && q != '\'' {
            return None;
        }
        Some(v.strip_prefix(q)?.strip_suffix(q)?.to_string())
    };
    if unquote(parts.next()?, "version")? != "1.0" {
        return None;
    }
    let mut next = parts.next();
    if let Some(p) = next.filter(|p| p.starts_with("encoding")) {
        if !unquote(p, "encoding")?.eq_ignore_ascii_case("utf-8") {
            return None;
        }
        next = parts.next();
    }
    if let Some(p) = next {
        if !matches!(unquote(p, "standalone")?.as_str(), "yes" | "no") {
            return None;
        }
        next = parts.next();
    }
    next.is_none().then_some(end + 2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn full(c: &[u8]) -> std::result::Result<(String, ControlPathSet), String> {
        Screen::parse(&String::from_utf8_lossy(c), "t")
            .map(|s| (s.package().to_string(), s.control_paths()))
            .map_err(|e| e.to_string())
    }

    fn fast(c: &[u8]) -> std::result::Result<(String, ControlPathSet), String> {
        PathScanner::new().scan(c, "t").map_err(|e| e.to_string())
    }

    #[test]
    fn fast_and_full_agree_on_tricky_inputs() {
        let cases: &[&[u8]] = &[
            br#"<hierarchy rotation="1"><node class="A" resource-id="p:id/x" package="p" bounds="[0,0][1,1]"><node class="B" package="q"/></node><node class="C" package="p"/></hierarchy>trailing"#,
            br#"<?xml version='1.0' encoding='UTF-8' standalone='yes' ?><hierarchy><!-- c --><android.widget.Button text="a &amp; b &#128512;" package="p"/></hierarchy>"#,
            br#"<?xml version="1.0" encoding="utf-8"?><hierarchy><node class="A" package="p"/></hierarchy>"#,
            br#"<?xml version="1.1"?><hierarchy><node class="A" package="p"/></hierarchy>"#,
            br#"<?xml version="1.0" encoding="latin1"?><hierarchy><node class="A"/></hierarchy>"#,
            br#"<hierarchy><node class="A&amp;B" package="p"/></hierarchy>"#,
            br#"<hierarchy><node class="A" bounds="[0,0][1"/></hierarchy>"#,
            br#"<hierarchy><node class="A" bounds=" [0, 0][1,+1] "/></hierarchy>"#,
            br#"<hierarchy><node class="A" bounds="[0,0][1,99999999999]"/></hierarchy>"#,
            br#"<hierarchy><node class="A" bounds="[-5,0][1,2]"/></hierarchy>"#,
            br#"<hierarchy><node class="A"></nod></hierarchy>"#,
            br#"<hierarchy><node class="A"></ node></hierarchy>"#,
            br#"<hierarchy><node class="A"></node ></hierarchy>"#,
            br#"<hierarchy><node class="A" class="B"/></hierarchy>"#,
            br#"<hierarchy><node foo="A" foo="B"/></hierarchy>"#,
            br#"<hierarchy><node class="A"resource-id="B"/></hierarchy>"#,
            br#"<hierarchy><node class = "A"/></hierarchy>"#,
            br#"<hierarchy><node a:class="A"/></hierarchy>"#,
            br#"<hierarchy><node text="&bogus;"/></hierarchy>"#,
            br#"<hierarchy><node text="&#1;"/></hierarchy>"#,
            br#"<hierarchy><node text="&#x41;&#65;"/></hierarchy>"#,
            br#"<hierarchy><node text="a<b"/></hierarchy>"#,
            br#"<hierarchy><node text="]]>"/>x]]>y</hierarchy>"#,
            br#"<hierarchy><node class='A' text='"'/></hierarchy>"#,
            "<hierarchy><node class=\"A\" text=\"\u{1}\"/></hierarchy>".as_bytes(),
            "<hierarchy><node class=\"A\" text=\"\u{FFFE}\"/></hierarchy>".as_bytes(),
            "<hierarchy><node class=\"\u{e9}A\" resource-id=\"\u{4e2d}\"/></hierarchy>".as_bytes(),
            b"<hierarchy><node class=\"A\xff\"/></hierarchy>",
            b"<hierarchy><node class=\"A\" text=\"\xff\xfe\"/></hierarchy>",
            b"\xef\xbb\xbf  <hierarchy><node class=\"A\"/></hierarchy>",
            b"ERROR: could not get idle state<hierarchy></hierarchy>",
            br#"<hierarchy><node class="A"/></hierarchy><hierarchy></hierarchy>"#,
            b"<hierarchy><![CDATA[x]]><node/></hierarchy>",
            b"<hierarchy><?pi x?><node/></hierarchy>",
            b"<hierarchy><node></node><node/></hierarchy>",
            b"<hierarchy/>",
            "<hierarchy></hierarchy>".as_bytes(),
            b"<root/>",
            b"",
        ];
        for c in cases {
            assert_eq!(fast(c), full(c), "{}", String::from_utf8_lossy(c));
        }
    }

    /// U+FFFE / U+FFFF (and the allowed U+FFFD next to them), a control character and a
    /// tab at every offset around the scanner's 64-byte blocks: the three bytes of a
    /// noncharacter may be split between two blocks.
    #[test]
    fn noncharacters_are_found_across_block_edges() {
        for ch in [
            '\u{FFFE}', '\u{FFFF}', '\u{FFFD}', '\u{FF0C}', '\u{1}', '\t',
        ] {
            for pad in 0..140 {
                let doc = format!(
                    "<hierarchy><node class=\"A\" text=\"{}{ch}\"/></hierarchy>",
                    "x".repeat(pad)
                );
                let want = full(doc.as_bytes());
                assert_eq!(
                    want.is_ok(),
                    matches!(ch, '\u{FFFD}' | '\u{FF0C}' | '\t'),
                    "{doc}"
                );
                assert_eq!(fast(doc.as_bytes()), want, "{doc}");
            }
        }
    }

    /// On the real dumps the fast path itself answers (it would be no faster if it
    /// declined), and agrees with the full parser.
    #[test]
    fn fast_path_takes_the_real_dumps() {
        let dir =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/dumps");
        if !dir.is_dir() {
            eprintln!("note: {} is absent; skipped", dir.display());
            return;
        }
        let mut stack = vec![dir];
        let (mut total, mut fast_ones, mut declined) = (0, 0, Vec::new());
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap().flatten() {
                let p = e.path();
                if p.is_dir() {
                    stack.push(p);
                    continue;
                }
                if !p.extension().is_some_and(|x| x == "xml" || x == "uix") {
                    continue;
                }
                let bytes = std::fs::read(&p).unwrap();
                total += 1;
                match PathScanner::new().fast(&bytes, &ParseLimits::default()) {
                    Some(r) => {
                        fast_ones += 1;
                        assert_eq!(Ok(r), full(&bytes), "{}", p.display());
                    }
                    None => declined.push(p.display().to_string()),
                }
            }
        }
        eprintln!("fast path: {fast_ones} of {total}; declined: {declined:?}");
        assert!(fast_ones * 10 >= total * 9, "declined: {declined:?}");
    }

    /// Deep documents whose paths run far past [`STREAM_FROM`]: the ids continued from a
    /// parent's streaming state equal those of the full parser, for leaves and for inner
    /// elements, siblings and elements after a deep subtree closed.
    #[test]
    fn long_paths_hash_like_the_full_parser() {
        use std::fmt::Write as _;
        for depth in [1usize, 5, 12, 30, 90] {
            let mut doc = String::from("<hierarchy>");
            for d in 0..depth {
                write!(
                    doc,
                    r#"<node class="android.widget.FrameLayout{d}" resource-id="com.example.app:id/container_{d}" package="p"><node class="L{d}" package="p"/>"#
                )
                .unwrap();
            }
            for d in 0..depth {
                write!(doc, r#"<node class="After{d}" package="p"/></node>"#).unwrap();
            }
            doc.push_str(r#"<node class="Last" package="p"/></hierarchy>"#);
            let got = PathScanner::new().fast(doc.as_bytes(), &ParseLimits::default());
            assert!(got.is_some(), "depth {depth}: the fast path declined");
            assert_eq!(Ok(got.unwrap()), full(doc.as_bytes()), "depth {depth}");
        }
    }

    /// The reference [`value_end`] must equal: a byte-by-byte scan.
    fn value_end_by_bytes(b: &[u8], vs: usize, q: u8) -> Option<(usize, bool)> {
        let mut k = vs;
        let mut amp = false;
        while k < b.len() {
            match b[k] {
                c if c == q => return Some((k, amp)),
                b'<' => return None,
                b'&' => {
                    amp = true;
                    k += entity_len(&b[k..])?;
                }
                _ => k += 1,
            }
        }
        None
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]
        #[test]
        fn value_end_equals_a_byte_scan(
            v in prop::collection::vec(prop_oneof![4 => b'a'..=b'z', 1 => Just(b'"'), 1 => Just(b'\''), 1 => Just(b'<'), 1 => Just(b'&'), 1 => Just(b';'), 1 => any::<u8>()], 0..80),
            vs in 0usize..40,
            single in any::<bool>(),
        ) {
            let q = if single { b'\'' } else { b'"' };
            let vs = vs.min(v.len());
            prop_assert_eq!(value_end(&v, vs, q), value_end_by_bytes(&v, vs, q));
        }
    }

    #[test]
    fn name_patterns_match_exactly_space_name_eq_quote() {
        for (k, name) in KNOWN.iter().enumerate() {
            let p = &PATTERNS[k];
            let n = name.len() + 3;
            let mut text = b" ".to_vec();
            text.extend_from_slice(name);
            text.extend_from_slice(b"=\"v\" rest of the tag, long enough for word loads");
            assert!(p.matches_at(&text, 0), "{}", String::from_utf8_lossy(name));
            assert!(p.matches_at(&text[..n], 0));
            assert!(!p.matches_at(&text[..n - 1], 0));
            for i in 0..n {
                let mut bad = text.clone();
                bad[i] ^= 0x20;
                assert!(
                    !p.matches_at(&bad, 0),
                    "{} at {i}",
                    String::from_utf8_lossy(name)
                );
                assert!(!p.matches_at(&bad[..n], 0));
            }
        }
    }

    /// The ten flags as uiautomator writes them, and every way a run of them can stop
    /// being that: a duplicate (inside the run or after it), another order, single
    /// quotes, other values, spacing, a flag missing, and a run ending where the word
    /// loads would pass the end of the text.
    #[test]
    fn flag_runs_agree_with_the_full_parser() {
        let flags = [
            "checkable",
            "checked",
            "clickable",
            "enabled",
            "focusable",
            "focused",
            "scrollable",
            "long-clickable",
            "password",
            "selected",
        ];
        let attrs = |vals: &[&str]| -> Vec<String> {
            flags
                .iter()
                .zip(vals)
                .map(|(f, v)| format!(" {f}={v}"))
                .collect()
        };
        let run = |vals: &[&str]| attrs(vals).concat();
        let plain = [r#""false""#; 10];
        let mut variants: Vec<String> = vec![run(&plain)];
        for i in 0..10 {
            for v in [
                r#""true""#,
                "'false'",
                r#""False""#,
                r#""1""#,
                r#""""#,
                r#""falsey""#,
            ] {
                let mut vals = plain;
                vals[i] = v;
                variants.push(run(&vals));
            }
            // Flag i twice, directly and at the end of the run.
            let r = run(&plain);
            variants.push(format!("{r} {}=\"true\"", flags[i]));
            let mut twice = attrs(&plain);
            twice.insert(i + 1, format!(" {}=\"true\"", flags[i]));
            variants.push(twice.concat());
            // Flag i left out, or moved to the front.
            let mut missing = attrs(&plain);
            let moved = missing.remove(i);
            variants.push(missing.concat());
            missing.insert(0, moved);
            variants.push(missing.concat());
        }
        variants.push(run(&plain).replace(" checked=", "  checked="));
        variants.push(run(&plain).replace(" focused=", "\tfocused="));
        variants.push(run(&plain).replace("=\"false\" focusable", "=\"false\"focusable"));
        // One scanner for all documents too: the runs it remembers from one document
        // must not change its answer on the next.
        let mut reused = PathScanner::new();
        for flags_text in &variants {
            for tail in [r#" bounds="[0,0][1,1]"/></hierarchy>"#, "/></hierarchy>"] {
                // Also with one flag before the run, which the run then repeats.
                for head in ["", r#" checked="true""#, r#" selected="false""#] {
                    let doc = format!(
                        r#"<hierarchy><node class="A" package="p"{head} content-desc="d"{flags_text}{tail}"#
                    );
                    let want = full(doc.as_bytes());
                    assert_eq!(fast(doc.as_bytes()), want, "{doc}");
                    let again = reused.scan(doc.as_bytes(), "t").map_err(|e| e.to_string());
                    assert_eq!(again, want, "{doc}");
                    // Behind a node with the plain run, which the scanner then remembers.
                    let doc = format!(
                        r#"<hierarchy><node class="Z" package="p" content-desc=""{}/><node class="A" package="p"{head} content-desc="d"{flags_text}{tail}"#,
                        run(&plain)
                    );
                    let want = full(doc.as_bytes());
                    let again = reused.scan(doc.as_bytes(), "t").map_err(|e| e.to_string());
                    assert_eq!(again, want, "{doc}");
                    // Where the document is good, the fast path answers it itself (a
                    // wrong turn in the scan would otherwise hide behind the full parser).
                    if let Ok(want) = want {
                        let got = reused.fast(doc.as_bytes(), &ParseLimits::default());
                        assert_eq!(got, Some(want), "{doc}");
                    }
                }
            }
            // The run cut short at every byte near its end: the last words are read
            // byte by byte there.
            let doc =
                format!(r#"<hierarchy><node class="A" package="p" content-desc="d"{flags_text}"#);
            for cut in doc.len().saturating_sub(40)..=doc.len() {
                let d = &doc.as_bytes()[..cut];
                assert_eq!(fast(d), full(d), "{}", String::from_utf8_lossy(d));
            }
        }
        // The plain run is taken by the fast path itself.
        let doc = format!(
            r#"<hierarchy><node class="A" package="p" content-desc=""{}/></hierarchy>"#,
            run(&plain)
        );
        assert!(
            PathScanner::new()
                .fast(doc.as_bytes(), &ParseLimits::default())
                .is_some()
        );
    }

    #[test]
    fn flag_patterns_match_exactly_space_name_eq_value() {
        for (i, [f, t]) in FLAG_VALUES.iter().enumerate() {
            let name = String::from_utf8_lossy(KNOWN[FIRST_FLAG + i]);
            for (p, value) in [(f, "false"), (t, "true")] {
                let exact = format!(" {name}=\"{value}\"");
                assert_eq!(p.len, exact.len(), "{exact}");
                let long = format!("{exact} and more text for the word loads");
                assert!(p.matches_at(long.as_bytes(), 0), "{exact}");
                assert!(p.matches_at(exact.as_bytes(), 0), "{exact}");
                assert!(!p.matches_at(&exact.as_bytes()[..exact.len() - 1], 0));
                for k in 0..exact.len() {
                    let mut bad = long.clone().into_bytes();
                    bad[k] ^= 0x20;
                    assert!(!p.matches_at(&bad, 0), "{exact} at {k}");
                }
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 4000, ..ProptestConfig::default() })]
        /// The vector form of the bounds check says exactly what the plain one says, on
        /// values near the bounds shape, of every length up to and past 32 bytes, with
        /// text after them or at the very end of the input.
        #[test]
        fn bounds_by_vector_equal_plain_bounds(
            v in prop::collection::vec(prop_oneof![6 => b'0'..=b'9', 1 => Just(b'['), 1 => Just(b']'), 1 => Just(b','), 1 => Just(b'-'), 1 => any::<u8>()], 0..40),
            shaped in any::<bool>(),
            after in 0usize..40,
        ) {
            let v = if shaped {
                // Digits dealt into the shape, so that plain bounds are common.
                let d: Vec<String> = v.chunks(3).take(4).map(|c| c.iter().map(|x| char::from(b'0' + x % 10)).collect()).collect();
                let d: Vec<&str> = (0..4).map(|i| d.get(i).map_or("", String::as_str)).collect();
                format!("[{},{}][{},{}]", d[0], d[1], d[2], d[3]).into_bytes()
            } else {
                v
            };
            let mut text = b"x=\"".to_vec();
            text.extend_from_slice(&v);
            text.push(b'"');
            text.extend(std::iter::repeat_n(b' ', after));
            prop_assert_eq!(plain_bounds_at(&text, 3, 3 + v.len()), plain_bounds(&v), "{:?}", String::from_utf8_lossy(&v));
        }
    }

    #[test]
    fn bounds_by_vector_on_edge_cases() {
        for v in [
            "[0,0][1080,1920]",
            "[-5,3][7,-8]",
            "[0,0][1,1][",
            "[0,0][1,1]5",
            "[0,0][1,1]12",
            "[0,0][1,1]]",
            "[0,0]][1,1]",
            "[0,0][1,1",
            "[1,2]",
            "[--1,0][1,1]",
            "[-,0][1,1]",
            "[123456789,0][1,1]",
            "[1234567890,0][1,1]",
            "[123456789,123456789][12345678,1]",
            "",
            "[",
        ] {
            let mut text = format!("x=\"{v}\"").into_bytes();
            text.extend_from_slice(&[b' '; 40]);
            assert_eq!(
                plain_bounds_at(&text, 3, 3 + v.len()),
                plain_bounds(v.as_bytes()),
                "{v}"
            );
        }
    }

    #[test]
    fn plain_bounds_accepts_only_what_bounds_parse_accepts() {
        for v in [
            "[0,0][1080,1920]",
            "[-5,3][7,8]",
            "[0,0][1,",
            "[0,0]x[1,1]",
            "[0,0][1,1]]",
            "[,0][1,1]",
            "[0,0][1,1][2,2]",
            "[1234567890,0][1,1]",
            "",
        ] {
            if plain_bounds(v.as_bytes()) {
                assert!(Bounds::parse(v).is_some(), "{v}");
            }
        }
        assert!(plain_bounds(b"[0,0][1080,1920]"));
        assert!(plain_bounds(b"[-5,3][7,8]"));
    }

    /// Dump-shaped documents with a random byte changed, inserted or removed: the fast
    /// scan either declines (and the full parser answers) or agrees with it.
    fn arb_doc() -> impl Strategy<Value = Vec<u8>> {
        let base = br#"<?xml version='1.0' encoding='UTF-8' standalone='yes' ?><hierarchy rotation="0"><node index="0" text="a &amp; b" resource-id="p:id/root" class="android.widget.FrameLayout" package="p" content-desc="" checkable="false" checked="false" clickable="true" enabled="true" focusable="true" focused="false" scrollable="false" long-clickable="false" password="false" selected="false" bounds="[0,0][1080,1920]"><node index="0" text="" resource-id="" class="android.widget.TextView" package="p" content-desc="x" bounds="[0,0][10,10]" /><node class="B" package="q"><node class="C"/></node></node></hierarchy>"#;
        let n = base.len();
        (
            prop::collection::vec((0..n, 0u8..3, any::<u8>()), 0..4),
            Just(base.to_vec()),
        )
            .prop_map(|(edits, mut doc)| {
                for (at, kind, byte) in edits {
                    let at = at.min(doc.len().saturating_sub(1));
                    let interesting = b"<>/=\"'&;# :-[],!?x\n";
                    let byte = interesting[byte as usize % interesting.len()];
                    match kind {
                        0 if !doc.is_empty() => doc[at] = byte,
                        1 => doc.insert(at, byte),
                        _ if !doc.is_empty() => {
                            doc.remove(at);
                        }
                        _ => {}
                    }
                }
                doc
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]
        #[test]
        fn fast_and_full_agree_on_mutated_dumps(doc in arb_doc()) {
            prop_assert_eq!(fast(&doc), full(&doc));
        }
    }
}
