//! Screens parsed from `uiautomator dump` output and Appium page source.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::error::{GraphError, Result};
use crate::path::{ControlPathId, ControlPathSet, push_segment};

/// Rectangle in absolute screen pixels, `[left,top][right,bottom]` as uiautomator writes it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Bounds {
    /// Left edge.
    pub left: i32,
    /// Top edge.
    pub top: i32,
    /// Right edge (exclusive).
    pub right: i32,
    /// Bottom edge (exclusive).
    pub bottom: i32,
}

impl Bounds {
    /// A rectangle from its edges.
    pub const fn new(left: i32, top: i32, right: i32, bottom: i32) -> Self {
        Bounds {
            left,
            top,
            right,
            bottom,
        }
    }

    /// Parses `[l,t][r,b]` (spaces tolerated). `None` when malformed.
    pub fn parse(s: &str) -> Option<Self> {
        let s = s.trim();
        let s = s.strip_prefix('[')?.strip_suffix(']')?;
        let (a, b) = s.split_once("][")?;
        let (l, t) = a.split_once(',')?;
        let (r, bt) = b.split_once(',')?;
        Some(Bounds::new(
            l.trim().parse().ok()?,
            t.trim().parse().ok()?,
            r.trim().parse().ok()?,
            bt.trim().parse().ok()?,
        ))
    }

    /// Width (0 if inverted; saturates at `i32::MAX` for extreme edges from a dump).
    pub fn width(&self) -> i32 {
        self.right.saturating_sub(self.left).max(0)
    }

    /// Height (0 if inverted; saturates at `i32::MAX` for extreme edges from a dump).
    pub fn height(&self) -> i32 {
        self.bottom.saturating_sub(self.top).max(0)
    }

    /// Area in pixels.
    pub fn area(&self) -> i64 {
        i64::from(self.width()) * i64::from(self.height())
    }

    /// Centre point.
    pub fn center(&self) -> crate::action::Point {
        crate::action::Point {
            x: self.left + self.width() / 2,
            y: self.top + self.height() / 2,
        }
    }

    /// Whether `(x, y)` lies inside.
    pub fn contains(&self, x: i32, y: i32) -> bool {
        x >= self.left && x < self.right && y >= self.top && y < self.bottom
    }

    /// The uiautomator text form `[l,t][r,b]`.
    pub fn to_uiautomator(&self) -> String {
        format!(
            "[{},{}][{},{}]",
            self.left, self.top, self.right, self.bottom
        )
    }
}

/// The boolean attributes of a uiautomator node.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[allow(missing_docs)] // each field is the uiautomator attribute of the same name
pub struct NodeFlags {
    pub clickable: bool,
    pub long_clickable: bool,
    pub scrollable: bool,
    pub checkable: bool,
    pub checked: bool,
    pub enabled: bool,
    pub focusable: bool,
    pub focused: bool,
    pub selected: bool,
    pub password: bool,
    /// `visible-to-user`, when the dump has it (`None` when absent).
    pub visible_to_user: Option<bool>,
}

/// One node of a dump.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Node {
    /// Android class (the `class` attribute, or the tag name in Appium page source).
    pub class: String,
    /// `resource-id`, possibly empty.
    #[serde(default)]
    pub resource_id: String,
    /// `text`, possibly empty.
    #[serde(default)]
    pub text: String,
    /// `content-desc`, possibly empty.
    #[serde(default)]
    pub content_desc: String,
    /// `package`, possibly empty.
    #[serde(default)]
    pub package: String,
    /// `bounds`; zero when the dump has none.
    #[serde(default)]
    pub bounds: Bounds,
    /// Boolean flags.
    #[serde(default)]
    pub flags: NodeFlags,
    /// Index of the parent in [`Screen::nodes`], `None` for a window root.
    #[serde(default)]
    pub parent: Option<u32>,
    /// Indices of the children in [`Screen::nodes`], in document order.
    #[serde(default)]
    pub children: Vec<u32>,
    /// Which window (child of `<hierarchy>`) this node belongs to, from 0.
    #[serde(default)]
    pub window: u32,
    /// Depth below the window root (root = 0).
    #[serde(default)]
    pub depth: u32,
}

