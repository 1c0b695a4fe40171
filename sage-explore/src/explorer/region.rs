//! The region split: navigation, functional, homogeneous content and distraction.
//!
//! The SAGE explorer spends its budget by region (B_nav >= B_func >> B_homog >=
//! B_distract = 0), so each control of a screen needs a [`Region`]. A
//! [`RegionAnnotator`] gives one; [`HeuristicAnnotator`] is the deterministic default
//! that reads only the XML. A model-backed annotator comes in through the binary.

use std::fmt::Write as _;

use sage_graph::{Bounds, Node, Region, Screen};

use super::candidate::fnv1a;

/// The region of every node of a screen, plus the group each node belongs to.
///
/// Groups let budgets apply per region *instance*: the items of one list share a group
/// (so "about two tries" covers the whole list), while two different lists of a screen
/// get two groups.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RegionMap {
    /// Region of node `i` of the screen (same order as [`Screen::nodes`]).
    pub regions: Vec<Region>,
    /// Group of node `i`: nodes with the same region and group share one budget.
    /// Functional and navigation nodes use group 0 unless an annotator says otherwise;
    /// homogeneous items use the index of their scrolling container plus one.
    pub groups: Vec<u32>,
}

impl RegionMap {
    /// A map that puts every node of a `len`-node screen in [`Region::Functional`].
    pub fn all_functional(len: usize) -> Self {
        RegionMap {
            regions: vec![Region::Functional; len],
            groups: vec![0; len],
        }
    }

    /// The region of node `i` (functional when out of range).
    pub fn region(&self, i: usize) -> Region {
        self.regions.get(i).copied().unwrap_or(Region::Functional)
    }

    /// The group of node `i` (0 when out of range).
    pub fn group(&self, i: usize) -> u32 {
        self.groups.get(i).copied().unwrap_or(0)
    }
}

/// Splits a screen into regions. Implementations must be deterministic: the same
/// screen and size give the same map.
pub trait RegionAnnotator {
    /// The region of every node of `screen`; `screen_size` is `(width, height)` in
    /// pixels as the device reports it.
    fn annotate(&self, screen: &Screen, screen_size: (u32, u32)) -> RegionMap;
}

/// The default annotator: rules on the uiautomator XML only.
///
/// In order of precedence:
/// 1. **Distraction**: a node whose text or content-desc is an ad marker ("Ad",
///    "Sponsored", "Promoted", "广告", "推广", "赞助", "Anzeige", "Werbung",
///    "Publicité", "Publicidad", "Patrocinado", "Реклама", "広告", "광고", ...) or whose
///    resource-id has an ad token (`ad`, `ads`, `advert`, `banner`, `promo`, `sponsor`,
///    `splash_ad`, ...) marks its card (the largest ancestor below a list item boundary
///    that covers at most a quarter of the screen) as distraction.
/// 2. **Navigation**: tab widgets, toolbars, action bars, bottom navigation and drawers
///    (by class or resource-id token), "Navigate up" buttons, and bars at the top or
///    bottom edge (at most 12% of the height, at least 60% of the width, two or more
///    clickable controls).
/// 3. **Homogeneous**: children of a scrolling container (scrollable flag, or a
///    RecyclerView/ListView/GridView/ScrollView class) that repeat the same subtree
///    shape (class and resource-id of every descendant) at least three times.
/// 4. **Functional**: everything else.
///
/// # Complexity
/// O(n · d) for n nodes and tree depth d.
#[derive(Clone, Copy, Debug, Default)]
pub struct HeuristicAnnotator;

/// Texts that mark an ad, compared case-insensitively after trimming.
const AD_TEXTS: &[&str] = &[
    "ad",
    "ads",
    "advertisement",
    "sponsored",
    "promoted",
    "promo",
    "广告",
    "推广",
    "赞助",
    "廣告",
    "贊助",
    "anzeige",
    "werbung",
    "gesponsert",
    "publicité",
    "sponsorisé",
    "publicidad",
    "patrocinado",
    "anuncio",
    "pubblicità",
    "sponsorizzato",
    "реклама",
    "広告",
    "スポンサー",
    "광고",
    "iklan",
    "quảng cáo",
];

