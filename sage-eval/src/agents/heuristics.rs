//! The symbolic reading of screens, goals, histories and prior steps that the reference
//! agents share. Everything here sees only what a model would see.

use std::collections::BTreeSet;

use sage_graph::{Bounds, Screen};
use sage_prior::lexicon;

/// Words that carry no information about which control to use.
const STOPWORDS: &[&str] = &[
    "a", "an", "the", "to", "of", "in", "on", "at", "for", "from", "and", "or", "via", "with",
    "into", "open", "tap", "use", "screen", "page", "i", "want", "please", "help", "me", "my",
    "then", "is", "it", "this", "that", "be", "by", "opens", "updates", "long", "press", "swipe",
    "type", "up", "down", "left", "right",
];

/// Lower-cased content words of `s` with synonyms folded (lexicon canonical forms) and
/// stop words removed.
pub(crate) fn tokens(s: &str) -> BTreeSet<String> {
    let folded = lexicon::normalize(s);
    folded
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(str::to_lowercase)
        .filter(|w| !STOPWORDS.contains(&w.as_str()))
        .map(|w| stem(&w))
        .collect()
}

fn stem(w: &str) -> String {
    if w.len() > 3 && w.ends_with('s') && !w.ends_with("ss") {
        w[..w.len() - 1].to_string()
    } else {
        w.to_string()
    }
}

/// Phrasings that frame a goal without changing it (the rephraser adds them).
const GOAL_FRAMES: &[&str] = &["i want to ", "please ", "try to ", "help me ", "i need to "];

/// The object of a goal: its content words before the first `via` / `in` / `on` /
/// `from` / `into` (`Open Notifications via "x" in Settings` -> {notification}).
pub(crate) fn goal_head(goal: &str) -> BTreeSet<String> {
    let mut g = goal.trim().to_lowercase();
    for f in GOAL_FRAMES {
        if let Some(rest) = g.strip_prefix(f) {
            g = rest.to_string();
        }
    }
    let cut = [
        " via ",
        " in ",
        " on ",
        " from ",
        " into ",
        " through ",
        " using ",
    ]
    .iter()
    .filter_map(|p| g.find(p))
    .min()
    .unwrap_or(g.len());
    tokens(&g[..cut])
}

/// Label equality after folding synonyms, case and punctuation.
pub(crate) fn label_key(s: &str) -> String {
    let folded = lexicon::normalize(s);
    folded
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(|w| stem(&w.to_lowercase()))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Share of `of`'s tokens found in `within` (0 when `of` is empty).
pub(crate) fn coverage(of: &BTreeSet<String>, within: &BTreeSet<String>) -> f64 {
    if of.is_empty() {
        return 0.0;
    }
    of.intersection(within).count() as f64 / of.len() as f64
}

/// Jaccard similarity of two token sets (0 when both are empty).
pub(crate) fn jaccard(a: &BTreeSet<String>, b: &BTreeSet<String>) -> f64 {
    let union = a.union(b).count();
    if union == 0 {
        return 0.0;
    }
    a.intersection(b).count() as f64 / union as f64
}

/// A control an agent can act on.
#[derive(Clone, Debug)]
pub(crate) struct Control {
    pub label: String,
    pub key: String,
    pub tokens: BTreeSet<String>,
    pub bounds: Bounds,
    pub editable: bool,
    pub scrollable: bool,
    /// Selected (the tab or item already shown).
    pub selected: bool,
}

/// The actionable controls of a screen: clickable, long-clickable, checkable, editable
/// or scrollable visible nodes, labelled by their own text or, failing that, the text of
/// their descendants.
pub(crate) fn controls(screen: &Screen) -> Vec<Control> {
    let mut out = Vec::new();
    for (i, n) in screen.nodes.iter().enumerate() {
        let f = &n.flags;
        let editable = n.class.ends_with("EditText");
        let actionable = f.clickable || f.long_clickable || f.checkable || editable || f.scrollable;
        if !actionable || n.bounds.area() <= 0 || f.visible_to_user == Some(false) || !f.enabled {
            continue;
        }
        let mut label = n.label();
        let own = !n.text.trim().is_empty() || !n.content_desc.trim().is_empty();
        if !own {
            let texts = descendant_texts(screen, i);
            if !texts.is_empty() {
                label = texts.join(" ");
            }
        }
        out.push(Control {
            key: label_key(&label),
            tokens: tokens(&label),
            label,
            bounds: n.bounds,
            editable,
            scrollable: f.scrollable,
            selected: f.selected,
        });
    }
    out
}

fn descendant_texts(screen: &Screen, root: usize) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack: Vec<u32> = screen.nodes[root].children.iter().rev().copied().collect();
    while let Some(k) = stack.pop() {
        let Some(n) = screen.nodes.get(k as usize) else {
            continue;
        };
        let t = if n.text.trim().is_empty() {
            n.content_desc.trim()
        } else {
            n.text.trim()
        };
        if !t.is_empty() && out.len() < 4 {
            out.push(t.to_string());
        }
        stack.extend(n.children.iter().rev().copied());
    }
    out
}