impl Node {
    /// A human label for the node; see [`crate::action::label_of`].
    pub fn label(&self) -> String {
        crate::action::label_of(
            &self.text,
            &self.content_desc,
            &self.resource_id,
            &self.class,
        )
    }
}

/// Appends `text` to `out` with each run of ASCII digits as one `#` ("Inbox (12)" is
/// "Inbox (#)"): counters and times do not change a text identity.
fn push_masking_digits(out: &mut String, text: &str) {
    let mut digits = false;
    for c in text.chars() {
        if c.is_ascii_digit() {
            if !digits {
                out.push('#');
            }
            digits = true;
        } else {
            digits = false;
            out.push(c);
        }
    }
}

/// Whether `class` is a container whose children scroll (their text is content).
fn is_scrolling_class(class: &str) -> bool {
    let short = class.rsplit('.').next().unwrap_or(class);
    matches!(
        short,
        "RecyclerView"
            | "ListView"
            | "GridView"
            | "ScrollView"
            | "NestedScrollView"
            | "HorizontalScrollView"
            | "ViewPager"
            | "ViewPager2"
    )
}

/// A parsed screen: every node of every window, in document order (pre-order).
///
/// Deserialising checks the tree ([`Screen::check_tree`]): a `graph.json` or checkpoint
/// edited by hand or by another tool cannot smuggle in links that would make later code
/// index out of bounds or loop.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "ScreenRecord")]
pub struct Screen {
    /// All nodes, pre-order; a node's parent always comes before it.
    pub nodes: Vec<Node>,
    /// Indices of the window roots.
    pub roots: Vec<u32>,
    /// The `rotation` attribute of `<hierarchy>` (0-3), 0 when absent.
    #[serde(default)]
    pub rotation: u8,
}

/// The serialised form of a [`Screen`], checked before it becomes one.
#[derive(Deserialize)]
struct ScreenRecord {
    nodes: Vec<Node>,
    roots: Vec<u32>,
    #[serde(default)]
    rotation: u8,
}

impl TryFrom<ScreenRecord> for Screen {
    type Error = String;

    fn try_from(r: ScreenRecord) -> std::result::Result<Self, String> {
        let s = Screen {
            nodes: r.nodes,
            roots: r.roots,
            rotation: r.rotation,
        };
        s.check_tree()?;
        Ok(s)
    }
}

/// Limits that bound the memory and time spent on one dump.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParseLimits {
    /// Largest accepted input, in bytes.
    pub max_bytes: usize,
    /// Deepest accepted nesting of elements.
    pub max_depth: u32,
    /// Most accepted nodes.
    pub max_nodes: u32,
    /// Most attributes on one element.
    pub max_attributes: usize,
}

impl Default for ParseLimits {
    fn default() -> Self {
        ParseLimits {
            max_bytes: 64 * 1024 * 1024,
            max_depth: 512,
            max_nodes: 200_000,
            max_attributes: 64,
        }
    }
}

const IDLE_ERROR: &str = "ERROR: could not get idle state";

impl Screen {
    /// Parses uiautomator XML or Appium page source with the default [`ParseLimits`].
    /// `origin` names the input in errors (a file path, or `<memory>`).
    pub fn parse(text: &str, origin: &str) -> Result<Self> {
        Self::parse_with(text, origin, &ParseLimits::default())
    }

