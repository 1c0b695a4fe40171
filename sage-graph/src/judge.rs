//! The layout judge: are two screenshots one screen, judged on the geometry of their
//! panels rather than on their text or colours?
//!
//! Screens that pass the structural check (same package and activity, S_xml >= tau_xml)
//! but are different functional screens mostly differ in *layout*: a settings page with
//! two rows against one with three, a dialog whose button sits lower, a form with one
//! field more. Recaptures of one screen keep their layout while their text changes (feed
//! items, counters, the item shown by a detail page). A perceptual hash of the whole
//! image mixes the two: text bars move many gradient bits, a missing row moves few. The
//! layout signature keeps only the first.

use std::collections::HashMap;
use std::fmt;
use std::sync::Mutex;

use crate::dedup::{PerceptualHashJudge, Screenshot, VisualJudge};
use crate::error::Result;

/// Columns of the layout grid (a 1080-pixel-wide screen gives 60-pixel cells).
const COLS: usize = 18;
/// Rows of the layout grid (a 1920-pixel-tall screen gives 60-pixel cells).
const ROWS: usize = 32;
/// Bits of a signature: one per pair of horizontally or vertically neighbouring cells.
pub const LAYOUT_BITS: u32 = ((COLS - 1) * ROWS + COLS * (ROWS - 1)) as u32;
const WORDS: usize = (LAYOUT_BITS as usize).div_ceil(64);

/// A layout signature: one bit per pair of neighbouring grid cells, set when the two
/// cells share their dominant colour.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct LayoutSignature([u64; WORDS]);

impl fmt::Debug for LayoutSignature {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let ones: u32 = self.0.iter().map(|w| w.count_ones()).sum();
        write!(
            f,
            "LayoutSignature({ones} of {LAYOUT_BITS} neighbour pairs alike)"
        )
    }
}

impl LayoutSignature {
    /// The signature of a decoded image.
    ///
    /// The image is cut into an 18 x 32 grid (whatever its resolution); each cell gets its
    /// dominant colour (the most frequent colour at 5 bits per channel, over every second
    /// pixel in each direction). Only *whether neighbouring cells share it* is kept, so
    /// the signature does not depend on which colours a screen uses (palette, accent,
    /// dark mode), only on where one surface ends and the next begins. Text covers less
    /// than half of a cell on a phone screen, so it does not change a cell's dominant
    /// colour; a panel, card, button or dialog edge does.
    ///
    /// # Complexity
    /// O(width x height / 4) pixel reads.
    pub fn of_image(img: &image::DynamicImage) -> Self {
        Self::of_grid(&dominant_grid(img))
    }

    /// The signature of a grid of dominant colours.
    fn of_grid(dominant: &[u32; COLS * ROWS]) -> Self {
        let mut words = [0u64; WORDS];
        let mut bit = 0usize;
        let mut push = |alike: bool| {
            if alike {
                words[bit / 64] |= 1 << (bit % 64);
            }
            bit += 1;
        };
        for r in 0..ROWS {
            for c in 0..COLS {
                let i = r * COLS + c;
                if c + 1 < COLS {
                    push(dominant[i] == dominant[i + 1]);
                }
                if r + 1 < ROWS {
                    push(dominant[i] == dominant[i + COLS]);
                }
            }
        }
        LayoutSignature(words)
    }

    /// The number of neighbour pairs (of [`LAYOUT_BITS`]) on which two signatures
    /// disagree: where one screen has a surface edge and the other has none.
    pub fn distance(&self, other: &LayoutSignature) -> u32 {
        self.0
            .iter()
            .zip(&other.0)
            .map(|(a, b)| (a ^ b).count_ones())
            .sum()
    }
}