/// How likely a control is to lead towards a goal that nothing on screen names, by
/// what most apps do (an agent's general knowledge, not this app's): settings first,
/// then the profile / account hub, then a menu or drawer. 0 for anything else, and for
/// controls that close or go back.
pub(crate) fn hub_rank(c: &Control) -> u8 {
    let words: Vec<&str> = c.key.split(' ').collect();
    let has = |w: &str| words.contains(&w);
    if has("close") || has("back") || has("up") || has("cancel") {
        0
    } else if has("setting") || c.key.contains("设置") {
        3
    } else if has("profile") || c.key.contains("我的") {
        2
    } else {
        u8::from(has("menu") || has("more") || has("drawer"))
    }
}

/// What a prior step (or a history entry) asks for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) enum Intent {
    /// Tap the labelled control.
    Tap(String),
    /// Long-press it.
    LongPress(String),
    /// Swipe in a direction (`up`, `down`, `left`, `right`), on a control when named.
    Swipe(String, Option<String>),
    /// Type text, into a control when named.
    Type(String, Option<String>),
    /// Press a system button (`Back`, `Home`, `Enter`).
    Button(String),
    /// Open an app.
    Launch(String),
    /// End the task.
    Stop,
}

impl Intent {
    /// The control label it aims at, if any.
    pub(crate) fn label(&self) -> Option<&str> {
        match self {
            Intent::Tap(l) | Intent::LongPress(l) => Some(l),
            Intent::Swipe(_, l) | Intent::Type(_, l) => l.as_deref(),
            _ => None,
        }
    }

    /// Whether two intents name the same action (labels compared by [`label_key`]; taps
    /// also by the word overlap that [`find`] grounds a label with, so a step whose
    /// control was renamed is recognised as done once its grounded control was tapped).
    pub(crate) fn same_as(&self, other: &Intent) -> bool {
        let k = |s: &str| label_key(s);
        match (self, other) {
            (Intent::Tap(a), Intent::Tap(b)) | (Intent::LongPress(a), Intent::LongPress(b)) => {
                k(a) == k(b) || (!k(a).is_empty() && jaccard(&tokens(a), &tokens(b)) >= 0.5)
            }
            (Intent::Swipe(d1, a), Intent::Swipe(d2, b)) => {
                d1 == d2 && a.as_deref().map(k) == b.as_deref().map(k)
            }
            (Intent::Type(t1, _), Intent::Type(t2, _)) => k(t1) == k(t2),
            (Intent::Button(a), Intent::Button(b)) | (Intent::Launch(a), Intent::Launch(b)) => {
                a.eq_ignore_ascii_case(b)
            }
            (Intent::Stop, Intent::Stop) => true,
            _ => false,
        }
    }
}

/// The quoted strings of `s`, in order.
fn quoted(s: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut parts = s.split('"');
    parts.next();
    while let (Some(inside), _) = (parts.next(), parts.next()) {
        out.push(inside.to_string());
    }
    out
}

/// Reads the action of a prior step (`On the X screen; tap "Y"; the Z screen opens`,
/// possibly reworded) or of a history entry (`tap "Y"`).
pub(crate) fn intent_of(text: &str) -> Option<Intent> {
    let folded = lexicon::normalize(text);
    // The action part: the `;`-separated segment that starts with a verb.
    let segments: Vec<&str> = folded.split(';').map(str::trim).collect();
    let act = segments
        .iter()
        .find(|s| starts_with_verb(s))
        .copied()
        .or_else(|| segments.first().copied())?;
    let lower = act.to_lowercase();
    let q = quoted(act);
    let first = q.first().cloned();
    if lower.starts_with("long-press") {
        return first.map(Intent::LongPress);
    }
    // `press` folds to `tap`: `press Back` reads `tap back`.
    for (word, button) in [("back", "Back"), ("home", "Home"), ("enter", "Enter")] {
        if first.is_none()
            && (lower == format!("tap {word}") || lower == format!("press {word}") || lower == word)
        {
            return Some(Intent::Button(button.into()));
        }
    }
    if lower.starts_with("tap") {
        return first.map(Intent::Tap);
    }
    if lower.starts_with("swipe") {
        let dir = ["up", "down", "left", "right"]
            .into_iter()
            .find(|d| lower.split_whitespace().any(|w| w == *d))
            .unwrap_or("up");
        return Some(Intent::Swipe(dir.to_string(), first));
    }
    if lower.starts_with("type") {
        return first.map(|t| Intent::Type(t, q.get(1).cloned()));
    }
    if lower.starts_with("launch") || lower.starts_with("open ") {
        let rest = act
            .split_whitespace()
            .nth(1)
            .unwrap_or_default()
            .to_string();
        return Some(Intent::Launch(rest));
    }
    if lower.starts_with("stop") {
        return Some(Intent::Stop);
    }
    first.map(Intent::Tap)
}