    /// Reads and parses a dump file. The size limit is checked before reading, so a huge
    /// file fails without being loaded; bytes that are not UTF-8 are replaced (U+FFFD).
    pub fn parse_file(path: &std::path::Path) -> Result<Self> {
        let limits = ParseLimits::default();
        let origin = path.display().to_string();
        // Regular files only (a device or FIFO is refused by name), size checked from
        // the metadata and again while reading.
        let meta = crate::safe_io::check_regular(path)?;
        if meta.len() > limits.max_bytes as u64 {
            return Err(GraphError::Parse {
                origin,
                position: String::new(),
                message: format!(
                    "file is {} bytes, more than the limit of {} bytes",
                    meta.len(),
                    limits.max_bytes
                ),
            });
        }
        let bytes = crate::safe_io::read_capped(path, limits.max_bytes as u64, "dump")?;
        let text = String::from_utf8_lossy(&bytes);
        Self::parse_with(&text, &origin, &limits)
    }

    /// Parses with explicit limits.
    pub fn parse_with(text: &str, origin: &str, limits: &ParseLimits) -> Result<Self> {
        let err = |position: String, message: String| GraphError::Parse {
            origin: origin.to_string(),
            position,
            message,
        };
        if text.len() > limits.max_bytes {
            return Err(err(
                String::new(),
                format!(
                    "input is {} bytes, more than the limit of {} bytes",
                    text.len(),
                    limits.max_bytes
                ),
            ));
        }
        let trimmed = text.trim_start_matches('\u{feff}').trim();
        if trimmed.is_empty() {
            return Err(err(
                String::new(),
                "empty input: expected a <hierarchy> document".into(),
            ));
        }
        if trimmed.starts_with(IDLE_ERROR)
            || (trimmed.contains(IDLE_ERROR) && !trimmed.contains("<hierarchy"))
        {
            return Err(err(
                String::new(),
                "the device reported `ERROR: could not get idle state`: the dump failed, retry it"
                    .into(),
            ));
        }
        let Some(start) = trimmed.find('<') else {
            return Err(err(String::new(), "not XML: no `<` found".into()));
        };
        // Keep everything up to the end of `</hierarchy>`: uiautomator appends
        // "UI hierchary dumped to: ..." and some tools append junk after it.
        let body = match trimmed.rfind("</hierarchy>") {
            Some(end) => &trimmed[start..end + "</hierarchy>".len()],
            None => &trimmed[start..],
        };
        // Cheap pre-check of nesting depth so that no parser recursion or allocation
        // happens on hostile input.
        check_depth(body, limits.max_depth).map_err(|(line, col, depth)| {
            err(
                format!("line {line}, column {col}: "),
                format!("elements nest deeper than the limit of {depth}"),
            )
        })?;
        let opts = roxmltree::ParsingOptions {
            allow_dtd: false,
            nodes_limit: limits.max_nodes.saturating_mul(4).max(16),
            ..roxmltree::ParsingOptions::default()
        };
        let doc = roxmltree::Document::parse_with_options(body, opts).map_err(|e| {
            let pos = e.pos();
            err(
                format!("line {}, column {}: ", pos.row, pos.col),
                format!("malformed XML: {e}"),
            )
        })?;
        let root = doc.root_element();
        if root.tag_name().name() != "hierarchy" {
            let pos = doc.text_pos_at(root.range().start);
            return Err(err(
                format!("line {}, column {}: ", pos.row, pos.col),
                format!(
                    "expected a <hierarchy> root element, found <{}>",
                    root.tag_name().name()
                ),
            ));
        }
        let rotation = root
            .attribute("rotation")
            .and_then(|r| r.trim().parse::<u8>().ok())
            .unwrap_or(0);
        let mut screen = Screen {
            nodes: Vec::new(),
            roots: Vec::new(),
            rotation,
        };
        // Iterative pre-order walk: (xml node, parent index, window, depth).
        let mut stack: Vec<(roxmltree::Node, Option<u32>, u32, u32)> = Vec::new();
        let windows: Vec<_> = root
            .children()
            .filter(roxmltree::Node::is_element)
            .collect();
        for (w, win) in windows.iter().enumerate().rev() {
            stack.push((*win, None, w as u32, 0));
        }
        while let Some((x, parent, window, depth)) = stack.pop() {
            // The tree is the authority on nesting: the text pre-check above can be fooled
            // by closing tags inside comments, CDATA or processing instructions. Levels
            // count as in `check_depth`: `<hierarchy>` is 1, a window root 2.
            if depth.saturating_add(2) > limits.max_depth {
                let p = doc.text_pos_at(x.range().start);
                return Err(err(
                    format!("line {}, column {}: ", p.row, p.col),
                    format!(
                        "elements nest deeper than the limit of {}",
                        limits.max_depth
                    ),
                ));
            }
            if screen.nodes.len() as u32 >= limits.max_nodes {
                return Err(err(
                    String::new(),
                    format!("more than the limit of {} nodes", limits.max_nodes),
                ));
            }
            let attrs = x.attributes().len();
            let pos = || {
                let p = doc.text_pos_at(x.range().start);
                format!("line {}, column {}: ", p.row, p.col)
            };
            if attrs > limits.max_attributes {
                return Err(err(
                    pos(),
                    format!(
                        "element has {attrs} attributes, more than the limit of {}",
                        limits.max_attributes
                    ),
                ));
            }
            let tag = x.tag_name().name();
            let class = match x.attribute("class") {
                Some(c) if !c.is_empty() => c.to_string(),
                // Appium page source: the tag is the class name.
                _ if tag != "node" => tag.to_string(),
                _ => String::new(),
            };
            let bounds = match x.attribute("bounds") {
                Some(b) => Bounds::parse(b).ok_or_else(|| {
                    err(
                        pos(),
                        format!("malformed bounds {b:?}: expected `[left,top][right,bottom]`"),
                    )
                })?,
                None => Bounds::default(),
            };
            let flag = |name: &str| {
                x.attribute(name)
                    .is_some_and(|v| v.eq_ignore_ascii_case("true"))
            };
            let flags = NodeFlags {
                clickable: flag("clickable"),
                long_clickable: flag("long-clickable"),
                scrollable: flag("scrollable"),
                checkable: flag("checkable"),
                checked: flag("checked"),
                enabled: x
                    .attribute("enabled")
                    .is_none_or(|v| v.eq_ignore_ascii_case("true")),
                focusable: flag("focusable"),
                focused: flag("focused"),
                selected: flag("selected"),
                password: flag("password"),
                visible_to_user: x
                    .attribute("visible-to-user")
                    .or_else(|| x.attribute("displayed"))
                    .map(|v| v.eq_ignore_ascii_case("true")),
            };
            let idx = screen.nodes.len() as u32;
            screen.nodes.push(Node {
                class,
                resource_id: x.attribute("resource-id").unwrap_or("").to_string(),
                text: x.attribute("text").unwrap_or("").to_string(),
                content_desc: x.attribute("content-desc").unwrap_or("").to_string(),
                package: x.attribute("package").unwrap_or("").to_string(),
                bounds,
                flags,
                parent,
                children: Vec::new(),
                window,
                depth,
            });
            match parent {
                Some(p) => screen.nodes[p as usize].children.push(idx),
                None => screen.roots.push(idx),
            }
            let kids: Vec<_> = x.children().filter(roxmltree::Node::is_element).collect();
            for k in kids.into_iter().rev() {
                stack.push((k, Some(idx), window, depth + 1));
            }
        }
        Ok(screen)
    }

