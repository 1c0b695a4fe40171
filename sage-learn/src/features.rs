//! From an [`Example`] to numbers: the candidate actions of the step and their feature
//! vectors, plus one context vector per step.
//!
//! The features are the interaction layer of a cross-encoder done by hand, so that a
//! model this small can learn from a few thousand steps: token overlaps between each
//! candidate's element and the goal, the history and the prior's steps (by position
//! relative to the history), agreement of verbs, and hashed bags of words (the goal's,
//! the prior's, the element's) that the network weighs as it learns. Every feature is
//! computed from the prompt's text alone; none names a drift operator, a condition or a
//! label: which overlaps matter, and when the prior should be trusted, is learned.

use std::collections::BTreeSet;

use sage_eval::ToolAction;

use crate::example::{Element, Example};

/// Width of a hashed bag of words.
const BAG: usize = 32;
/// Width of the element-label bag.
const LABEL_BAG: usize = 64;
/// Width of the (kind, goal word) cross bag.
const CROSS_BAG: usize = 32;
/// Width of the class bag.
const CLASS_BAG: usize = 8;

/// Number of numeric context features before the bags.
const CTX_NUM: usize = 36;
/// Length of a context vector.
pub const CTX_DIM: usize = CTX_NUM + 2 * BAG + BAG;
/// Number of numeric candidate features before the bags.
const CAND_NUM: usize = 48;
/// Length of a candidate vector.
pub const CAND_DIM: usize = CAND_NUM + LABEL_BAG + CLASS_BAG + CROSS_BAG;
/// Number of numeric features of a prior step before its bag.
const STEP_NUM: usize = 27;
/// Width of a prior step's bag of words.
const STEP_BAG: usize = 16;
/// Length of a prior-step vector (the trust head's input besides the context).
pub const STEP_DIM: usize = STEP_NUM + STEP_BAG;

/// A swipe direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dir {
    /// Finger moves up.
    Up,
    /// Finger moves down.
    Down,
    /// Finger moves left.
    Left,
    /// Finger moves right.
    Right,
}

impl Dir {
    const ALL: [Dir; 4] = [Dir::Up, Dir::Down, Dir::Left, Dir::Right];
    fn word(self) -> &'static str {
        match self {
            Dir::Up => "up",
            Dir::Down => "down",
            Dir::Left => "left",
            Dir::Right => "right",
        }
    }
    fn index(self) -> usize {
        self as usize
    }
    /// The dominant direction of a movement (the matcher's rule: larger axis wins).
    fn of(a: [i32; 2], b: [i32; 2]) -> Option<Dir> {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        if dx == 0 && dy == 0 {
            return None;
        }
        Some(if dx.abs() > dy.abs() {
            if dx < 0 { Dir::Left } else { Dir::Right }
        } else if dy < 0 {
            Dir::Up
        } else {
            Dir::Down
        })
    }
}

/// One action the agent may choose on a step.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Candidate {
    /// Tap element `i` of the list.
    Tap(usize),
    /// Long-press element `i`.
    LongPress(usize),
    /// Type the text into editable element `i`.
    Type(usize, String),
    /// Swipe on scrollable element `i`.
    SwipeOn(usize, Dir),
    /// Swipe across the screen.
    Swipe(Dir),
    /// Press Back.
    Back,
    /// End the task.
    Stop,
}

/// Kinds, for one-hot features and verb agreement.
const KIND_TAP: usize = 0;
const KIND_LONG: usize = 1;
const KIND_TYPE: usize = 2;
const KIND_SWIPE: usize = 3;
const KIND_BACK: usize = 4;
const KIND_STOP: usize = 5;
const KINDS: usize = 6;

impl Candidate {
    fn kind(&self) -> usize {
        match self {
            Candidate::Tap(_) => KIND_TAP,
            Candidate::LongPress(_) => KIND_LONG,
            Candidate::Type(..) => KIND_TYPE,
            Candidate::SwipeOn(..) | Candidate::Swipe(_) => KIND_SWIPE,
            Candidate::Back => KIND_BACK,
            Candidate::Stop => KIND_STOP,
        }
    }