fn starts_with_verb(s: &str) -> bool {
    let l = s.to_lowercase();
    [
        "tap",
        "long-press",
        "swipe",
        "type",
        "press ",
        "launch",
        "stop",
    ]
    .iter()
    .any(|v| l.starts_with(v))
}

/// The control of `controls` that `label` names: equal keys first, else the best token
/// Jaccard of at least 0.5.
pub(crate) fn find<'a>(controls: &'a [Control], label: &str) -> Option<&'a Control> {
    let key = label_key(label);
    if key.is_empty() {
        return None;
    }
    if let Some(c) = controls.iter().find(|c| c.key == key) {
        return Some(c);
    }
    let t = tokens(label);
    controls
        .iter()
        .map(|c| (jaccard(&c.tokens, &t), c))
        .filter(|(s, _)| *s >= 0.5)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, c)| c)
}

/// Whether the intent can be performed on a screen with `controls`: `None` when it
/// cannot, `Some(None)` when it can without a control (buttons), `Some(Some(c))` on `c`.
#[allow(clippy::option_option)] // the three cases above, read at two call sites only
pub(crate) fn grounded<'a>(
    controls: &'a [Control],
    intent: &Intent,
) -> Option<Option<&'a Control>> {
    match intent.label() {
        Some(l) => find(controls, l).map(Some),
        None => match intent {
            Intent::Swipe(..) => Some(controls.iter().find(|c| c.scrollable)),
            Intent::Type(..) => Some(controls.iter().find(|c| c.editable)),
            // Buttons and launches are always possible.
            _ => Some(None),
        },
    }
}

/// Alignment of the history with the prior's steps: greedily matches each history
/// entry to the next prior step that names the same action. Returns the index of the
/// first prior step after the last match, and whether the history is exactly the
/// prior's prefix.
pub(crate) fn align(history: &[String], steps: &[Option<Intent>]) -> (usize, bool) {
    let mut p = 0usize;
    let mut prefix = true;
    for (i, h) in history.iter().enumerate() {
        let Some(hi) = intent_of(h) else {
            prefix = false;
            continue;
        };
        match (p..steps.len()).find(|&j| steps[j].as_ref().is_some_and(|s| s.same_as(&hi))) {
            Some(j) => {
                if j != i {
                    prefix = false;
                }
                p = j + 1;
            }
            None => prefix = false,
        }
    }
    (p, prefix)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intents_of_prior_steps_and_history() {
        assert_eq!(
            intent_of(
                "On the Settings screen; tap \"Notifications\"; the Notifications screen opens"
            ),
            Some(Intent::Tap("notifications".into()))
        );
        // Reworded by synonyms: still a tap on the same control.
        let a =
            intent_of("On the Preferences screen; select \"Alerts\"; the Alerts screen appears");
        assert!(a.is_some_and(|a| a.same_as(&Intent::Tap("Notifications".into()))));
        assert_eq!(intent_of("press Back"), Some(Intent::Button("Back".into())));
        assert_eq!(
            intent_of("On the List screen; swipe up on \"Items\"; the List screen updates"),
            Some(Intent::Swipe("up".into(), Some("Items".into())))
        );
        assert_eq!(
            intent_of("type \"pizza\" into \"Search\""),
            Some(Intent::Type("pizza".into(), Some("search".into())))
        );
    }

    #[test]
    fn alignment_tracks_progress_and_prefix() {
        let steps: Vec<Option<Intent>> = ["tap \"A\"", "tap \"B\"", "tap \"C\""]
            .iter()
            .map(|s| intent_of(s))
            .collect();
        assert_eq!(align(&[], &steps), (0, true));
        assert_eq!(align(&["tap \"A\"".into()], &steps), (1, true));
        // B skipped (an inserted step in the prior is not in the history).
        assert_eq!(
            align(&["tap \"A\"".into(), "tap \"C\"".into()], &steps),
            (3, false)
        );
        assert_eq!(align(&["tap \"X\"".into()], &steps), (0, false));
    }

    #[test]
    fn a_step_is_done_once_the_control_it_grounds_to_was_tapped() {
        // The prior names the control by its humanised resource-id; the screen and so the
        // history show its text. Grounding finds it by word overlap, and so must alignment,
        // or the step is taken again and again on the screen it led to.
        let steps = vec![intent_of(
            "On the About screen; tap \"row open source licenses\"; the Open source licenses screen opens",
        )];
        let history = ["tap \"Open source licenses\"".to_string()];
        assert_eq!(align(&history, &steps), (1, true));
        // Labels that share too few words stay different controls.
        assert_eq!(align(&["tap \"Licenses\"".into()], &steps), (0, false));
        assert!(!Intent::Tap(String::new()).same_as(&Intent::Tap("Open".into())));
    }

    #[test]
    fn tokens_fold_synonyms_and_drop_stop_words() {
        let t = tokens("Open Preferences in the Home screen");
        assert!(t.contains("setting"));
        assert!(!t.contains("open"));
        assert_eq!(label_key("Alerts"), label_key("notifications"));
    }
}