    /// Checks the links between nodes: every parent comes before its child, every child
    /// names its parent and is listed exactly once, `roots` lists exactly the nodes without
    /// a parent. [`Screen::parse`] always builds such a tree; this guards screens read
    /// from JSON. `Err` says which node is wrong.
    ///
    /// # Complexity
    /// O(nodes).
    pub fn check_tree(&self) -> std::result::Result<(), String> {
        let n = self.nodes.len();
        let mut listed = 0usize;
        for (i, node) in self.nodes.iter().enumerate() {
            if let Some(p) = node.parent {
                if p as usize >= i {
                    return Err(format!(
                        "nodes[{i}]: field `parent` is {p}, but a parent must come before its child"
                    ));
                }
            }
            for &c in &node.children {
                let ok = (c as usize) < n && self.nodes[c as usize].parent == Some(i as u32);
                if !ok {
                    return Err(format!(
                        "nodes[{i}]: field `children` lists {c}, which is not a node whose parent is {i}"
                    ));
                }
            }
            listed += node.children.len();
        }
        let parented = self.nodes.iter().filter(|x| x.parent.is_some()).count();
        if listed != parented {
            return Err(format!(
                "field `children` lists {listed} nodes but {parented} nodes have a parent"
            ));
        }
        for &r in &self.roots {
            if (r as usize) >= n || self.nodes[r as usize].parent.is_some() {
                return Err(format!(
                    "field `roots` lists {r}, which is not a node without a parent"
                ));
            }
        }
        let parentless = n - parented;
        if self.roots.len() != parentless {
            return Err(format!(
                "field `roots` lists {} nodes but {parentless} nodes have no parent",
                self.roots.len()
            ));
        }
        Ok(())
    }