/// Resource-id / class tokens that mark an ad container.
const AD_TOKENS: &[&str] = &[
    "ad",
    "ads",
    "advert",
    "adview",
    "advertisement",
    "banner",
    "promo",
    "promotion",
    "sponsor",
    "sponsored",
    "splash",
    "admob",
    "interstitial",
];

/// Resource-id tokens that mark navigation.
const NAV_TOKENS: &[&str] = &[
    "tab",
    "tabs",
    "tabbar",
    "tablayout",
    "nav",
    "navigation",
    "navbar",
    "bottombar",
    "toolbar",
    "actionbar",
    "appbar",
    "drawer",
];

/// Class-name fragments that mark navigation widgets.
const NAV_CLASSES: &[&str] = &[
    "TabLayout",
    "TabWidget",
    "TabHost",
    "ActionBar$Tab",
    "BottomNavigation",
    "NavigationBarView",
    "NavigationRailView",
    "NavigationView",
    "Toolbar",
    "ActionBar",
    "DrawerLayout$",
];

/// Content descriptions of "up" / drawer buttons.
const NAV_DESCS: &[&str] = &[
    "navigate up",
    "open navigation drawer",
    "close navigation drawer",
    "back",
    "返回",
    "向上导航",
    "zurück",
    "nach oben",
    "retour",
    "atrás",
];