/// The dominant colour of every cell of the 18 x 32 grid, row by row (see
/// [`LayoutSignature::of_image`]).
fn dominant_grid(img: &image::DynamicImage) -> [u32; COLS * ROWS] {
    let rgb = img.to_rgb8();
    let (w, h) = (rgb.width() as usize, rgb.height() as usize);
    let mut dominant = [0u32; COLS * ROWS];
    let mut counts: HashMap<u32, u32> = HashMap::new();
    for r in 0..ROWS {
        for c in 0..COLS {
            counts.clear();
            let (x0, x1) = (c * w / COLS, (c + 1) * w / COLS);
            let (y0, y1) = (r * h / ROWS, (r + 1) * h / ROWS);
            for y in (y0..y1).step_by(2) {
                for x in (x0..x1).step_by(2) {
                    // Both bounds are below the image size, which fits u32.
                    #[allow(clippy::cast_possible_truncation)]
                    let p = rgb.get_pixel(x as u32, y as u32).0;
                    let q = (u32::from(p[0]) >> 3) << 10
                        | (u32::from(p[1]) >> 3) << 5
                        | u32::from(p[2]) >> 3;
                    *counts.entry(q).or_default() += 1;
                }
            }
            // Ties go to the larger colour value, so the choice is deterministic.
            dominant[r * COLS + c] = counts
                .iter()
                .max_by_key(|(k, v)| (**v, **k))
                .map_or(u32::MAX, |(k, _)| *k);
        }
    }
    dominant
}

/// A full-width edge between two grid rows: at least this many of the 18 vertically
/// neighbouring cell pairs differ.
const BAND_EDGE: u32 = 12;

/// The horizontal bands of a screenshot: runs of grid rows between full-width edges (a
/// toolbar, a tab strip, a list, a card across the screen), each with its height in grid
/// rows and the set of row patterns it holds (which neighbouring cells of a row share
/// their colour: where panels begin and end across the row).
///
/// Two screenshots whose bands are the same up to their order, each at most one grid
/// row taller or shorter (the 60-pixel grid cuts a moved band at another phase), show
/// one screen whose full-width parts moved: a feed that put its ad card first this time.
/// A page with one row more has a taller band and does not compare equal.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LayoutBands(Vec<(u8, Vec<u32>)>);

impl LayoutBands {
    /// The bands of a decoded image.
    pub fn of_image(img: &image::DynamicImage) -> Self {
        Self::of_grid(&dominant_grid(img))
    }

    fn of_grid(dominant: &[u32; COLS * ROWS]) -> Self {
        let row_pattern = |r: usize| -> u32 {
            (0..COLS - 1).fold(0u32, |acc, c| {
                acc << 1 | u32::from(dominant[r * COLS + c] == dominant[r * COLS + c + 1])
            })
        };
        let cell = |r: usize, c: usize| dominant[r * COLS + c];
        let differ = |a: usize, b: usize| (0..COLS).filter(|&c| cell(a, c) != cell(b, c)).count();
        // A row that an edge cuts through (each cell has the colour of the row above or
        // of the row below, which differ across the screen) belongs to neither band.
        let transition = |r: usize| {
            r > 0
                && r + 1 < ROWS
                && differ(r - 1, r + 1) as u32 >= BAND_EDGE
                && differ(r - 1, r) > 0
                && differ(r, r + 1) > 0
                && (0..COLS).all(|c| cell(r, c) == cell(r - 1, c) || cell(r, c) == cell(r + 1, c))
        };
        let mut bands = Vec::new();
        let mut rows: Vec<usize> = Vec::new();
        let mut close = |rows: &mut Vec<usize>| {
            if rows.is_empty() {
                return;
            }
            let mut patterns: Vec<u32> = rows.iter().map(|&r| row_pattern(r)).collect();
            patterns.sort_unstable();
            patterns.dedup();
            // At most 32 rows, so the height fits a byte.
            #[allow(clippy::cast_possible_truncation)]
            bands.push((rows.len() as u8, patterns));
            rows.clear();
        };
        for r in 0..ROWS {
            if transition(r) {
                close(&mut rows);
                continue;
            }
            rows.push(r);
            if r + 1 == ROWS || differ(r, r + 1) as u32 >= BAND_EDGE {
                close(&mut rows);
            }
        }
        LayoutBands(bands)
    }

