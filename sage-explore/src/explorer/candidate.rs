//! Candidate actions of a screen and control-level dedup keys.

use sage_graph::{Action, Node, Point, Region, Screen, Target};
use serde::{Deserialize, Serialize};

use super::region::RegionMap;

/// One action the explorer may try on a screen.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Candidate {
    /// The action, with its target as observed when the candidate was made.
    pub action: Action,
    /// Region of the target control.
    pub region: Region,
    /// Budget group inside the region (see [`RegionMap::groups`]).
    pub group: u32,
    /// Control-level dedup key: kind, normalised bounds and semantic signature.
    pub key: String,
    /// Whether it was tried (or found equivalent to a tried control).
    #[serde(default)]
    pub tried: bool,
    /// Order inside its region: 0 plain taps, 1 toggles, text entry and long presses,
    /// 2 scrolls.
    #[serde(default)]
    pub order: u8,
    /// Times it was performed.
    #[serde(default)]
    pub attempts: u8,
}

/// FNV-1a 64: a tiny hash that is identical across runs, machines and builds (state
/// keys and shapes are stored in checkpoints).
pub(crate) fn fnv1a(s: &str) -> u64 {
    fnv1a_more(FNV1A_START, s)
}

/// The FNV-1a 64 offset basis: [`fnv1a_more`] from it over parts is [`fnv1a`] of their
/// concatenation.
pub(crate) const FNV1A_START: u64 = 0xcbf2_9ce4_8422_2325;