    /// The package most nodes belong to (ties broken by first appearance); empty if none.
    pub fn package(&self) -> &str {
        let mut counts: Vec<(&str, usize)> = Vec::new();
        for n in &self.nodes {
            if n.package.is_empty() {
                continue;
            }
            match counts.iter_mut().find(|(p, _)| *p == n.package) {
                Some(c) => c.1 += 1,
                None => counts.push((&n.package, 1)),
            }
        }
        let mut best: Option<(&str, usize)> = None;
        for (p, c) in counts {
            if best.is_none_or(|(_, bc)| c > bc) {
                best = Some((p, c));
            }
        }
        best.map_or("", |(p, _)| p)
    }

    /// Whether this screen is a dialog: it has a window and every window root is inset
    /// from the left and top edges of the display (an alert, confirmation, permission or
    /// promo panel floating over the app), which a full-screen window never is.
    pub fn is_dialog(&self) -> bool {
        !self.roots.is_empty()
            && self.roots.iter().all(|r| {
                self.nodes
                    .get(*r as usize)
                    .is_some_and(|n| n.bounds.left > 0 && n.bounds.top > 0)
            })
    }

    /// The text identity of a dialog, `None` for any other screen: XXH3-64 of the text
    /// and content-desc of its nodes in document order, leaving out scrollable nodes and
    /// everything inside them, with every run of digits replaced by `#` (so counters,
    /// times and percentages do not count).
    ///
    /// A dialog is defined by what it says: "Clear the cache?" and "Sign out?" are two
    /// screens of one structure, while a full screen's text is content that changes
    /// between visits (see [`DedupConfig::dialog_text`](crate::DedupConfig)).
    pub fn dialog_text_key(&self) -> Option<u64> {
        if !self.is_dialog() {
            return None;
        }
        let mut inside_scroll = vec![false; self.nodes.len()];
        let mut text = String::new();
        for (i, n) in self.nodes.iter().enumerate() {
            let parent = n
                .parent
                .and_then(|p| inside_scroll.get(p as usize).copied())
                .unwrap_or(false);
            inside_scroll[i] = parent || n.flags.scrollable;
            if inside_scroll[i] {
                continue;
            }
            for t in [&n.text, &n.content_desc] {
                if t.is_empty() {
                    continue;
                }
                push_masking_digits(&mut text, t);
                text.push('\u{1f}');
            }
        }
        Some(twox_hash::XxHash3_64::oneshot(text.as_bytes()))
    }