    /// Number of bands.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether there are no bands (never for a decoded image).
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Whether `other` holds the same bands in another order: as many bands, each of
    /// one paired with a band of the other whose row patterns contain its own or are
    /// contained in them (a moved band is cut at another phase of the grid, which can
    /// add or drop a row pattern at its edges) and whose height is at most one row
    /// apart, the pairing not the identity.
    ///
    /// The pairing is greedy (each band takes its own place when it fits, else the first
    /// free band that fits), so it can miss a reordering but never reports one that is
    /// not there.
    ///
    /// # Complexity
    /// O(b² · p²) for b bands (at most 32) of at most p row patterns each.
    pub fn reordered(&self, other: &LayoutBands) -> bool {
        if self.0.len() != other.0.len() || self.0.len() < 2 {
            return false;
        }
        let mut used = vec![false; other.0.len()];
        let mut moved = false;
        for (i, (h, p)) in self.0.iter().enumerate() {
            // The same place first, then the first free match.
            let fits = |j: usize| {
                let q = &other.0[j].1;
                !used[j]
                    && other.0[j].0.abs_diff(*h) <= 1
                    && (p.iter().all(|x| q.contains(x)) || q.iter().all(|x| p.contains(x)))
            };
            let Some(j) = (if fits(i) {
                Some(i)
            } else {
                (0..other.0.len()).find(|&j| fits(j))
            }) else {
                return false;
            };
            used[j] = true;
            moved |= j != i;
        }
        moved
    }

    /// Whether `other` is this screen with its list scrolled: the same bands in place at
    /// the top and at the bottom (the bars above and below the list, at least one each),
    /// and between them a part of the same total height (within two grid rows) whose bands
    /// are of the same kinds, in any order, number and height: every band of each pairs
    /// with one of the other whose row patterns contain its own or lie within them. A feed
    /// scrolled by a page shows other cards and its ad cards at other places and in
    /// another number, which cuts the run of cards into other heights; a page with other
    /// kinds of rows has row patterns the other lacks.
    ///
    /// # Complexity
    /// O(b² · p²) for b bands of at most p row patterns each.
    pub fn scrolled(&self, other: &LayoutBands) -> bool {
        let kind = |a: &(u8, Vec<u32>), b: &(u8, Vec<u32>)| {
            a.1.iter().all(|x| b.1.contains(x)) || b.1.iter().all(|x| a.1.contains(x))
        };
        let fits = |a: &(u8, Vec<u32>), b: &(u8, Vec<u32>)| a.0.abs_diff(b.0) <= 1 && kind(a, b);
        let (a, b) = (&self.0, &other.0);
        let n = a.len().min(b.len());
        let top = (0..n).take_while(|&k| fits(&a[k], &b[k])).count();
        let bottom = (0..n)
            .take_while(|&k| fits(&a[a.len() - 1 - k], &b[b.len() - 1 - k]))
            .count();
        if top == 0 || bottom == 0 || top + bottom >= n {
            return false;
        }
        let (a_mid, b_mid) = (&a[top..a.len() - bottom], &b[top..b.len() - bottom]);
        let height = |m: &[(u8, Vec<u32>)]| m.iter().map(|x| u32::from(x.0)).sum::<u32>();
        height(a_mid).abs_diff(height(b_mid)) <= 2
            && a_mid.iter().all(|x| b_mid.iter().any(|y| kind(x, y)))
            && b_mid.iter().all(|y| a_mid.iter().any(|x| kind(x, y)))
    }
}