/// FNV-1a 64 of `s` continued from the hash `h` of what came before.
pub(crate) fn fnv1a_more(mut h: u64, s: &str) -> u64 {
    for b in s.as_bytes() {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Text typed into edit fields by explorers.
pub const SAMPLE_TEXT: &str = "sage";

/// Whether a node is a toggle (switch, checkbox, radio button): its text shows its state.
pub fn toggle(node: &Node) -> bool {
    node.flags.checkable
        || [
            "Switch",
            "CheckBox",
            "ToggleButton",
            "RadioButton",
            "SwitchCompat",
            "SwitchMaterial",
        ]
        .iter()
        .any(|c| node.class.ends_with(c))
}

/// Whether node `i` is a settings row that holds a toggle: a clickable container whose
/// descendants (at most three levels down) include a switch or checkbox and no other
/// clickable control. Tapping the row flips the toggle, as tapping the switch does.
pub fn toggle_row(screen: &Screen, i: usize) -> bool {
    let mut has_toggle = false;
    for n in &screen.nodes {
        let mut p = n.parent;
        let mut depth = 0;
        while let Some(pi) = p {
            depth += 1;
            if pi as usize == i {
                break;
            }
            if depth >= 3 {
                p = None;
                break;
            }
            p = screen.nodes.get(pi as usize).and_then(|x| x.parent);
        }
        if p.is_none() {
            continue;
        }
        if toggle(n) {
            has_toggle = true;
        } else if n.flags.clickable {
            return false;
        }
    }
    has_toggle
}

/// The semantic signature of a control: short class, short resource-id and a label with
/// digits folded (`Item 12` and `Item 13` share `item ##`), lowercased and capped. The
/// text of edit fields and toggles is left out: it is what was typed, or ON/OFF.
pub fn semantic_signature(node: &Node) -> String {
    let class = node.class.rsplit('.').next().unwrap_or(&node.class);
    let rid = node.resource_id.rsplit('/').next().unwrap_or("");
    let raw = if editable(node) || toggle(node) {
        sage_graph::label_of("", &node.content_desc, &node.resource_id, &node.class)
    } else {
        node.label()
    };
    let label: String = raw
        .chars()
        .map(|c| if c.is_numeric() { '#' } else { c })
        .flat_map(char::to_lowercase)
        .take(40)
        .collect();
    format!("{class}|{rid}|{label}")
}

/// Bounds normalised to a 20 x 20 grid of the screen, so that the same control on
/// screens of slightly different layout (a banner above, a scrolled list) keys alike.
pub fn normalised_bounds(node: &Node, size: (u32, u32)) -> [i32; 4] {
    let (w, h) = (size.0.max(1) as i64, size.1.max(1) as i64);
    let q = |v: i32, d: i64| ((i64::from(v) * 20) / d).clamp(-1, 21) as i32;
    let b = node.bounds;
    [q(b.left, w), q(b.top, h), q(b.right, w), q(b.bottom, h)]
}

/// The control-level dedup key of `kind` on `node`.
pub fn control_key(kind: &str, node: &Node, size: (u32, u32)) -> String {
    let nb = normalised_bounds(node, size);
    format!(
        "{kind}@{},{},{},{}|{}",
        nb[0],
        nb[1],
        nb[2],
        nb[3],
        semantic_signature(node)
    )
}

/// Whether a node can receive input: enabled, not reported invisible, non-empty bounds.
pub fn actionable(node: &Node) -> bool {
    node.flags.enabled && node.flags.visible_to_user != Some(false) && node.bounds.area() > 0
}

/// Whether a node is a text field.
pub fn editable(node: &Node) -> bool {
    node.class.ends_with("EditText") || node.class.ends_with("AutoCompleteTextView")
}

/// A swipe that scrolls `node`'s content in `dir` ("up" reveals what is below).
pub fn scroll_action(screen: &Screen, node: &Node, finger_up: bool) -> Action {
    let b = node.bounds;
    let cx = b.left + b.width() / 2;
    let (y1, y2) = (b.top + b.height() * 3 / 4, b.top + b.height() / 4);
    let (from, to) = if finger_up { (y1, y2) } else { (y2, y1) };
    Action::Swipe {
        from: Point { x: cx, y: from },
        to: Point { x: cx, y: to },
        target: Some(Target::of(screen, node)),
    }
}

/// Builds the SAGE candidates of a screen: taps on clickable (and checkable) controls,
/// text entry on edit fields, long presses on long-clickable controls, and one upward
/// scroll per scrolling container. Controls with the same key are kept once, and a
/// clickable without text or description nested in a clickable parent (a switch
/// widget inside its row) is left to the parent.
///
/// Inside a region, plain taps come first, then toggles (and rows holding one,
/// [`toggle_row`]), text entry and long presses
/// ([`Candidate::order`] 1), then scrolls (2): they rarely open a screen. A scroll of a
/// list whose items are homogeneous shares the items' budget group.
pub fn sage_candidates(screen: &Screen, regions: &RegionMap, size: (u32, u32)) -> Vec<Candidate> {
    let mut out: Vec<Candidate> = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    let mut push = |out: &mut Vec<Candidate>,
                    action: Action,
                    region: (Region, u32),
                    order: u8,
                    kind: &str,
                    node: &Node| {
        let key = control_key(kind, node, size);
        if seen.insert(key.clone()) {
            out.push(Candidate {
                action,
                region: region.0,
                group: region.1,
                key,
                tried: false,
                order,
                attempts: 0,
            });
        }
    };
    let covered = |node: &Node| {
        let unlabelled = node.text.trim().is_empty() && node.content_desc.trim().is_empty();
        if !unlabelled && !toggle(node) {
            return false;
        }
        let mut p = node.parent;
        for _ in 0..3 {
            let Some(pi) = p else { return false };
            let Some(pn) = screen.nodes.get(pi as usize) else {
                return false;
            };
            if pn.flags.clickable {
                return true;
            }
            p = pn.parent;
        }
        false
    };
    for (i, node) in screen.nodes.iter().enumerate() {
        if !actionable(node) {
            continue;
        }
        let here = (regions.region(i), regions.group(i));
        let toggle = toggle(node);
        if editable(node) {
            let action = Action::TypeText {
                target: Target::of(screen, node),
                text: SAMPLE_TEXT.to_string(),
            };
            push(&mut out, action, here, 1, "type", node);
        } else if (node.flags.clickable || node.flags.checkable) && !covered(node) {
            let action = Action::Tap {
                target: Target::of(screen, node),
            };
            let order = u8::from(toggle || toggle_row(screen, i));
            push(&mut out, action, here, order, "tap", node);
        }
        if node.flags.long_clickable && !node.flags.clickable {
            let action = Action::LongPress {
                target: Target::of(screen, node),
            };
            push(&mut out, action, here, 1, "long", node);
        }
        if node.flags.scrollable {
            // The list's items carry the group of their container (index + 1).
            let item_group = i as u32 + 1;
            let homogeneous = regions
                .regions
                .iter()
                .zip(&regions.groups)
                .any(|(r, g)| *r == Region::Homogeneous && *g == item_group);
            let region = if homogeneous {
                (Region::Homogeneous, item_group)
            } else {
                here
            };
            push(
                &mut out,
                scroll_action(screen, node, true),
                region,
                2,
                "scroll",
                node,
            );
        }
    }
    out
}

/// Finds, in the current observation, the node an earlier `target` points at: the same
/// control path and label, else the same control path nearest to the old bounds.
pub fn resolve<'s>(screen: &'s Screen, target: &Target) -> Option<&'s Node> {
    let paths = screen.control_path_ids();
    let label = target.label();
    let mut best: Option<(&Node, i64)> = None;
    for (n, p) in screen.nodes.iter().zip(paths.iter()) {
        if *p != target.path {
            continue;
        }
        let c = n.bounds.center();
        let t = target.bounds.center();
        let mut d = i64::from((c.x - t.x).abs()) + i64::from((c.y - t.y).abs());
        if n.label() != label {
            d += 1_000_000;
        }
        if best.is_none_or(|(_, bd)| d < bd) {
            best = Some((n, d));
        }
    }
    best.map(|(n, _)| n)
}