    /// The title of a full screen, `None` for a dialog or a screen without one: the first
    /// text, in document order, of a node of the screen's package that a user reads as
    /// the page's name rather than as content or as a control's label. Left out are
    /// nodes inside a scrolling container (the scrollable flag, or a `RecyclerView`,
    /// `ListView`, `GridView`, `ScrollView`, `ViewPager` class: list items, feeds, page
    /// bodies), nodes that are or sit inside a clickable control (a row's or a button's
    /// label), editable fields (`EditText`, password nodes: typed text and hints),
    /// checkable nodes (a switch's `ON`/`OFF`), and nodes whose top edge lies below the
    /// upper quarter of their window (a caption over a video, a body text: a title sits
    /// in the app bar). Each run of digits counts as `#` ("3 new" is the title "# new"),
    /// and surrounding white space is trimmed.
    ///
    /// On Android this is the toolbar's (or action bar's) title: a `TextView` without a
    /// resource-id directly in the `Toolbar`, left of its action buttons, which names the
    /// page ("Notifications", "Storage") while the content below changes from visit to
    /// visit (see [`Screen::title_key`] and `DedupConfig::title_text`).
    pub fn title(&self) -> Option<String> {
        if self.is_dialog() {
            return None;
        }
        let package = self.package();
        // Per node: inside a scrolling container or a clickable control; its window
        // root (nodes come in pre-order, parents first).
        let mut excluded = vec![false; self.nodes.len()];
        let mut root_of: Vec<usize> = (0..self.nodes.len()).collect();
        for (i, n) in self.nodes.iter().enumerate() {
            let parent = n.parent.map(|p| p as usize).filter(|p| *p < i);
            if let Some(p) = parent {
                root_of[i] = root_of[p];
            }
            let parent = parent.is_some_and(|p| excluded[p]);
            excluded[i] =
                parent || n.flags.scrollable || n.flags.clickable || is_scrolling_class(&n.class);
            if excluded[i]
                || n.flags.checkable
                || n.flags.password
                || n.class.ends_with("EditText")
                || !(n.package.is_empty() || n.package == package)
            {
                continue;
            }
            let text = n.text.trim();
            if text.is_empty() {
                continue;
            }
            let window = self.nodes[root_of[i]].bounds;
            if window.height() > 0 && n.bounds.top >= window.top + window.height() / 4 {
                continue;
            }
            let mut title = String::with_capacity(text.len());
            push_masking_digits(&mut title, text);
            return Some(title);
        }
        None
    }

    /// XXH3-64 of [`Screen::title`], `None` when the screen has no title (dialogs
    /// included: their identity is [`Screen::dialog_text_key`]).
    pub fn title_key(&self) -> Option<u64> {
        self.title()
            .map(|t| twox_hash::XxHash3_64::oneshot_with_seed(2, t.as_bytes()))
    }

    /// Canonical control path string of every node, in node order.
    pub fn canonical_paths(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::with_capacity(self.nodes.len());
        for n in &self.nodes {
            let mut s = match n.parent {
                Some(p) => out[p as usize].clone(),
                None => String::new(),
            };
            push_segment(&mut s, &n.class, &n.resource_id);
            out.push(s);
        }
        out
    }

    /// The control path id of every node, in node order.
    pub fn control_path_ids(&self) -> Vec<ControlPathId> {
        self.canonical_paths()
            .iter()
            .map(|s| ControlPathId::of_canonical(s))
            .collect()
    }

    /// The set P(s) of this screen.
    pub fn control_paths(&self) -> ControlPathSet {
        ControlPathSet::from_ids(self.control_path_ids())
    }

    /// The control path id of one node of this screen.
    pub fn control_path_of(&self, node: &Node) -> ControlPathId {
        // Walk up to the root, then build root-first.
        let mut chain: Vec<&Node> = vec![node];
        let mut cur = node.parent;
        while let Some(p) = cur {
            let Some(pn) = self.nodes.get(p as usize) else {
                break;
            };
            chain.push(pn);
            cur = pn.parent;
            if chain.len() > self.nodes.len() + 1 {
                break; // malformed parent links: never loop forever
            }
        }
        let mut s = String::new();
        for n in chain.iter().rev() {
            push_segment(&mut s, &n.class, &n.resource_id);
        }
        ControlPathId::of_canonical(&s)
    }