/// A visual judge on the layout of the two screenshots: they are the same screen when
/// their [`LayoutSignature`]s disagree on at most [`LayoutJudge::max_distance`] neighbour
/// pairs (default [`LayoutJudge::DEFAULT_MAX_DISTANCE`] of [`LAYOUT_BITS`]) or their
/// [`LayoutBands`] are the same in another order (a feed that moved its ad card).
///
/// What it relies on: a functional screen keeps the geometry of its surfaces (bars,
/// cards, rows, buttons, dialog panels) between visits, and text, which is what changes
/// between visits, is small against a 60-pixel cell. It ignores colours as such, and
/// therefore cannot tell apart two screens of one layout whose text alone differs (two
/// confirm dialogs of the same size with different messages): telling those apart needs
/// reading the text, which is a model-based judge's work.
///
/// A backstop on the whole picture goes with it: the 256-bit perceptual hashes of the two
/// screenshots must also be within [`LayoutJudge::DEFAULT_MAX_HASH_DISTANCE`] bits, far
/// looser than [`PerceptualHashJudge`]'s own threshold (recaptures with heavy dynamic
/// content reach 69 bits on the simulator), so that two pages of one layout that look
/// wholly different stay apart (Wikipedia's Settings and Developer settings: layout
/// distance 12, hash distance 88).
///
/// When either screenshot is missing it agrees (structure decides). Each screenshot is
/// decoded once for both its signature and its hash, which are cached by content (or
/// file path).
pub struct LayoutJudge {
    max_distance: u32,
    /// The backstop's hasher and threshold.
    hash: PerceptualHashJudge,
    cache: Mutex<HashMap<u64, Look>>,
}

/// What the judge keeps of one screenshot.
#[derive(Clone)]
struct Look {
    layout: LayoutSignature,
    bands: LayoutBands,
    hash: image_hasher::ImageHash,
}

impl fmt::Debug for LayoutJudge {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LayoutJudge")
            .field("max_distance", &self.max_distance)
            .field("max_hash_distance", &self.hash.max_distance())
            .finish_non_exhaustive()
    }
}

impl Default for LayoutJudge {
    fn default() -> Self {
        Self::new(Self::DEFAULT_MAX_DISTANCE)
    }
}

impl LayoutJudge {
    /// Default threshold in neighbour pairs (of 1102), from measurement (docs/graph.md
    /// "The visual judge"): on simulated apps every pair of observations of one truth
    /// screen that passes the structural check is at distance 0, different screens of
    /// another layout at 38 and more; on the real DroidBot screenshots (JPEG) the
    /// recaptures that must merge are at most 18 apart (QQ Music's feedback form before
    /// and after typing).
    pub const DEFAULT_MAX_DISTANCE: u32 = 24;

    /// Default backstop in perceptual-hash bits (of 256): above every recapture measured
    /// (69 bits on the simulator, 39 on the real DroidBot pairs), below Wikipedia's
    /// Settings / Developer settings (88).
    pub const DEFAULT_MAX_HASH_DISTANCE: u32 = 72;

    /// A judge that accepts up to `max_distance` disagreeing neighbour pairs (and the
    /// default hash backstop).
    pub fn new(max_distance: u32) -> Self {
        Self::with_hash_backstop(max_distance, Self::DEFAULT_MAX_HASH_DISTANCE)
    }

    /// A judge with both thresholds: layout distance at most `max_distance` and
    /// perceptual-hash distance at most `max_hash_distance` (256 disables the backstop).
    pub fn with_hash_backstop(max_distance: u32, max_hash_distance: u32) -> Self {
        LayoutJudge {
            max_distance,
            hash: PerceptualHashJudge::new(max_hash_distance),
            cache: Mutex::new(HashMap::new()),
        }
    }

    /// The hash backstop in bits.
    pub fn max_hash_distance(&self) -> u32 {
        self.hash.max_distance()
    }

    /// The threshold in neighbour pairs.
    pub fn max_distance(&self) -> u32 {
        self.max_distance
    }

    /// The layout distance between two screenshots (see [`LayoutSignature::distance`]).
    pub fn distance(&self, a: &Screenshot, b: &Screenshot) -> Result<u32> {
        Ok(self.signature(a)?.distance(&self.signature(b)?))
    }