    fn element(&self) -> Option<usize> {
        match self {
            Candidate::Tap(i)
            | Candidate::LongPress(i)
            | Candidate::Type(i, _)
            | Candidate::SwipeOn(i, _) => Some(*i),
            _ => None,
        }
    }

    fn dir(&self) -> Option<Dir> {
        match self {
            Candidate::SwipeOn(_, d) | Candidate::Swipe(d) => Some(*d),
            _ => None,
        }
    }

    /// The tool call and the plain-words action of the candidate on `ex`.
    pub fn render(&self, ex: &Example) -> (ToolAction, String) {
        let el = |i: usize| &ex.elements[i];
        let q = |s: &str| s.replace('"', "'");
        let swipe = |x: i32, y: i32, d: Dir| {
            let (dx, dy) = match d {
                Dir::Up => (0, -ex.height * 3 / 10),
                Dir::Down => (0, ex.height * 3 / 10),
                Dir::Left => (-ex.width * 3 / 10, 0),
                Dir::Right => (ex.width * 3 / 10, 0),
            };
            ToolAction::Swipe {
                coordinate: [x, y],
                coordinate2: [x + dx, y + dy],
            }
        };
        match self {
            Candidate::Tap(i) => (
                ToolAction::Click {
                    coordinate: [el(*i).x, el(*i).y],
                },
                format!("tap \"{}\"", q(&el(*i).label)),
            ),
            Candidate::LongPress(i) => (
                ToolAction::LongPress {
                    coordinate: [el(*i).x, el(*i).y],
                    time: None,
                },
                format!("long press \"{}\"", q(&el(*i).label)),
            ),
            Candidate::Type(i, t) => (
                ToolAction::Type { text: t.clone() },
                format!("type \"{}\" into \"{}\"", q(t), q(&el(*i).label)),
            ),
            Candidate::SwipeOn(i, d) => (
                swipe(el(*i).x, el(*i).y, *d),
                format!("swipe {} on \"{}\"", d.word(), q(&el(*i).label)),
            ),
            Candidate::Swipe(d) => (
                swipe(ex.width / 2, ex.height / 2, *d),
                format!("swipe {}", d.word()),
            ),
            Candidate::Back => (
                ToolAction::SystemButton {
                    button: "Back".into(),
                },
                "press Back".into(),
            ),
            Candidate::Stop => (
                ToolAction::Terminate {
                    status: "success".into(),
                },
                "stop: the task is complete".into(),
            ),
        }
    }
}

/// A step turned into numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct Featurized {
    /// The candidates, in a fixed order.
    pub candidates: Vec<Candidate>,
    /// `candidates.len() x CAND_DIM`, row-major.
    pub cand: Vec<f32>,
    /// `CTX_DIM` values.
    pub ctx: Vec<f32>,
    /// `prior steps x STEP_DIM`, row-major: one row per step of the shown prior (none
    /// without a prior).
    pub steps: Vec<f32>,
}

impl Featurized {
    /// Steps of the shown prior.
    pub fn prior_steps(&self) -> usize {
        self.steps.len() / STEP_DIM
    }
}

/// Lower-cased words, a trailing plural `s` dropped.
fn tokens(s: &str) -> BTreeSet<String> {
    s.split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(|w| {
            let w = w.to_lowercase();
            if w.len() > 3 && w.ends_with('s') && !w.ends_with("ss") {
                w[..w.len() - 1].to_string()
            } else {
                w
            }
        })
        .collect()
}

fn norm(s: &str) -> String {
    tokens(s).into_iter().collect::<Vec<_>>().join(" ")
}

fn jaccard(a: &BTreeSet<String>, b: &BTreeSet<String>) -> f32 {
    let u = a.union(b).count();
    if u == 0 {
        0.0
    } else {
        a.intersection(b).count() as f32 / u as f32
    }
}