    /// Renders the screen back to uiautomator XML (one `<hierarchy>` with every window).
    pub fn to_xml(&self) -> String {
        let mut out = String::with_capacity(self.nodes.len() * 160);
        out.push_str("<?xml version='1.0' encoding='UTF-8' standalone='yes' ?>");
        let _ = write!(out, "<hierarchy rotation=\"{}\">", self.rotation);
        // Iterative: (node, closing?)
        let mut stack: Vec<(u32, bool)> = self.roots.iter().rev().map(|r| (*r, false)).collect();
        while let Some((i, closing)) = stack.pop() {
            let n = &self.nodes[i as usize];
            if closing {
                out.push_str("</node>");
                continue;
            }
            let f = &n.flags;
            let _ = write!(
                out,
                "<node index=\"{}\" text=\"{}\" resource-id=\"{}\" class=\"{}\" package=\"{}\" content-desc=\"{}\" checkable=\"{}\" checked=\"{}\" clickable=\"{}\" enabled=\"{}\" focusable=\"{}\" focused=\"{}\" scrollable=\"{}\" long-clickable=\"{}\" password=\"{}\" selected=\"{}\"{} bounds=\"{}\"",
                n.parent
                    .and_then(|p| self.nodes[p as usize].children.iter().position(|c| *c == i))
                    .unwrap_or(0),
                escape(&n.text),
                escape(&n.resource_id),
                escape(&n.class),
                escape(&n.package),
                escape(&n.content_desc),
                f.checkable,
                f.checked,
                f.clickable,
                f.enabled,
                f.focusable,
                f.focused,
                f.scrollable,
                f.long_clickable,
                f.password,
                f.selected,
                match f.visible_to_user {
                    Some(v) => format!(" visible-to-user=\"{v}\""),
                    None => String::new(),
                },
                n.bounds.to_uiautomator()
            );
            if n.children.is_empty() {
                out.push_str(" />");
            } else {
                out.push('>');
                stack.push((i, true));
                for c in n.children.iter().rev() {
                    stack.push((*c, false));
                }
            }
        }
        out.push_str("</hierarchy>");
        out
    }
}

/// Escapes text for an XML attribute value.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\n' => out.push_str("&#10;"),
            '\r' => out.push_str("&#13;"),
            '\t' => out.push_str("&#9;"),
            c if (c as u32) < 0x20 => {}
            c => out.push(c),
        }
    }
    out
}

/// Scans tags to find the maximum nesting depth without building a tree.
/// Returns `Err((line, column, limit))` at the first element deeper than `limit`.
fn check_depth(text: &str, limit: u32) -> std::result::Result<(), (usize, usize, u32)> {
    let bytes = text.as_bytes();
    let mut depth: u32 = 0;
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] != b'<' {
            i += 1;
            continue;
        }
        let next = bytes.get(i + 1).copied();
        match next {
            Some(b'/') => {
                depth = depth.saturating_sub(1);
                i += 2;
            }
            Some(b'?' | b'!') => {
                i += 2;
            }
            _ => {
                // Find the end of this tag, honouring quoted attribute values.
                let mut j = i + 1;
                let mut quote: Option<u8> = None;
                while j < bytes.len() {
                    let b = bytes[j];
                    match quote {
                        Some(q) if b == q => quote = None,
                        None if b == b'"' || b == b'\'' => quote = Some(b),
                        None if b == b'>' => break,
                        _ => {}
                    }
                    j += 1;
                }
                let self_closing = j > 0 && j < bytes.len() && bytes[j - 1] == b'/';
                if !self_closing {
                    depth += 1;
                    if depth > limit {
                        let line = text[..i].matches('\n').count() + 1;
                        let col = i - text[..i].rfind('\n').map_or(0, |p| p + 1) + 1;
                        return Err((line, col, limit));
                    }
                }
                i = j + 1;
            }
        }
    }
    Ok(())
}