    /// The perceptual-hash distance (of 256 bits) between two screenshots, which the
    /// backstop compares with [`LayoutJudge::max_hash_distance`].
    pub fn hash_distance(&self, a: &Screenshot, b: &Screenshot) -> Result<u32> {
        Ok(self.look(a)?.hash.dist(&self.look(b)?.hash))
    }

    /// Whether the full-width bands of `b` are those of `a` in another order (see
    /// [`LayoutBands::reordered`]).
    pub fn reordered(&self, a: &Screenshot, b: &Screenshot) -> Result<bool> {
        Ok(self.look(a)?.bands.reordered(&self.look(b)?.bands))
    }

    /// Whether `b` is `a` with its list scrolled (see [`LayoutBands::scrolled`]).
    pub fn scrolled(&self, a: &Screenshot, b: &Screenshot) -> Result<bool> {
        Ok(self.look(a)?.bands.scrolled(&self.look(b)?.bands))
    }

    /// The signature of one screenshot (decoded once, then cached).
    pub fn signature(&self, shot: &Screenshot) -> Result<LayoutSignature> {
        Ok(self.look(shot)?.layout)
    }

    /// The signature and hash of one screenshot, from one decoding, cached.
    fn look(&self, shot: &Screenshot) -> Result<Look> {
        let key = shot.key();
        if let Some(l) = self.cache.lock().ok().and_then(|c| c.get(&key).cloned()) {
            return Ok(l);
        }
        let img = shot.decode()?;
        let grid = dominant_grid(&img);
        let look = Look {
            layout: LayoutSignature::of_grid(&grid),
            bands: LayoutBands::of_grid(&grid),
            hash: self.hash.hash_image(&img),
        };
        if let Ok(mut c) = self.cache.lock() {
            c.insert(key, look.clone());
        }
        Ok(look)
    }
}

impl VisualJudge for LayoutJudge {
    fn same(&self, existing: Option<&Screenshot>, observed: Option<&Screenshot>) -> Result<bool> {
        match (existing, observed) {
            (Some(a), Some(b)) => {
                let (a, b) = (self.look(a)?, self.look(b)?);
                let layout = a.layout.distance(&b.layout) <= self.max_distance
                    || a.bands.reordered(&b.bands)
                    || a.bands.scrolled(&b.bands);
                Ok(layout && a.hash.dist(&b.hash) <= self.hash.max_distance())
            }
            _ => Ok(true),
        }
    }

    fn name(&self) -> &'static str {
        "layout"
    }
}

/// The judges a run can be asked for by name: `layout` (the default with screenshots),
/// `phash` ([`PerceptualHashJudge`]) and `always-same` (XML only).
pub const JUDGE_NAMES: [&str; 3] = ["layout", "phash", "always-same"];