/// Share of `of` found in `within`.
fn coverage(of: &BTreeSet<String>, within: &BTreeSet<String>) -> f32 {
    if of.is_empty() {
        0.0
    } else {
        of.intersection(within).count() as f32 / of.len() as f32
    }
}

/// The double-quoted parts of `s`.
fn quoted(s: &str) -> Vec<&str> {
    s.split('"').skip(1).step_by(2).collect()
}

/// A prior step or history entry: its verb kind and the label it names.
#[derive(Clone, Debug)]
struct Said {
    kind: Option<usize>,
    dir: Option<Dir>,
    label: String,
    tokens: BTreeSet<String>,
    typed: Option<String>,
}

/// The verb kind a plain-words action starts with.
fn verb_kind(t: &str) -> Option<usize> {
    if t.starts_with("long press") {
        Some(KIND_LONG)
    } else if t.starts_with("tap") || t.starts_with("click") {
        Some(KIND_TAP)
    } else if t.starts_with("type") {
        Some(KIND_TYPE)
    } else if t.starts_with("swipe") || t.starts_with("scroll") {
        Some(KIND_SWIPE)
    } else if t.contains("back") && t.starts_with("press") {
        Some(KIND_BACK)
    } else if t.starts_with("stop") {
        Some(KIND_STOP)
    } else {
        None
    }
}

/// Reads an action in plain words: a history entry (`tap "Profile"`) or a prior step,
/// whose action may sit between a state before and after (`On the Home screen; tap
/// "Profile"; the Profile screen opens`): the part that starts with a verb is read.
fn said(whole: &str) -> Said {
    let s = whole
        .split("; ")
        .find(|p| verb_kind(&p.trim_start().to_lowercase()).is_some())
        .unwrap_or(whole);
    let t = s.trim_start().to_lowercase();
    let kind = verb_kind(&t);
    let dir = Dir::ALL
        .into_iter()
        .find(|d| t.split_whitespace().nth(1) == Some(d.word()));
    let q = quoted(s);
    let (label, typed) = match (kind, q.as_slice()) {
        (Some(KIND_TYPE), [text, into, ..]) => ((*into).to_string(), Some((*text).to_string())),
        (Some(KIND_TYPE), [text]) => (String::new(), Some((*text).to_string())),
        (_, [l, ..]) => ((*l).to_string(), None),
        _ => (String::new(), None),
    };
    Said {
        kind,
        dir,
        tokens: tokens(&label),
        label: norm(&label),
        typed,
    }
}

/// What a person reads on each listed element: for a clickable element, the texts the
/// list shows right after it (a dump lists a node's descendants after it) on about its
/// line, before the next actionable element: the title of a row whose own name is only
/// its resource id. Empty when none; an element that is not clickable reads its own label.
fn captions(ex: &Example, el_tokens: &[BTreeSet<String>]) -> Vec<BTreeSet<String>> {
    let actionable = |e: &Element| e.clickable || e.long_clickable || e.editable || e.scrollable;
    let band = (ex.height / 16).max(1);
    (0..ex.elements.len())
        .map(|i| {
            let e = &ex.elements[i];
            let mut out = BTreeSet::new();
            if !(e.clickable || e.long_clickable) {
                return out;
            }
            for (o, t) in ex.elements[i + 1..].iter().zip(&el_tokens[i + 1..]).take(4) {
                if actionable(o) {
                    break;
                }
                if (o.y - e.y).abs() <= band {
                    out.extend(t.iter().cloned());
                }
            }
            out
        })
        .collect()
}