/// Splits an identifier into lowercase word tokens (`btnAdBanner_x` -> btn, ad, banner, x).
fn tokens(s: &str) -> Vec<String> {
    let s = s.rsplit('/').next().unwrap_or(s);
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut prev_lower = false;
    for c in s.chars() {
        if !c.is_alphanumeric() {
            if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
            prev_lower = false;
            continue;
        }
        if c.is_uppercase() && prev_lower && !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
        prev_lower = c.is_lowercase() || c.is_ascii_digit();
        cur.extend(c.to_lowercase());
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

fn is_ad_text(s: &str) -> bool {
    let t = s.trim().to_lowercase();
    if t.is_empty() {
        return false;
    }
    if AD_TEXTS.contains(&t.as_str()) {
        return true;
    }
    // "Ad · example.com", "Sponsored - Brand", "广告 | 品牌", "[广告]".
    let stripped = t.trim_matches(|c: char| "[]()【】「」<>".contains(c));
    if AD_TEXTS.contains(&stripped) {
        return true;
    }
    let head: String = t
        .split(|c: char| "·•|-–—:：".contains(c))
        .next()
        .unwrap_or("")
        .trim()
        .to_string();
    head != t && AD_TEXTS.contains(&head.as_str())
}

fn is_ad_id(resource_id: &str) -> bool {
    tokens(resource_id)
        .iter()
        .any(|t| AD_TOKENS.contains(&t.as_str()))
}

fn is_nav_class(class: &str) -> bool {
    NAV_CLASSES.iter().any(|c| class.contains(c))
}

fn is_nav_id(resource_id: &str) -> bool {
    tokens(resource_id)
        .iter()
        .any(|t| NAV_TOKENS.contains(&t.as_str()))
}

fn is_scroll_container(n: &Node) -> bool {
    n.flags.scrollable
        || ["RecyclerView", "ListView", "GridView", "ScrollView"]
            .iter()
            .any(|c| n.class.ends_with(c))
}

/// The screen rectangle: the device size when known, else the union of window roots.
fn screen_rect(screen: &Screen, size: (u32, u32)) -> Bounds {
    if size.0 > 0 && size.1 > 0 {
        return Bounds::new(0, 0, size.0 as i32, size.1 as i32);
    }
    let mut b = Bounds::default();
    for r in &screen.roots {
        if let Some(n) = screen.nodes.get(*r as usize) {
            b.right = b.right.max(n.bounds.right);
            b.bottom = b.bottom.max(n.bounds.bottom);
        }
    }
    b
}

/// Shape of a subtree: class and resource-id of every node, pre-order, depth-first.
fn shape(screen: &Screen, root: u32) -> u64 {
    let mut s = String::new();
    let mut stack = vec![(root, 0u32)];
    while let Some((i, d)) = stack.pop() {
        let Some(n) = screen.nodes.get(i as usize) else {
            continue;
        };
        let _ = write!(s, "{d}:{}#{};", n.class, n.resource_id);
        for c in n.children.iter().rev() {
            stack.push((*c, d + 1));
        }
        if s.len() > 4096 {
            break; // deep items: the first 4 KiB of shape are plenty to tell them apart
        }
    }
    fnv1a(&s)
}

fn mark_subtree(screen: &Screen, root: u32, f: &mut impl FnMut(usize)) {
    let mut stack = vec![root];
    while let Some(i) = stack.pop() {
        let Some(n) = screen.nodes.get(i as usize) else {
            continue;
        };
        f(i as usize);
        stack.extend(n.children.iter().copied());
    }
}

impl RegionAnnotator for HeuristicAnnotator {
    fn annotate(&self, screen: &Screen, screen_size: (u32, u32)) -> RegionMap {
        let n = screen.nodes.len();
        let mut map = RegionMap::all_functional(n);
        let rect = screen_rect(screen, screen_size);
        let (w, h) = (rect.width().max(1), rect.height().max(1));
        let screen_area = rect.area().max(1);
        // 0 = functional, 1 = homogeneous, 2 = navigation, 3 = distraction: a higher
        // rank wins when rules overlap.
        let mut rank = vec![0u8; n];

        // Homogeneous: repeated sibling shapes inside scrolling containers.
        for (ci, c) in screen.nodes.iter().enumerate() {
            if !is_scroll_container(c) {
                continue;
            }
            // ScrollView > LinearLayout > items: look through single-child wrappers.
            let mut items = c.children.clone();
            let mut guard = 0;
            while items.len() == 1 && guard < 4 {
                items = screen
                    .nodes
                    .get(items[0] as usize)
                    .map(|k| k.children.clone())
                    .unwrap_or_default();
                guard += 1;
            }
            let shapes: Vec<u64> = items.iter().map(|i| shape(screen, *i)).collect();
            for (k, item) in items.iter().enumerate() {
                let same = shapes.iter().filter(|s| **s == shapes[k]).count();
                if same >= 3 {
                    let group = ci as u32 + 1;
                    mark_subtree(screen, *item, &mut |i| {
                        if rank[i] < 1 {
                            rank[i] = 1;
                            map.groups[i] = group;
                        }
                    });
                }
            }
        }

        // Navigation: widgets by class / id / desc, and bars at the screen edges.
        for (i, node) in screen.nodes.iter().enumerate() {
            let by_kind = is_nav_class(&node.class)
                || (!node.resource_id.is_empty() && is_nav_id(&node.resource_id));
            let by_desc = {
                let d = node.content_desc.trim().to_lowercase();
                !d.is_empty() && NAV_DESCS.contains(&d.as_str())
            };
            let b = node.bounds;
            let is_root = node.parent.is_none();
            let bar = !is_root
                && b.height() > 0
                && b.height() * 100 <= h * 12
                && b.width() * 100 >= w * 60
                && (b.top - rect.top <= h / 10 || rect.bottom - b.bottom <= h / 50)
                && clickable_descendants(screen, i as u32) >= 2;
            if by_kind || bar {
                mark_subtree(screen, i as u32, &mut |j| {
                    if rank[j] < 2 {
                        rank[j] = 2;
                        map.groups[j] = 0;
                    }
                });
            } else if by_desc && rank[i] < 2 {
                rank[i] = 2;
                map.groups[i] = 0;
            }
        }

        // Distraction: ad markers mark their card.
        for (i, node) in screen.nodes.iter().enumerate() {
            let marker = is_ad_text(&node.text)
                || is_ad_text(&node.content_desc)
                || (!node.resource_id.is_empty() && is_ad_id(&node.resource_id))
                || tokens(node.class.rsplit('.').next().unwrap_or(""))
                    .iter()
                    .any(|t| t == "adview" || t == "ad");
            if !marker {
                continue;
            }
            // Climb to the card: stop below a scrolling container and below anything
            // larger than a quarter of the screen.
            let mut card = i as u32;
            let mut guard = 0;
            while let Some(p) = screen.nodes.get(card as usize).and_then(|x| x.parent) {
                let Some(pn) = screen.nodes.get(p as usize) else {
                    break;
                };
                if is_scroll_container(pn)
                    || pn.bounds.area() * 4 > screen_area
                    || pn.parent.is_none()
                {
                    break;
                }
                card = p;
                guard += 1;
                if guard > 64 {
                    break;
                }
            }
            mark_subtree(screen, card, &mut |j| {
                rank[j] = 3;
                map.groups[j] = 0;
            });
        }

        for (i, r) in rank.iter().enumerate() {
            map.regions[i] = match r {
                0 => Region::Functional,
                1 => Region::Homogeneous,
                2 => Region::Navigation,
                _ => Region::Distraction,
            };
        }
        map
    }
}

fn clickable_descendants(screen: &Screen, root: u32) -> usize {
    let mut count = 0;
    mark_subtree(screen, root, &mut |i| {
        if screen.nodes[i].flags.clickable {
            count += 1;
        }
    });
    count
}

/// The region [`HeuristicAnnotator`] gives the node `target` points at on `screen`
/// (`None` when no node matches): how the step accounting tells a tap on an ad from
/// policies that name no region.
pub fn target_region(
    screen: &Screen,
    target: &sage_graph::Target,
    screen_size: (u32, u32),
) -> Option<Region> {
    let node = super::candidate::resolve(screen, target)?;
    let i = screen.nodes.iter().position(|n| std::ptr::eq(n, node))?;
    Some(HeuristicAnnotator.annotate(screen, screen_size).region(i))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(class: &str, rid: &str, text: &str, bounds: &str, extra: &str, kids: &str) -> String {
        format!(
            r#"<node class="{class}" resource-id="{rid}" text="{text}" content-desc="" package="com.x" bounds="{bounds}" {extra}>{kids}</node>"#
        )
    }

    fn list_screen() -> Screen {
        let mut items = String::new();
        for k in 0..5 {
            let top = 200 + k * 200;
            let b = format!("[0,{top}][1080,{}]", top + 200);
            items.push_str(&node(
                "android.widget.LinearLayout",
                "com.x:id/item",
                "",
                &b,
                r#"clickable="true""#,
                &node(
                    "android.widget.TextView",
                    "com.x:id/title",
                    &format!("Story {k}"),
                    &b,
                    "",
                    "",
                ),
            ));
        }
        // An ad card in the list.
        items.push_str(&node(
            "android.widget.FrameLayout",
            "com.x:id/card",
            "",
            "[0,1200][1080,1400]",
            r#"clickable="true""#,
            &node(
                "android.widget.TextView",
                "",
                "广告",
                "[900,1200][1000,1250]",
                "",
                "",
            ),
        ));
        let list = node(
            "androidx.recyclerview.widget.RecyclerView",
            "com.x:id/feed",
            "",
            "[0,200][1080,1700]",
            r#"scrollable="true""#,
            &items,
        );
        let mut tabs = String::new();
        for (k, name) in ["Home", "Search", "Me"].iter().enumerate() {
            let l = k as i32 * 360;
            tabs.push_str(&node(
                "android.widget.TextView",
                "com.x:id/t",
                name,
                &format!("[{l},1800][{},1920]", l + 360),
                r#"clickable="true""#,
                "",
            ));
        }
        let bar = node(
            "android.widget.LinearLayout",
            "",
            "",
            "[0,1800][1080,1920]",
            "",
            &tabs,
        );
        let settings = node(
            "android.widget.Button",
            "com.x:id/settings",
            "Settings",
            "[0,100][200,190]",
            r#"clickable="true""#,
            "",
        );
        let root = node(
            "android.widget.FrameLayout",
            "",
            "",
            "[0,0][1080,1920]",
            "",
            &format!("{settings}{list}{bar}"),
        );
        Screen::parse(
            &format!("<hierarchy rotation=\"0\">{root}</hierarchy>"),
            "<test>",
        )
        .unwrap()
    }

    fn region_of(s: &Screen, m: &RegionMap, text: &str) -> Region {
        let i = s.nodes.iter().position(|n| n.text == text).unwrap();
        m.region(i)
    }

    #[test]
    fn splits_a_feed_screen() {
        let s = list_screen();
        let m = HeuristicAnnotator.annotate(&s, (1080, 1920));
        assert_eq!(region_of(&s, &m, "Story 2"), Region::Homogeneous);
        assert_eq!(region_of(&s, &m, "广告"), Region::Distraction);
        assert_eq!(region_of(&s, &m, "Home"), Region::Navigation);
        assert_eq!(region_of(&s, &m, "Me"), Region::Navigation);
        assert_eq!(region_of(&s, &m, "Settings"), Region::Functional);
        // The ad card (its clickable parent) is distraction too.
        let card = s
            .nodes
            .iter()
            .position(|n| n.resource_id == "com.x:id/card")
            .unwrap();
        assert_eq!(m.region(card), Region::Distraction);
    }

    #[test]
    fn ad_markers_in_several_languages() {
        for t in [
            "Ad",
            "Sponsored",
            "广告",
            "推广",
            "Anzeige",
            "Реклама",
            "광고",
            "Ad · shop.com",
            "[广告]",
        ] {
            assert!(is_ad_text(t), "{t}");
        }
        for t in ["Add", "广告快跳 · 悬浮球助手", "Adventure", "Read more", ""] {
            assert!(!is_ad_text(t), "{t}");
        }
        assert!(is_ad_id("com.x:id/group_ad_not_interest"));
        assert!(is_ad_id("com.x:id/bannerAd"));
        assert!(!is_ad_id("com.x:id/address_field"));
        assert!(!is_ad_id("com.x:id/add_button"));
    }

    #[test]
    fn tokens_split_snake_and_camel() {
        assert_eq!(
            tokens("com.x:id/btnAdBanner_x"),
            ["btn", "ad", "banner", "x"]
        );
        assert_eq!(tokens("bottom_nav"), ["bottom", "nav"]);
    }

    #[test]
    fn deterministic_and_aligned() {
        let s = list_screen();
        let a = HeuristicAnnotator.annotate(&s, (1080, 1920));
        let b = HeuristicAnnotator.annotate(&s, (0, 0));
        assert_eq!(a.regions.len(), s.nodes.len());
        assert_eq!(a, b);
    }

    /// Real dumps: the annotator never panics, every map is aligned, and the known ad
    /// label in the Douban feed is a distraction.
    #[test]
    fn real_dumps() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/fixtures/dumps");
        if !std::path::Path::new(dir).is_dir() {
            eprintln!("skipping real_dumps: {dir} is absent");
            return;
        }
        let mut files = Vec::new();
        let mut stack = vec![std::path::PathBuf::from(dir)];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap().flatten() {
                let p = e.path();
                if p.is_dir() {
                    stack.push(p);
                } else if p.extension().is_some_and(|x| x == "xml") {
                    files.push(p);
                }
            }
        }
        files.sort();
        let mut parsed = 0;
        let mut douban_ad = false;
        for f in &files {
            let Ok(text) = std::fs::read_to_string(f) else {
                continue;
            };
            let Ok(s) = Screen::parse(&text, &f.display().to_string()) else {
                continue;
            };
            parsed += 1;
            let m = HeuristicAnnotator.annotate(&s, (0, 0));
            assert_eq!(m.regions.len(), s.nodes.len());
            if let Some(i) = s
                .nodes
                .iter()
                .position(|n| n.resource_id.ends_with("group_ad_not_interest"))
            {
                douban_ad |= m.region(i) == Region::Distraction;
            }
        }
        assert!(parsed >= 20, "only {parsed} dumps parsed");
        assert!(
            douban_ad,
            "the Douban ad label was not marked as a distraction"
        );
    }
}