/// The judge of that name (see [`JUDGE_NAMES`]) with its default threshold, or `None`.
pub fn judge_by_name(name: &str) -> Option<Box<dyn VisualJudge>> {
    match name {
        "layout" => Some(Box::new(LayoutJudge::default())),
        "phash" => Some(Box::new(PerceptualHashJudge::default())),
        "always-same" | "xml" => Some(Box::new(crate::AlwaysSame)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img(f: impl Fn(u32, u32) -> [u8; 3]) -> image::DynamicImage {
        image::DynamicImage::ImageRgb8(image::RgbImage::from_fn(360, 640, |x, y| {
            image::Rgb(f(x, y))
        }))
    }

    #[test]
    fn colours_do_not_matter_edges_do() {
        // One card on a background, in two palettes: the same layout.
        let card = |bg: [u8; 3], fg: [u8; 3]| {
            img(move |x, y| {
                if (20..340).contains(&x) && (100..300).contains(&y) {
                    fg
                } else {
                    bg
                }
            })
        };
        let a = LayoutSignature::of_image(&card([230, 240, 250], [255, 255, 255]));
        let b = LayoutSignature::of_image(&card([30, 30, 30], [90, 20, 20]));
        assert_eq!(a.distance(&b), 0);
        // Short text strokes inside the card do not move it either.
        let texted = img(|x, y| {
            let in_card = (20..340).contains(&x) && (100..300).contains(&y);
            let stroke = in_card && (150..158).contains(&y) && (40..40 + (x / 7) % 60).contains(&x);
            if stroke {
                [60, 60, 60]
            } else if in_card {
                [255, 255, 255]
            } else {
                [230, 240, 250]
            }
        });
        assert_eq!(a.distance(&LayoutSignature::of_image(&texted)), 0);
        // A taller card is another layout.
        let tall = img(|x, y| {
            if (20..340).contains(&x) && (100..420).contains(&y) {
                [255, 255, 255]
            } else {
                [230, 240, 250]
            }
        });
        assert!(a.distance(&LayoutSignature::of_image(&tall)) > LayoutJudge::DEFAULT_MAX_DISTANCE);
    }

    /// A feed: a toolbar and `rows` list rows `row_h` pixels apart, the one at index
    /// `card` an ad card of another colour, on a 360 x 640 image.
    fn feed(card: u32, rows: u32, row_h: u32) -> image::DynamicImage {
        img(move |x, y| {
            if y < 40 {
                return [40, 40, 120];
            }
            if y < 60 {
                return [235, 235, 240];
            }
            let k = (y - 60) / row_h;
            let in_row = k < rows && (y - 60) % row_h < row_h - 4;
            if !in_row || !(4..356).contains(&x) {
                [235, 235, 240]
            } else if k == card {
                if (250..330).contains(&x) && (y - 60) % row_h > row_h / 2 {
                    [250, 60, 250]
                } else {
                    [255, 236, 179]
                }
            } else if (10..60).contains(&x) && (y - 60) % row_h < row_h - 14 {
                [90, 40, 90]
            } else {
                [255, 255, 255]
            }
        })
    }

    #[test]
    fn a_moved_card_is_the_same_bands_reordered_and_a_longer_list_is_not() {
        let bands = |i: &image::DynamicImage| LayoutBands::of_image(i);
        let (bottom, top) = (feed(5, 6, 73), feed(0, 6, 73));
        let sig = |i: &image::DynamicImage| LayoutSignature::of_image(i);
        assert!(
            sig(&bottom).distance(&sig(&top)) > LayoutJudge::DEFAULT_MAX_DISTANCE,
            "moving the card changes the grid"
        );
        assert!(bands(&bottom).reordered(&bands(&top)));
        assert!(bands(&top).reordered(&bands(&bottom)));
        // The same order is not a reordering (the grid distance decides that).
        assert!(!bands(&bottom).reordered(&bands(&bottom)));
        // One row more: the list band is taller, so no pairing exists.
        assert!(!bands(&feed(6, 7, 73)).reordered(&bands(&top)));
        assert!(!bands(&feed(0, 7, 73)).reordered(&bands(&bottom)));
        // Through the judge, with the hash backstop off so that only the layout speaks.
        let png = |i: &image::DynamicImage| {
            let mut out = std::io::Cursor::new(Vec::new());
            i.write_to(&mut out, image::ImageFormat::Png).unwrap();
            Screenshot::Bytes(out.into_inner().into())
        };
        let judge = LayoutJudge::with_hash_backstop(LayoutJudge::DEFAULT_MAX_DISTANCE, 256);
        assert!(judge.same(Some(&png(&bottom)), Some(&png(&top))).unwrap());
        assert!(
            !judge
                .same(Some(&png(&feed(0, 7, 73))), Some(&png(&bottom)))
                .unwrap()
        );
    }

    #[test]
    fn judges_by_name() {
        for n in JUDGE_NAMES {
            assert_eq!(
                judge_by_name(n).map(|j| j.name().to_string()),
                Some(n.to_string())
            );
        }
        assert!(judge_by_name("nope").is_none());
    }
}