fn bucket(seed: u64, s: &str, n: usize) -> usize {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ seed;
    for b in s.as_bytes() {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    (h % n as u64) as usize
}

fn bag(out: &mut [f32], seed: u64, words: &BTreeSet<String>) {
    if words.is_empty() {
        return;
    }
    let w = 1.0 / (words.len() as f32).sqrt();
    for t in words {
        out[bucket(seed, t, out.len())] += w;
    }
}

fn b(v: bool) -> f32 {
    f32::from(u8::from(v))
}

/// Turns a step into candidates and features.
// h (history length), l (prior length), f (a feature row) read like the doc's symbols.
#[allow(clippy::many_single_char_names)]
pub fn featurize(ex: &Example) -> Featurized {
    let goal = tokens(&ex.goal);
    let goal_quoted: Vec<String> = quoted(&ex.goal).into_iter().map(str::to_string).collect();
    let hist: Vec<Said> = ex.history.iter().map(|h| said(h)).collect();
    let h = hist.len();
    let steps: Vec<Said> = ex
        .prior
        .as_ref()
        .map(|p| p.steps.iter().map(|s| said(s)).collect())
        .unwrap_or_default();
    let l = steps.len();
    let labels: Vec<String> = ex.elements.iter().map(|e| norm(&e.label)).collect();
    let el_tokens: Vec<BTreeSet<String>> = ex.elements.iter().map(|e| tokens(&e.label)).collect();
    let grounded = |s: &Said| !s.label.is_empty() && labels.contains(&s.label);
    // The words shown on each element, and whether a step's control is on the screen
    // by them (all of an actionable element's shown words are in the step's label):
    // what still finds a row whose resource id, its listed name, changed. An element
    // that shows no words of its own reads its label.
    let caps = captions(ex, &el_tokens);
    let vis: Vec<BTreeSet<String>> = caps
        .iter()
        .zip(&el_tokens)
        .map(|(c, own)| if c.is_empty() { own } else { c }.clone())
        .collect();
    let shows = |i: usize, s: &Said| {
        let e = &ex.elements[i];
        (e.clickable || e.long_clickable)
            && !vis[i].is_empty()
            && coverage(&vis[i], &s.tokens) >= 1.0
    };
    let seen = |s: &Said| (0..ex.elements.len()).any(|i| shows(i, s));
    let step_seen: Vec<bool> = steps.iter().map(seen).collect();

    // Context.
    let mut ctx = vec![0.0f32; CTX_DIM];
    if let Some(p) = &ex.prior {
        let pg = tokens(&p.goal);
        ctx[0] = 1.0;
        ctx[1] = jaccard(&goal, &pg);
        ctx[2] = b(norm(&p.goal) == norm(&ex.goal));
        ctx[3] = coverage(&pg, &goal);
        ctx[4] = coverage(&goal, &pg);
        ctx[6] = l as f32 / 10.0;
        ctx[7] = b(h >= l);
        let m = h.min(l);
        ctx[8] = if m == 0 {
            1.0
        } else {
            (0..m).filter(|&i| hist[i].label == steps[i].label).count() as f32 / m as f32
        };
        ctx[9] = if h == 0 {
            1.0
        } else {
            hist.iter()
                .filter(|x| steps.iter().any(|s| s.label == x.label))
                .count() as f32
                / h as f32
        };
        if l > 0 {
            ctx[10] = steps.iter().filter(|s| grounded(s)).count() as f32 / l as f32;
            let in_hist = |s: &Said| hist.iter().any(|x| x.label == s.label);
            ctx[16] =
                steps.iter().filter(|s| !grounded(s) && !in_hist(s)).count() as f32 / l as f32;
            ctx[17] = steps.iter().filter(|s| in_hist(s)).count() as f32 / l as f32;
            let all: BTreeSet<String> = steps.iter().flat_map(|s| s.tokens.clone()).collect();
            ctx[14] = coverage(&goal, &steps[l - 1].tokens);
            ctx[15] = coverage(&goal, &all);
            ctx[35] = step_seen.iter().filter(|x| **x).count() as f32 / l as f32;
        }
        if let Some(next) = steps.get(h) {
            ctx[34] = b(step_seen[h]);
            ctx[11] = b(grounded(next));
            ctx[12] = el_tokens
                .iter()
                .map(|t| jaccard(t, &next.tokens))
                .fold(0.0, f32::max);
            ctx[18 + next.kind.unwrap_or(KINDS)] = 1.0;
        } else {
            ctx[18 + KIND_STOP] = 1.0;
        }
        ctx[13] = b(steps.get(h + 1).is_some_and(grounded));
        ctx[25] = b(h > 0
            && steps
                .get(h - 1)
                .is_some_and(|s| s.label == hist[h - 1].label));
        let off = CTX_NUM;
        let words: BTreeSet<String> = p.steps.iter().flat_map(|s| tokens(s)).collect();
        bag(&mut ctx[off..off + BAG], 1, &words);
        if let Some(next) = p.steps.get(h) {
            bag(&mut ctx[off + BAG..off + 2 * BAG], 2, &tokens(next));
        }
    }
    ctx[5] = h as f32 / 10.0;
    // The screen against the goal and the last action, with or without a prior: what
    // tells a finished task (stop) from one under way.
    let best = |keep: &dyn Fn(&Element) -> bool| {
        ex.elements
            .iter()
            .zip(&el_tokens)
            .filter(|(e, _)| keep(e))
            .map(|(_, t)| coverage(&goal, t))
            .fold(0.0, f32::max)
    };
    ctx[26] = best(&|_| true);
    ctx[27] = best(&|e| !e.clickable);
    ctx[28] = best(&|e| e.clickable);
    let screen_words: BTreeSet<String> = el_tokens.iter().flatten().cloned().collect();
    ctx[29] = coverage(&goal, &screen_words);
    if let Some(last) = hist.last() {
        ctx[30] = coverage(&goal, &last.tokens);
        ctx[31] = coverage(&last.tokens, &goal);
        ctx[32] = b(!last.label.is_empty() && labels.contains(&last.label));
    }
    ctx[33] = (ex.elements.len() as f32 / 50.0).min(2.0);
    bag(&mut ctx[CTX_NUM + 2 * BAG..], 3, &goal);

    // Candidates.
    let mut texts: Vec<String> = goal_quoted.clone();
    for s in &steps {
        if let Some(t) = &s.typed {
            if !texts.contains(t) {
                texts.push(t.clone());
            }
        }
    }
    let mut candidates = Vec::new();
    for (i, e) in ex.elements.iter().enumerate() {
        if e.clickable || !e.editable {
            candidates.push(Candidate::Tap(i));
        }
        if e.long_clickable {
            candidates.push(Candidate::LongPress(i));
        }
        if e.editable {
            for t in &texts {
                candidates.push(Candidate::Type(i, t.clone()));
            }
        }
        if e.scrollable {
            for d in Dir::ALL {
                candidates.push(Candidate::SwipeOn(i, d));
            }
        }
    }
    for d in Dir::ALL {
        candidates.push(Candidate::Swipe(d));
    }
    candidates.push(Candidate::Back);
    candidates.push(Candidate::Stop);

    let step_rows = step_features(ex, &goal, &hist, &steps, &labels, &el_tokens, &step_seen);

    let n_el = ex.elements.len().max(1) as f32;
    let mut cand = vec![0.0f32; candidates.len() * CAND_DIM];
    for (r, c) in candidates.iter().enumerate() {
        let f = &mut cand[r * CAND_DIM..(r + 1) * CAND_DIM];
        let kind = c.kind();
        f[kind] = 1.0;
        if let Some(d) = c.dir() {
            f[KINDS + d.index()] = 1.0;
        }
        // 10..: element features.
        if let Some(i) = c.element() {
            let e: &Element = &ex.elements[i];
            let et = &el_tokens[i];
            let lab = &labels[i];
            f[10] = 1.0;
            f[11] = b(e.clickable);
            f[12] = b(e.long_clickable);
            f[13] = b(e.scrollable);
            f[14] = b(e.editable);
            f[15] = b(e.checked);
            f[16] = b(e.selected);
            f[17] = b(!lab.is_empty());
            f[18] = jaccard(et, &goal);
            f[19] = coverage(et, &goal);
            f[20] = coverage(&goal, et);
            f[21] = b(goal_quoted
                .iter()
                .any(|q| norm(q) == *lab && !lab.is_empty()));
            let step_eq = |j: usize| {
                steps
                    .get(j)
                    .is_some_and(|s| !s.label.is_empty() && s.label == *lab)
            };
            let verb_ok = |j: usize| {
                steps.get(j).is_some_and(|s| {
                    s.kind == Some(kind) && (c.dir().is_none() || s.dir == c.dir())
                })
            };
            f[22] = b(step_eq(h));
            f[23] = steps.get(h).map_or(0.0, |s| jaccard(et, &s.tokens));
            f[24] = b(verb_ok(h));
            f[25] = b(step_eq(h) && verb_ok(h));
            f[26] = b(step_eq(h + 1));
            f[27] = b(step_eq(h + 1) && verb_ok(h + 1));
            f[28] = b(h > 0 && step_eq(h - 1));
            if let Some(j) = (h..l).find(|&j| step_eq(j)) {
                f[29] = 1.0;
                f[30] = (j - h) as f32 / 5.0;
                f[31] = b(verb_ok(j));
            }
            f[32] = b((0..l).any(step_eq));
            let used = hist.iter().filter(|x| x.label == *lab).count();
            f[33] = (used as f32 / 3.0).min(1.0);
            f[34] = b(hist.last().is_some_and(|x| x.label == *lab));
            if let Candidate::Type(_, t) = c {
                f[35] = b(goal_quoted.contains(t));
                f[36] = b(steps.iter().any(|s| s.typed.as_ref() == Some(t)));
            }
            if ex.height > 0 && ex.width > 0 {
                f[37] = e.y as f32 / ex.height as f32;
                f[38] = e.x as f32 / ex.width as f32;
            }
            f[39] = i as f32 / n_el;
            // 40..: the same against the words shown on the element.
            let v = &vis[i];
            f[40] = b(!caps[i].is_empty());
            f[41] = coverage(v, &goal);
            f[42] = coverage(&goal, v);
            if let Some(s) = steps.get(h) {
                f[43] = b(shows(i, s));
                f[44] = jaccard(v, &s.tokens);
            }
            f[45] = b(steps.get(h + 1).is_some_and(|s| shows(i, s)));
            if let Some(j) = (h..l).find(|&j| shows(i, &steps[j])) {
                f[46] = 1.0 - (j - h) as f32 / 5.0;
            }
            f[47] = b((0..h.min(l)).any(|j| shows(i, &steps[j])));
            let off = CAND_NUM;
            bag(&mut f[off..off + LABEL_BAG], 4, et);
            let cls: BTreeSet<String> = std::iter::once(e.class.to_lowercase()).collect();
            bag(
                &mut f[off + LABEL_BAG..off + LABEL_BAG + CLASS_BAG],
                5,
                &cls,
            );
        } else {
            // Screen-wide actions: verb agreement with the prior's next step.
            f[24] = b(steps
                .get(h)
                .is_some_and(|s| s.kind == Some(kind) && (c.dir().is_none() || s.dir == c.dir())));
            f[31] = b(steps.get(h + 1).is_some_and(|s| s.kind == Some(kind)));
        }
        let off = CAND_NUM + LABEL_BAG + CLASS_BAG;
        let cross: BTreeSet<String> = goal.iter().map(|t| format!("{kind}:{t}")).collect();
        bag(&mut f[off..], 6, &cross);
    }
    Featurized {
        candidates,
        cand,
        ctx,
        steps: step_rows,
    }
}

/// One row per prior step: where it stands against the history (done, next, ahead),
/// whether its control is on the screen or in the history, how its words meet the
/// task's goal and the prior's, its verb, and a bag of its words. What the trust head
/// reads to say which steps still hold; nothing here names an operator.
fn step_features(
    ex: &Example,
    goal: &BTreeSet<String>,
    hist: &[Said],
    steps: &[Said],
    labels: &[String],
    el_tokens: &[BTreeSet<String>],
    seen: &[bool],
) -> Vec<f32> {
    let Some(p) = &ex.prior else {
        return Vec::new();
    };
    let (h, l) = (hist.len(), steps.len());
    let pg = tokens(&p.goal);
    let mut out = vec![0.0f32; l * STEP_DIM];
    for (j, s) in steps.iter().enumerate() {
        let f = &mut out[j * STEP_DIM..(j + 1) * STEP_DIM];
        let on_screen = !s.label.is_empty() && labels.contains(&s.label);
        f[0] = 1.0;
        f[1] = b(on_screen);
        f[2] = el_tokens
            .iter()
            .map(|t| jaccard(t, &s.tokens))
            .fold(0.0, f32::max);
        f[3] = b(!s.label.is_empty() && hist.iter().any(|x| x.label == s.label));
        f[4] = b(j < h);
        f[5] = b(j == h);
        f[6] = b(j > h);
        f[7] = ((j as f32 - h as f32) / 5.0).clamp(-1.0, 1.0);
        f[8] = b(hist.get(j).is_some_and(|x| x.label == s.label));
        f[9] = coverage(goal, &s.tokens);
        f[10] = jaccard(&s.tokens, goal);
        f[11] = b(j + 1 == l);
        f[12] = j as f32 / l as f32;
        f[13 + s.kind.unwrap_or(KINDS)] = 1.0;
        f[20] = b(s.label.is_empty());
        f[21] = b(j > 0 && steps[j - 1].label == s.label);
        f[22] = steps
            .iter()
            .enumerate()
            .filter(|(k, o)| *k != j && o.label == s.label)
            .count() as f32
            / l as f32;
        f[23] = coverage(&s.tokens, &pg);
        f[24] = coverage(&pg, &s.tokens);
        f[25] = b(hist.get(j).is_some_and(|x| x.kind == s.kind));
        f[26] = b(seen.get(j).copied().unwrap_or(false));
        let words = p.steps.get(j).map(|t| tokens(t)).unwrap_or_default();
        bag(&mut f[STEP_NUM..], 7, &words);
    }
    out
}

/// Indices of the candidates that carry out `tool` (the matcher's sense: a tap on the
/// element whose centre is the point, a swipe in the same direction, the same text);
/// empty when no candidate does.
pub fn positives(ex: &Example, candidates: &[Candidate], tool: &ToolAction) -> Vec<usize> {
    let at = |i: usize, p: [i32; 2]| ex.elements[i].x == p[0] && ex.elements[i].y == p[1];
    let mut out: Vec<usize> = Vec::new();
    match tool {
        ToolAction::Click { coordinate } => {
            out.extend(
                (0..candidates.len())
                    .filter(|&k| matches!(candidates[k], Candidate::Tap(i) if at(i, *coordinate))),
            );
        }
        ToolAction::LongPress { coordinate, .. } => {
            out.extend((0..candidates.len()).filter(
                |&k| matches!(candidates[k], Candidate::LongPress(i) if at(i, *coordinate)),
            ));
        }
        ToolAction::Type { text } => {
            let t = sage_eval::normalize_text(text);
            out.extend((0..candidates.len()).filter(|&k| {
                matches!(&candidates[k], Candidate::Type(_, x) if sage_eval::normalize_text(x) == t)
            }));
        }
        ToolAction::Swipe {
            coordinate,
            coordinate2,
        } => {
            let d = Dir::of(*coordinate, *coordinate2);
            let same: Vec<usize> = (0..candidates.len())
                .filter(|&k| candidates[k].dir().is_some() && candidates[k].dir() == d)
                .collect();
            let exact: Vec<usize> = same
                .iter()
                .copied()
                .filter(
                    |&k| matches!(candidates[k], Candidate::SwipeOn(i, _) if at(i, *coordinate)),
                )
                .collect();
            out = if exact.is_empty() { same } else { exact };
        }
        ToolAction::SystemButton { button } if button.eq_ignore_ascii_case("back") => {
            out.extend((0..candidates.len()).filter(|&k| candidates[k] == Candidate::Back));
        }
        ToolAction::Terminate { .. } => {
            out.extend((0..candidates.len()).filter(|&k| candidates[k] == Candidate::Stop));
        }
        _ => {}
    }
    out
}