/// `action` re-aimed at the current position of its target in `screen` (content moves
/// between visits); unchanged when the target is not found or the action has none.
pub fn reaim(screen: &Screen, action: &Action) -> Action {
    let Some(t) = action.target() else {
        return action.clone();
    };
    let Some(node) = resolve(screen, t) else {
        return action.clone();
    };
    let target = Target::of(screen, node);
    match action {
        Action::Tap { .. } => Action::Tap { target },
        Action::LongPress { .. } => Action::LongPress { target },
        Action::TypeText { text, .. } => Action::TypeText {
            target,
            text: text.clone(),
        },
        Action::Swipe { from, to, .. } => scroll_action(screen, node, to.y < from.y),
        other => other.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::explorer::region::{HeuristicAnnotator, RegionAnnotator};

    const XML: &str = r#"<hierarchy rotation="0"><node class="android.widget.FrameLayout" package="com.x" bounds="[0,0][1080,1920]"><node class="android.widget.Button" resource-id="com.x:id/ok" text="Item 12" clickable="true" package="com.x" bounds="[10,300][200,400]"/><node class="android.widget.Button" resource-id="com.x:id/ok" text="Item 12" clickable="true" package="com.x" bounds="[12,302][202,402]"/><node class="android.widget.EditText" resource-id="com.x:id/q" text="" clickable="true" package="com.x" bounds="[10,500][1000,600]"/><node class="android.widget.Button" text="Off" clickable="true" enabled="false" package="com.x" bounds="[10,700][200,800]"/></node></hierarchy>"#;

    #[test]
    fn equivalent_controls_once_disabled_never() {
        let s = Screen::parse(XML, "<t>").unwrap();
        let m = HeuristicAnnotator.annotate(&s, (1080, 1920));
        let c = sage_candidates(&s, &m, (1080, 1920));
        assert_eq!(c.len(), 2, "{c:#?}");
        assert!(matches!(c[0].action, Action::Tap { .. }));
        assert!(matches!(c[1].action, Action::TypeText { .. }));
    }

    #[test]
    fn signature_folds_digits() {
        let s = Screen::parse(XML, "<t>").unwrap();
        assert_eq!(semantic_signature(&s.nodes[1]), "Button|ok|item ##");
    }

    #[test]
    fn reaim_follows_moved_control() {
        let s = Screen::parse(XML, "<t>").unwrap();
        let a = Action::Tap {
            target: Target::of(&s, &s.nodes[3]),
        };
        let moved = Screen::parse(
            &XML.replace("[10,500][1000,600]", "[10,900][1000,1000]"),
            "<t>",
        )
        .unwrap();
        let b = reaim(&moved, &a);
        assert_eq!(b.point().unwrap().y, 950);
    }
}
