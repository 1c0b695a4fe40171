//! Rendering the simulator's state: a laid-out `sage_graph::Screen` (serialised to
//! uiautomator XML on observe), what each node does when touched, and PNG screenshots.

use sage_graph::{Bounds, Node, NodeFlags, Screen};

use super::device::{Foreground, SimDevice, SysDialog, TruthScreen};
use super::model::{ControlClass, ScreenKind, Section, SimScreen, TextContent};

/// Screen width in pixels.
pub(crate) const WIDTH: i32 = 1080;
/// Screen height in pixels.
pub(crate) const HEIGHT: i32 = 1920;
const STATUS_BAR: i32 = 63;
const NAV_BAR_TOP: i32 = 1794;
const ROW_H: i32 = 147;
const ITEM_H: i32 = 220;

pub(crate) const LAUNCHER_PACKAGE: &str = "com.google.android.apps.nexuslauncher";
pub(crate) const LAUNCHER_ACTIVITY: &str = "com.android.launcher3.uioverride.QuickstepLauncher";
pub(crate) const PERMISSION_PACKAGE: &str = "com.google.android.permissioncontroller";
pub(crate) const PERMISSION_ACTIVITY: &str =
    "com.android.permissioncontroller.permission.ui.GrantPermissionsActivity";
pub(crate) const STORE_PACKAGE: &str = "com.android.vending";

/// What touching a node does.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) enum Hit {
    None,
    /// A control of the top frame's screen.
    Control {
        section: u16,
        control: u16,
    },
    /// A list item (absolute item index).
    Item {
        section: u16,
        item: u32,
    },
    /// A scrolling list (swipes scroll it).
    Scroll {
        section: u16,
        positions: u32,
        visible: u32,
    },
    /// An ad card or banner.
    Ad {
        package: String,
    },
    /// An edit field of a form (`field`) or a search box (`field == u16::MAX`).
    Field {
        section: u16,
        field: u16,
    },
    /// The search button of a search box.
    SearchGo {
        section: u16,
    },
    /// Same as BACK (drawer scrim, up button of a foreign app).
    Back,
    /// The app's launcher icon.
    LauncherIcon,
    /// Permission dialog answer.
    Permission {
        allow: bool,
    },
    /// ANR dialog: Wait.
    AnrWait,
    /// ANR dialog: Close app.
    AnrClose,
}

/// One rendering of the current state.
#[derive(Clone, Debug)]
pub(crate) struct Layout {
    pub screen: Screen,
    /// Parallel to `screen.nodes`.
    pub hits: Vec<Hit>,
    pub truth: TruthScreen,
    /// Accent colour of the surface (screenshots).
    pub accent: u32,
}

impl Layout {
    /// A layout with no nodes (before the first rendering).
    pub fn empty() -> Self {
        Layout {
            screen: Screen::default(),
            hits: Vec::new(),
            truth: TruthScreen::system("launcher"),
            accent: 0,
        }
    }

    /// The topmost node under `(x, y)` that reacts to touch (last in pre-order wins,
    /// as the deepest and latest-drawn view gets the event).
    pub fn hit_at(&self, x: i32, y: i32) -> &Hit {
        for (i, n) in self.screen.nodes.iter().enumerate().rev() {
            if n.bounds.contains(x, y) && !matches!(self.hits[i], Hit::None) {
                if let Hit::Scroll { .. } = self.hits[i] {
                    continue; // a tap on a list's padding does nothing
                }
                return &self.hits[i];
            }
        }
        &Hit::None
    }

    /// The scrolling list under `(x, y)`, if any.
    pub fn scroll_at(&self, x: i32, y: i32) -> Option<&Hit> {
        self.screen
            .nodes
            .iter()
            .enumerate()
            .rev()
            .find(|(i, n)| n.bounds.contains(x, y) && matches!(self.hits[*i], Hit::Scroll { .. }))
            .map(|(i, _)| &self.hits[i])
    }
}

/// A fast 64-bit mix (splitmix64 finaliser): cheap deterministic "randomness" for
/// content that must not consume the device RNG.
pub(crate) fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

pub(crate) fn hash_str(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

const WORDS: &[&str] = &[
    "morning", "update", "river", "market", "weekend", "deal", "city", "travel", "review", "story",
    "photo", "recipe", "garden", "music", "launch", "event", "guide", "winter", "summer", "local",
    "coffee", "design", "sport", "health", "science", "movie", "team", "night", "offer", "daily",
    "fresh", "classic", "quick", "top", "new", "best", "hidden", "simple", "smart", "open",
];

/// `n` words chosen by `h`, capitalised.
#[allow(clippy::many_single_char_names)]
pub(crate) fn words(h: u64, n: usize) -> String {
    let mut out = String::new();
    let mut x = h;
    for i in 0..n {
        x = mix(x);
        let w = WORDS[(x % WORDS.len() as u64) as usize];
        if i == 0 {
            let mut c = w.chars();
            if let Some(f) = c.next() {
                out.extend(f.to_uppercase());
                out.push_str(c.as_str());
            }
        } else {
            out.push(' ');
            out.push_str(w);
        }
    }
    out
}

fn flags_clickable() -> NodeFlags {
    NodeFlags {
        clickable: true,
        enabled: true,
        focusable: true,
        ..NodeFlags::default()
    }
}

fn flags_plain() -> NodeFlags {
    NodeFlags {
        enabled: true,
        ..NodeFlags::default()
    }
}

/// Accumulates nodes and their hits.
struct Builder {
    nodes: Vec<Node>,
    hits: Vec<Hit>,
    roots: Vec<u32>,
    package: String,
    rid_prefix: String,
    salt: u64,
    /// Nodes pushed now are web content (inside a `WebView`): no resource-id, the
    /// classes a WebView's accessibility tree reports.
    web: bool,
}

/// The class a WebView's accessibility tree reports for web content drawn as `class`.
fn web_class(class: &str) -> &str {
    match class {
        "android.widget.TextView"
        | "android.widget.Button"
        | "android.widget.EditText"
        | "android.widget.CheckBox" => class,
        "android.widget.ImageView" | "android.widget.ImageButton" => "android.widget.Image",
        _ => "android.view.View",
    }
}

impl Builder {
    fn new(package: &str, rid_package: &str) -> Self {
        Builder {
            nodes: Vec::with_capacity(64),
            hits: Vec::with_capacity(64),
            roots: Vec::new(),
            package: package.to_string(),
            rid_prefix: format!("{rid_package}:id/"),
            salt: 0,
            web: false,
        }
    }

    fn rid(&self, short: &str) -> String {
        if short.is_empty() {
            String::new()
        } else if short.contains(":id/") {
            short.to_string()
        } else {
            format!(
                "{}{}",
                self.rid_prefix,
                super::model::obfuscated(short, self.salt)
            )
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        parent: Option<u32>,
        class: &str,
        rid: String,
        text: String,
        desc: String,
        bounds: Bounds,
        flags: NodeFlags,
        hit: Hit,
    ) -> u32 {
        let idx = self.nodes.len() as u32;
        let (window, depth) = match parent {
            Some(p) => {
                let pn = &self.nodes[p as usize];
                (pn.window, pn.depth + 1)
            }
            None => (self.roots.len() as u32, 0),
        };
        let (class, rid) = if self.web {
            (web_class(class), String::new())
        } else {
            (class, rid)
        };
        self.nodes.push(Node {
            class: class.to_string(),
            resource_id: rid,
            text,
            content_desc: desc,
            package: self.package.clone(),
            bounds,
            flags,
            parent,
            children: Vec::new(),
            window,
            depth,
        });
        self.hits.push(hit);
        match parent {
            Some(p) => self.nodes[p as usize].children.push(idx),
            None => self.roots.push(idx),
        }
        idx
    }

    /// A window root: the plain `FrameLayout` every window of a dump starts with.
    fn window_root(&mut self, bounds: Bounds) -> u32 {
        self.push(
            None,
            "android.widget.FrameLayout",
            String::new(),
            String::new(),
            String::new(),
            bounds,
            flags_plain(),
            Hit::None,
        )
    }

    fn plain(&mut self, parent: u32, class: &str, rid: &str, text: String, bounds: Bounds) -> u32 {
        let rid = self.rid(rid);
        self.push(
            Some(parent),
            class,
            rid,
            text,
            String::new(),
            bounds,
            flags_plain(),
            Hit::None,
        )
    }

    fn finish(self, truth: TruthScreen, accent: u32) -> Layout {
        Layout {
            screen: Screen {
                nodes: self.nodes,
                roots: self.roots,
                rotation: 0,
            },
            hits: self.hits,
            truth,
            accent,
        }
    }
}

fn control_height(c: &super::model::Control) -> i32 {
    match c.class {
        ControlClass::Link => 110,
        _ => ROW_H,
    }
}

fn section_height(sec: &Section, dev: &SimDevice, list_min: i32) -> i32 {
    match sec {
        Section::Toolbar { .. } | Section::Search { .. } => ROW_H,
        Section::Rows { controls } => controls.iter().map(control_height).sum(),
        Section::Text { content, .. } => {
            if *content == TextContent::Item {
                700
            } else {
                100
            }
        }
        Section::List { .. } => list_min,
        Section::Form { fields, .. } => (fields.len() as i32 + 1) * ROW_H + 80,
        Section::Banner { .. } => {
            if dev.realism.distraction {
                150
            } else {
                0
            }
        }
        Section::Tabs { bottom, .. } => {
            if *bottom {
                0
            } else {
                126
            }
        }
    }
}

impl SimDevice {
    /// Lays out what the device shows now.
    pub(crate) fn render(&self) -> Layout {
        match &self.fg {
            Foreground::Launcher => self.render_launcher(),
            Foreground::External(p) => render_external(p),
            Foreground::App => match self.sys {
                Some(SysDialog::Permission) => self.render_permission(),
                Some(SysDialog::Anr) => self.render_anr(),
                None => self.render_app(),
            },
        }
    }

    fn render_launcher(&self) -> Layout {
        let mut b = Builder::new(LAUNCHER_PACKAGE, LAUNCHER_PACKAGE);
        let root = b.window_root(Bounds::new(0, 0, WIDTH, HEIGHT));
        let ws = b.plain(
            root,
            "android.widget.ScrollView",
            "workspace",
            String::new(),
            Bounds::new(0, 200, WIDTH, 1500),
        );
        let apps = [
            "Clock",
            "Calendar",
            "Gmail",
            "Maps",
            "Photos",
            "YouTube",
            "Drive",
            "Settings",
            "Files",
            "Contacts",
            "Calculator",
            "Weather",
            "Phone",
            "Messages",
            "Chrome",
            "Camera",
            "Play Store",
            self.app.label.as_str(),
        ];
        for (i, name) in apps.iter().enumerate() {
            let col = (i % 4) as i32;
            let row = (i / 4) as i32;
            let bounds = Bounds::new(
                col * 270,
                220 + row * 260,
                col * 270 + 270,
                220 + row * 260 + 240,
            );
            let hit = if i == apps.len() - 1 {
                Hit::LauncherIcon
            } else {
                Hit::None
            };
            b.push(
                Some(ws),
                "android.widget.TextView",
                String::new(),
                (*name).to_string(),
                (*name).to_string(),
                bounds,
                flags_clickable(),
                hit,
            );
        }
        b.finish(TruthScreen::system("launcher"), 0x30_40_50)
    }

    fn render_permission(&self) -> Layout {
        let mut b = Builder::new(PERMISSION_PACKAGE, "com.android.permissioncontroller");
        let root = b.window_root(Bounds::new(0, 0, WIDTH, HEIGHT));
        let dlg = b.plain(
            root,
            "android.widget.LinearLayout",
            "grant_dialog",
            String::new(),
            Bounds::new(66, 700, 1014, 1300),
        );
        b.plain(
            dlg,
            "android.widget.TextView",
            "permission_message",
            format!("Allow {} to send you notifications?", self.app.label),
            Bounds::new(110, 760, 970, 900),
        );
        let allow = b.rid("permission_allow_button");
        b.push(
            Some(dlg),
            "android.widget.Button",
            allow,
            "Allow".into(),
            String::new(),
            Bounds::new(110, 960, 970, 1090),
            flags_clickable(),
            Hit::Permission { allow: true },
        );
        let deny = b.rid("permission_deny_button");
        b.push(
            Some(dlg),
            "android.widget.Button",
            deny,
            "Don\u{2019}t allow".into(),
            String::new(),
            Bounds::new(110, 1110, 970, 1240),
            flags_clickable(),
            Hit::Permission { allow: false },
        );
        b.finish(TruthScreen::system("system:permission"), 0xE0_E0_F0)
    }

    fn render_anr(&self) -> Layout {
        let mut b = Builder::new("android", "android");
        let root = b.window_root(Bounds::new(60, 720, 1020, 1200));
        b.plain(
            root,
            "android.widget.TextView",
            "alertTitle",
            format!("{} isn\u{2019}t responding", self.app.label),
            Bounds::new(110, 760, 970, 860),
        );
        let close = b.rid("aerr_close");
        b.push(
            Some(root),
            "android.widget.Button",
            close,
            "Close app".into(),
            String::new(),
            Bounds::new(110, 900, 970, 1030),
            flags_clickable(),
            Hit::AnrClose,
        );
        let wait = b.rid("aerr_wait");
        b.push(
            Some(root),
            "android.widget.Button",
            wait,
            "Wait".into(),
            String::new(),
            Bounds::new(110, 1040, 970, 1170),
            flags_clickable(),
            Hit::AnrWait,
        );
        b.finish(TruthScreen::system("system:anr"), 0xD0_D0_D0)
    }

    fn render_app(&self) -> Layout {
        let Some(frame) = self.stack.last() else {
            return self.render_launcher();
        };
        let Some(screen) = self.app.screens.get(frame.screen as usize) else {
            return self.render_launcher();
        };
        let pkg = self.app.package.as_str();
        let mut b = Builder::new(pkg, pkg);
        b.salt = self.app.id_salt;
        let accent = (mix(hash_str(&screen.id)) & 0x00FF_FFFF) as u32;
        match screen.kind {
            ScreenKind::Full | ScreenKind::Web => {
                let root = b.window_root(Bounds::new(0, 0, WIDTH, HEIGHT));
                // The decor of a real activity window: action_bar_root, content, a
                // coordinator layout, then the screen's own container.
                let decor = b.plain(
                    root,
                    "android.widget.LinearLayout",
                    "android:id/action_bar_root",
                    String::new(),
                    Bounds::new(0, 0, WIDTH, HEIGHT),
                );
                let content0 = b.plain(
                    decor,
                    "android.widget.FrameLayout",
                    "android:id/content",
                    String::new(),
                    Bounds::new(0, STATUS_BAR, WIDTH, NAV_BAR_TOP),
                );
                let content = b.plain(
                    content0,
                    "androidx.coordinatorlayout.widget.CoordinatorLayout",
                    "coordinator",
                    String::new(),
                    Bounds::new(0, STATUS_BAR, WIDTH, NAV_BAR_TOP),
                );
                let layout = if screen.layout.is_empty() {
                    "root"
                } else {
                    screen.layout.as_str()
                };
                let container = b.plain(
                    content,
                    "android.view.ViewGroup",
                    layout,
                    String::new(),
                    Bounds::new(0, STATUS_BAR, WIDTH, NAV_BAR_TOP),
                );
                self.render_sections(&mut b, container, screen, STATUS_BAR, NAV_BAR_TOP, 0, WIDTH);
            }
            ScreenKind::Dialog => {
                let h: i32 = 126
                    + screen
                        .sections
                        .iter()
                        .map(|s| section_height(s, self, 2 * ITEM_H))
                        .sum::<i32>();
                let h = h.min(HEIGHT - 200);
                let top = (HEIGHT - h) / 2;
                let root = b.window_root(Bounds::new(60, top, WIDTH - 60, top + h));
                let layout = if screen.layout.is_empty() {
                    "parentPanel"
                } else {
                    screen.layout.as_str()
                };
                let dcontent = b.plain(
                    root,
                    "android.widget.FrameLayout",
                    "android:id/content",
                    String::new(),
                    Bounds::new(60, top, WIDTH - 60, top + h),
                );
                let panel = b.plain(
                    dcontent,
                    "android.widget.LinearLayout",
                    layout,
                    String::new(),
                    Bounds::new(60, top, WIDTH - 60, top + h),
                );
                // AlertDialog's panels: topPanel/title_template with the title,
                // contentPanel with the content.
                let top_panel = b.plain(
                    panel,
                    "android.widget.LinearLayout",
                    "android:id/topPanel",
                    String::new(),
                    Bounds::new(60, top, WIDTH - 60, top + 126),
                );
                let title_template = b.plain(
                    top_panel,
                    "android.widget.LinearLayout",
                    "android:id/title_template",
                    String::new(),
                    Bounds::new(60, top, WIDTH - 60, top + 126),
                );
                b.plain(
                    title_template,
                    "android.widget.TextView",
                    "android:id/alertTitle",
                    screen.title.clone(),
                    Bounds::new(110, top + 30, WIDTH - 110, top + 110),
                );
                let content_panel = b.plain(
                    panel,
                    "android.widget.FrameLayout",
                    "android:id/contentPanel",
                    String::new(),
                    Bounds::new(60, top + 126, WIDTH - 60, top + h),
                );
                self.render_sections(
                    &mut b,
                    content_panel,
                    screen,
                    top + 126,
                    top + h,
                    60,
                    WIDTH - 60,
                );
            }
            ScreenKind::Drawer => {
                let root = b.window_root(Bounds::new(0, 0, WIDTH, HEIGHT));
                let dl = b.plain(
                    root,
                    "androidx.drawerlayout.widget.DrawerLayout",
                    "drawer_layout",
                    String::new(),
                    Bounds::new(0, 0, WIDTH, HEIGHT),
                );
                let scrim = b.rid("scrim");
                b.push(
                    Some(dl),
                    "android.view.View",
                    scrim,
                    String::new(),
                    "Close navigation drawer".into(),
                    Bounds::new(0, 0, WIDTH, HEIGHT),
                    flags_clickable(),
                    Hit::Back,
                );
                let layout = if screen.layout.is_empty() {
                    "nav_view"
                } else {
                    screen.layout.as_str()
                };
                let nav = b.plain(
                    dl,
                    "com.google.android.material.navigation.NavigationView",
                    layout,
                    String::new(),
                    Bounds::new(0, 0, 840, HEIGHT),
                );
                b.plain(
                    nav,
                    "android.widget.TextView",
                    "nav_header_title",
                    self.app.label.clone(),
                    Bounds::new(40, 100, 800, 300),
                );
                self.render_sections(&mut b, nav, screen, 320, HEIGHT, 0, 840);
            }
        }
        b.finish(TruthScreen::app(screen), accent)
    }

    #[allow(clippy::too_many_arguments)]
    fn render_sections(
        &self,
        b: &mut Builder,
        parent: u32,
        screen: &SimScreen,
        top: i32,
        bottom: i32,
        left: i32,
        right: i32,
    ) {
        let Some(frame) = self.stack.last() else {
            return;
        };
        let mut bottom = bottom;
        // Bottom navigation sits at the bottom edge; everything else stacks from the top.
        for (si, sec) in screen.sections.iter().enumerate() {
            if let Section::Tabs { bottom: true, .. } = sec {
                self.render_tabs(
                    b,
                    parent,
                    sec,
                    si as u16,
                    Bounds::new(left, bottom - 126, right, bottom),
                );
                bottom -= 126;
            }
        }
        let fixed_after = |from: usize| -> i32 {
            screen.sections[from..]
                .iter()
                .filter(|s| !matches!(s, Section::List { .. }))
                .map(|s| section_height(s, self, 0))
                .sum()
        };
        let mut y = top;
        let mut parent = parent;
        for (si, sec) in screen.sections.iter().enumerate() {
            let s16 = si as u16;
            if y >= bottom {
                break;
            }
            // A web screen: the sections after the toolbar are a page in a WebView.
            if screen.kind == ScreenKind::Web && !b.web && !matches!(sec, Section::Toolbar { .. }) {
                let rid = b.rid("webview");
                parent = b.push(
                    Some(parent),
                    "android.webkit.WebView",
                    rid,
                    String::new(),
                    String::new(),
                    Bounds::new(left, y, right, bottom),
                    NodeFlags {
                        focusable: true,
                        scrollable: true,
                        ..flags_plain()
                    },
                    Hit::None,
                );
                b.web = true;
            }
            match sec {
                Section::Toolbar { nav, actions } => {
                    let bar_rid = b.rid("app_bar");
                    let app_bar = b.push(
                        Some(parent),
                        "com.google.android.material.appbar.AppBarLayout",
                        bar_rid,
                        String::new(),
                        String::new(),
                        Bounds::new(left, y, right, y + ROW_H),
                        flags_plain(),
                        Hit::None,
                    );
                    let tb_rid = b.rid("toolbar");
                    let tb = b.push(
                        Some(app_bar),
                        "android.view.ViewGroup",
                        tb_rid,
                        String::new(),
                        String::new(),
                        Bounds::new(left, y, right, y + ROW_H),
                        flags_plain(),
                        Hit::None,
                    );
                    let mut x = left;
                    if let Some(c) = nav {
                        self.render_control(
                            b,
                            tb,
                            c,
                            s16,
                            0,
                            Bounds::new(x, y, x + ROW_H, y + ROW_H),
                            screen,
                            si,
                        );
                        x += ROW_H;
                    }
                    let title_right = right - actions.len() as i32 * ROW_H;
                    b.push(
                        Some(tb),
                        "android.widget.TextView",
                        String::new(),
                        screen.title.clone(),
                        String::new(),
                        Bounds::new(x + 40, y + 30, title_right.max(x + 41), y + ROW_H - 30),
                        flags_plain(),
                        Hit::None,
                    );
                    let off = u16::from(nav.is_some());
                    for (ai, c) in actions.iter().enumerate() {
                        let ax = title_right + ai as i32 * ROW_H;
                        self.render_control(
                            b,
                            tb,
                            c,
                            s16,
                            off + ai as u16,
                            Bounds::new(ax, y, ax + ROW_H, y + ROW_H),
                            screen,
                            si,
                        );
                    }
                    y += ROW_H;
                }
                Section::Rows { controls } => {
                    for (ci, c) in controls.iter().enumerate() {
                        let h = control_height(c);
                        if y + h > bottom {
                            break;
                        }
                        self.render_control(
                            b,
                            parent,
                            c,
                            s16,
                            ci as u16,
                            Bounds::new(left, y, right, y + h),
                            screen,
                            si,
                        );
                        y += h;
                    }
                }
                Section::Text { id, text, content } => {
                    let t = match content {
                        TextContent::Static => text.clone(),
                        TextContent::Counter => {
                            // Follows the app's content epoch (cold starts, refreshes).
                            let n = if self.realism.dynamic_content {
                                mix(self.seed
                                    ^ u64::from(self.content_epoch) << 8
                                    ^ u64::from(frame.screen) << 32
                                    ^ si as u64)
                                    % 99
                                    + 1
                            } else {
                                3
                            };
                            format!("{text} {n}")
                        }
                        TextContent::Clock => {
                            // A time stamp bound when the screen was loaded.
                            let m = if self.realism.dynamic_content {
                                frame.bound_at / 60
                            } else {
                                0
                            };
                            format!("{text}{:02}:{:02}", 9 + (m / 60) % 12, m % 60)
                        }
                        TextContent::Item => {
                            let w = words(mix(self.seed ^ 0xD7 ^ u64::from(frame.arg)), 4);
                            if text.is_empty() {
                                w
                            } else {
                                format!("{text} {w}")
                            }
                        }
                    };
                    let rid = b.rid(id);
                    if *content == TextContent::Item {
                        // A detail header: hero image, title, byline and body text.
                        let header = b.plain(
                            parent,
                            "android.widget.LinearLayout",
                            "detail_header",
                            String::new(),
                            Bounds::new(left, y, right, (y + 700).min(bottom)),
                        );
                        b.plain(
                            header,
                            "android.widget.ImageView",
                            "hero_image",
                            String::new(),
                            Bounds::new(left, y, right, y + 450),
                        );
                        b.push(
                            Some(header),
                            "android.widget.TextView",
                            rid,
                            t,
                            String::new(),
                            Bounds::new(left + 40, y + 470, right - 40, y + 550),
                            flags_plain(),
                            Hit::None,
                        );
                        let by = words(mix(self.seed ^ 0xB7 ^ u64::from(frame.arg)), 2);
                        b.plain(
                            header,
                            "android.widget.TextView",
                            "byline",
                            by,
                            Bounds::new(left + 40, y + 560, right - 40, y + 610),
                        );
                        let body = words(mix(self.seed ^ 0xB0D7 ^ u64::from(frame.arg)), 8);
                        b.plain(
                            header,
                            "android.widget.TextView",
                            "body",
                            body,
                            Bounds::new(left + 40, y + 620, right - 40, y + 690),
                        );
                        y += 700;
                    } else {
                        b.push(
                            Some(parent),
                            "android.widget.TextView",
                            rid,
                            t,
                            String::new(),
                            Bounds::new(left + 40, y + 10, right - 40, y + 90),
                            flags_plain(),
                            Hit::None,
                        );
                        y += 100;
                    }
                }
                Section::List {
                    id,
                    items,
                    item,
                    ads_every,
                    feed,
                } => {
                    let after = fixed_after(si + 1);
                    let h = (bottom - y - after).max(2 * ITEM_H).min(bottom - y);
                    self.render_list(
                        b,
                        parent,
                        s16,
                        (id, *items, item, *ads_every, *feed),
                        Bounds::new(left, y, right, y + h),
                        frame,
                    );
                    y += h;
                }
                Section::Search { id, hint, .. } => {
                    let bar_rid = b.rid("search_bar");
                    let bar = b.push(
                        Some(parent),
                        "android.widget.LinearLayout",
                        bar_rid,
                        String::new(),
                        String::new(),
                        Bounds::new(left, y, right, y + ROW_H),
                        flags_plain(),
                        Hit::None,
                    );
                    let typed = frame.text_of(s16, u16::MAX);
                    let text = typed.map_or_else(|| hint.clone(), str::to_string);
                    let rid = b.rid(id);
                    let mut f = flags_clickable();
                    f.focused = typed.is_some();
                    b.push(
                        Some(bar),
                        "android.widget.EditText",
                        rid,
                        text,
                        String::new(),
                        Bounds::new(left + 30, y + 15, right - ROW_H - 10, y + ROW_H - 15),
                        f,
                        Hit::Field {
                            section: s16,
                            field: u16::MAX,
                        },
                    );
                    let go = b.rid("search_go");
                    b.push(
                        Some(bar),
                        "android.widget.ImageButton",
                        go,
                        String::new(),
                        "Search".into(),
                        Bounds::new(right - ROW_H, y, right, y + ROW_H),
                        flags_clickable(),
                        Hit::SearchGo { section: s16 },
                    );
                    y += ROW_H;
                }
                Section::Form { fields, submit } => {
                    let form_rid = b.rid("form");
                    let form = b.push(
                        Some(parent),
                        "android.widget.LinearLayout",
                        form_rid,
                        String::new(),
                        String::new(),
                        Bounds::new(
                            left,
                            y,
                            right,
                            (y + section_height(sec, self, 0)).min(bottom),
                        ),
                        flags_plain(),
                        Hit::None,
                    );
                    for (fi, field) in fields.iter().enumerate() {
                        let typed = frame.text_of(s16, fi as u16);
                        let text = match typed {
                            Some(t) if field.password => "\u{2022}".repeat(t.chars().count()),
                            Some(t) => t.to_string(),
                            None => field.hint.clone(),
                        };
                        let mut f = flags_clickable();
                        f.password = field.password;
                        f.focused = typed.is_some();
                        let rid = b.rid(&field.id);
                        b.push(
                            Some(form),
                            "android.widget.EditText",
                            rid,
                            text,
                            String::new(),
                            Bounds::new(left + 40, y + 10, right - 40, y + ROW_H - 10),
                            f,
                            Hit::Field {
                                section: s16,
                                field: fi as u16,
                            },
                        );
                        y += ROW_H;
                    }
                    if frame.error {
                        let rid = b.rid("error_text");
                        b.push(
                            Some(form),
                            "android.widget.TextView",
                            rid,
                            "Incorrect email or password".into(),
                            String::new(),
                            Bounds::new(left + 40, y, right - 40, y + 70),
                            flags_plain(),
                            Hit::None,
                        );
                    }
                    y += 80;
                    self.render_control(
                        b,
                        form,
                        submit,
                        s16,
                        0,
                        Bounds::new(left + 40, y, right - 40, y + ROW_H),
                        screen,
                        si,
                    );
                    y += ROW_H;
                }
                Section::Banner { id, text, package } => {
                    if !self.realism.distraction {
                        continue;
                    }
                    let rid = b.rid(id);
                    let ad = b.push(
                        Some(parent),
                        "android.widget.FrameLayout",
                        rid,
                        String::new(),
                        "Advertisement".into(),
                        Bounds::new(left, y, right, y + 150),
                        flags_clickable(),
                        Hit::Ad {
                            package: package.clone(),
                        },
                    );
                    b.plain(
                        ad,
                        "android.widget.TextView",
                        "ad_headline",
                        text.clone(),
                        Bounds::new(left + 30, y + 20, right - 30, y + 90),
                    );
                    b.plain(
                        ad,
                        "android.widget.TextView",
                        "ad_label",
                        "Ad".into(),
                        Bounds::new(right - 120, y + 100, right - 30, y + 140),
                    );
                    y += 150;
                }
                Section::Tabs { bottom: false, .. } => {
                    self.render_tabs(b, parent, sec, s16, Bounds::new(left, y, right, y + 126));
                    y += 126;
                }
                Section::Tabs { bottom: true, .. } => {}
            }
        }
    }

    #[allow(clippy::many_single_char_names)]
    fn render_tabs(&self, b: &mut Builder, parent: u32, sec: &Section, s16: u16, bounds: Bounds) {
        let Section::Tabs {
            id,
            bottom,
            items,
            selected,
        } = sec
        else {
            return;
        };
        let (bar_class, item_class) = if *bottom {
            (
                "com.google.android.material.bottomnavigation.BottomNavigationView",
                "com.google.android.material.bottomnavigation.BottomNavigationItemView",
            )
        } else {
            (
                "com.google.android.material.tabs.TabLayout",
                "android.widget.LinearLayout",
            )
        };
        let rid = b.rid(id);
        let bar = b.push(
            Some(parent),
            bar_class,
            rid,
            String::new(),
            String::new(),
            bounds,
            flags_plain(),
            Hit::None,
        );
        let n = items.len().max(1) as i32;
        let w = bounds.width() / n;
        for (i, c) in items.iter().enumerate() {
            let x = bounds.left + i as i32 * w;
            let mut f = flags_clickable();
            f.selected = self.realism.selected_state && i == *selected;
            let rid = b.rid(&c.id);
            let label = if c.text.is_empty() {
                c.desc.clone()
            } else {
                c.text.clone()
            };
            let it = b.push(
                Some(bar),
                item_class,
                rid,
                String::new(),
                label.clone(),
                Bounds::new(x, bounds.top, x + w, bounds.bottom),
                f,
                Hit::Control {
                    section: s16,
                    control: i as u16,
                },
            );
            let mut lf = flags_plain();
            lf.selected = f.selected;
            let lrid = b.rid(if *bottom {
                "navigation_bar_item_large_label_view"
            } else {
                "tab_text"
            });
            b.push(
                Some(it),
                "android.widget.TextView",
                lrid,
                label,
                String::new(),
                Bounds::new(x + 10, bounds.top + 60, x + w - 10, bounds.bottom - 10),
                lf,
                Hit::None,
            );
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn render_control(
        &self,
        b: &mut Builder,
        parent: u32,
        c: &super::model::Control,
        section: u16,
        control: u16,
        bounds: Bounds,
        screen: &SimScreen,
        si: usize,
    ) {
        let hit = Hit::Control { section, control };
        let rid = b.rid(&c.id);
        // In a drawer, the item leading to the screen below is checked/selected.
        let below_selected = screen.kind == ScreenKind::Drawer
            && self.realism.selected_state
            && c.on_tap.target().is_some_and(|t| {
                self.stack
                    .len()
                    .checked_sub(2)
                    .and_then(|i| self.stack.get(i))
                    .and_then(|f| self.app.screens.get(f.screen as usize))
                    .is_some_and(|below| below.id == t)
            });
        let on = self.toggled(screen, si, control);
        let text = self.control_text(c, screen, section, control);
        match c.class {
            ControlClass::Button => {
                b.push(
                    Some(parent),
                    "android.widget.Button",
                    rid,
                    text.clone(),
                    c.desc.clone(),
                    bounds,
                    flags_clickable(),
                    hit,
                );
            }
            ControlClass::Icon => {
                b.push(
                    Some(parent),
                    "android.widget.ImageButton",
                    rid,
                    String::new(),
                    if c.desc.is_empty() {
                        text.clone()
                    } else {
                        c.desc.clone()
                    },
                    bounds,
                    flags_clickable(),
                    hit,
                );
            }
            ControlClass::Link => {
                b.push(
                    Some(parent),
                    "android.widget.TextView",
                    rid,
                    text.clone(),
                    c.desc.clone(),
                    bounds,
                    flags_clickable(),
                    hit,
                );
            }
            ControlClass::Checkbox => {
                let mut f = flags_clickable();
                f.checkable = true;
                f.checked = on;
                b.push(
                    Some(parent),
                    "android.widget.CheckBox",
                    rid,
                    text.clone(),
                    c.desc.clone(),
                    bounds,
                    f,
                    hit,
                );
            }
            ControlClass::Tab => {
                let mut f = flags_clickable();
                f.selected = below_selected;
                b.push(
                    Some(parent),
                    "android.widget.LinearLayout",
                    rid,
                    String::new(),
                    text.clone(),
                    bounds,
                    f,
                    hit,
                );
            }
            ControlClass::Row | ControlClass::Switch => {
                if screen.kind == ScreenKind::Drawer {
                    let mut f = flags_clickable();
                    f.checkable = true;
                    f.checked = below_selected;
                    f.selected = below_selected;
                    b.push(
                        Some(parent),
                        "android.widget.CheckedTextView",
                        rid,
                        text.clone(),
                        c.desc.clone(),
                        bounds,
                        f,
                        hit,
                    );
                    return;
                }
                // A preference row as AndroidX draws it: icon frame, title and
                // summary in a RelativeLayout, widget frame with the switch.
                let row = b.push(
                    Some(parent),
                    "android.widget.LinearLayout",
                    rid,
                    String::new(),
                    c.desc.clone(),
                    bounds,
                    flags_clickable(),
                    hit,
                );
                let (t, bt) = (bounds.top, bounds.bottom);
                let frame = b.plain(
                    row,
                    "android.widget.LinearLayout",
                    "icon_frame",
                    String::new(),
                    Bounds::new(bounds.left, t, bounds.left + 120, bt),
                );
                b.plain(
                    frame,
                    "android.widget.ImageView",
                    "android:id/icon",
                    String::new(),
                    Bounds::new(bounds.left + 36, t + 40, bounds.left + 96, bt - 40),
                );
                let texts = b.plain(
                    row,
                    "android.widget.RelativeLayout",
                    "",
                    String::new(),
                    Bounds::new(bounds.left + 120, t, bounds.right - 220, bt),
                );
                b.plain(
                    texts,
                    "android.widget.TextView",
                    "android:id/title",
                    text.clone(),
                    Bounds::new(bounds.left + 120, t + 20, bounds.right - 220, t + 85),
                );
                if !c.desc.is_empty() {
                    b.plain(
                        texts,
                        "android.widget.TextView",
                        "android:id/summary",
                        c.desc.clone(),
                        Bounds::new(bounds.left + 120, t + 85, bounds.right - 220, bt - 15),
                    );
                }
                if c.class == ControlClass::Switch {
                    let wf = b.plain(
                        row,
                        "android.widget.LinearLayout",
                        "android:id/widget_frame",
                        String::new(),
                        Bounds::new(bounds.right - 220, t, bounds.right, bt),
                    );
                    let mut f = flags_plain();
                    f.checkable = true;
                    f.checked = on;
                    f.focusable = true;
                    b.push(
                        Some(wf),
                        "android.widget.Switch",
                        "android:id/switch_widget".into(),
                        if on { "ON".into() } else { "OFF".into() },
                        String::new(),
                        Bounds::new(bounds.right - 200, t + 30, bounds.right - 48, bt - 30),
                        f,
                        Hit::None,
                    );
                }
            }
        }
    }

    /// A control's text; a counter stepper's ([`Effect::Step`]) shows its value, as
    /// stepped for the item the screen shows.
    fn control_text(
        &self,
        c: &super::model::Control,
        screen: &SimScreen,
        section: u16,
        control: u16,
    ) -> String {
        let super::model::Effect::Step { by, from, suffix } = &c.on_tap else {
            return c.text.clone();
        };
        let idx = self
            .index
            .get(screen.id.as_str())
            .copied()
            .unwrap_or(u32::MAX);
        let arg = self
            .stack
            .iter()
            .rev()
            .find(|f| f.screen == idx)
            .map_or(0, |f| f.arg);
        let taps = self
            .stepped
            .get(&(idx, arg, section, control))
            .copied()
            .unwrap_or(0);
        let value = from.saturating_add(by.saturating_mul(taps));
        if c.text.is_empty() {
            format!("{value}{suffix}")
        } else {
            format!("{} {value}{suffix}", c.text)
        }
    }

    fn toggled(&self, screen: &SimScreen, si: usize, control: u16) -> bool {
        let idx = self
            .index
            .get(screen.id.as_str())
            .copied()
            .unwrap_or(u32::MAX);
        self.toggles.contains(&(idx, si as u16, control))
    }

    fn render_list(
        &self,
        b: &mut Builder,
        parent: u32,
        s16: u16,
        spec: (&String, u32, &super::model::ItemTemplate, u32, bool),
        bounds: Bounds,
        frame: &super::device::Frame,
    ) {
        let (id, items, item, ads_every, feed) = spec;
        let items = if self.realism.homogeneous_lists {
            items
        } else {
            items.min(2)
        };
        let ads_every = if self.realism.distraction {
            ads_every
        } else {
            0
        };
        let positions = list_positions(items, ads_every);
        let visible = (bounds.height() / ITEM_H).max(1) as u32;
        let rid = b.rid(id);
        let mut f = flags_plain();
        f.scrollable = positions > visible;
        f.focusable = true;
        let list = b.push(
            Some(parent),
            "androidx.recyclerview.widget.RecyclerView",
            rid,
            String::new(),
            String::new(),
            bounds,
            f,
            Hit::Scroll {
                section: s16,
                positions,
                visible,
            },
        );
        // A feed shows its newest items first; a position keeps its item (and texts)
        // until new items are prepended (see `Feed`).
        let key = (frame.screen, s16);
        let feed_state = if feed && self.realism.dynamic_content {
            self.feeds.get(&key)
        } else {
            None
        };
        let dynamic = feed_state.is_some();
        let salt = self.feed_salt(key);
        let start = frame.scroll.min(positions.saturating_sub(visible));
        let mut y = bounds.top;
        for p in start..positions {
            if y + ITEM_H > bounds.bottom + ITEM_H / 2 {
                break; // a half-visible last card is still in the dump, as on a device
            }
            let ib = Bounds::new(
                bounds.left,
                y,
                bounds.right,
                (y + ITEM_H).min(bounds.bottom),
            );
            match position_item(p, ads_every) {
                None => {
                    // Ads rotate with the feed's content epoch.
                    let epoch = feed_state.map_or(0, |f| u64::from(f.epoch));
                    let h = mix(self.seed ^ u64::from(p) ^ epoch << 20);
                    let ad = b.push(
                        Some(list),
                        "android.widget.FrameLayout",
                        b.rid("ad_card"),
                        String::new(),
                        "Sponsored".into(),
                        ib,
                        flags_clickable(),
                        Hit::Ad {
                            package: STORE_PACKAGE.into(),
                        },
                    );
                    b.plain(
                        ad,
                        "android.widget.TextView",
                        "ad_badge",
                        "Sponsored".into(),
                        Bounds::new(ib.left + 40, ib.top + 20, ib.left + 300, ib.top + 70),
                    );
                    b.plain(
                        ad,
                        "android.widget.TextView",
                        "ad_title",
                        words(h, 3),
                        Bounds::new(ib.left + 40, ib.top + 80, ib.right - 300, ib.top + 150),
                    );
                    let cta = b.rid("ad_cta");
                    b.push(
                        Some(ad),
                        "android.widget.Button",
                        cta,
                        "Install".into(),
                        String::new(),
                        Bounds::new(ib.right - 280, ib.top + 60, ib.right - 40, ib.top + 170),
                        flags_clickable(),
                        Hit::Ad {
                            package: STORE_PACKAGE.into(),
                        },
                    );
                }
                Some(k) => {
                    // In a feed, `shown` is the item id (publication order).
                    let shown = match feed_state {
                        Some(f) => f.head.saturating_sub(k + 1),
                        None => k,
                    };
                    let title = if dynamic {
                        words(mix(salt ^ u64::from(shown) << 32), 4)
                    } else {
                        format!("{} {}", item.title, shown + 1)
                    };
                    let (flags, hit) = if item.opens.is_some() {
                        (
                            flags_clickable(),
                            Hit::Item {
                                section: s16,
                                item: shown,
                            },
                        )
                    } else {
                        (flags_plain(), Hit::None)
                    };
                    let rid = b.rid(&item.id);
                    let card = b.push(
                        Some(list),
                        "android.view.ViewGroup",
                        rid,
                        String::new(),
                        String::new(),
                        ib,
                        flags,
                        hit,
                    );
                    let mut tx = ib.left + 40;
                    if item.image {
                        b.plain(
                            card,
                            "android.widget.ImageView",
                            "thumbnail",
                            String::new(),
                            Bounds::new(ib.left + 30, ib.top + 20, ib.left + 210, ib.top + 200),
                        );
                        tx = ib.left + 240;
                    }
                    b.plain(
                        card,
                        "android.widget.TextView",
                        "item_title",
                        title,
                        Bounds::new(tx, ib.top + 30, ib.right - 40, ib.top + 100),
                    );
                    if item.subtitle {
                        let sub = match feed_state {
                            Some(f) => super::device::relative_time(
                                frame.bound_at as i64 - f.posted_at(shown, salt),
                            ),
                            None => words(mix(self.seed ^ 0xAB ^ u64::from(shown)), 3),
                        };
                        b.plain(
                            card,
                            "android.widget.TextView",
                            "item_subtitle",
                            sub,
                            Bounds::new(tx, ib.top + 110, ib.right - 40, ib.top + 170),
                        );
                        let meta = b.plain(
                            card,
                            "android.widget.LinearLayout",
                            "item_meta",
                            String::new(),
                            Bounds::new(
                                ib.right - 260,
                                ib.top + 170,
                                ib.right - 40,
                                ib.bottom.min(ib.top + 215),
                            ),
                        );
                        for icon in ["ic_like", "ic_comment"] {
                            b.plain(
                                meta,
                                "android.widget.ImageView",
                                icon,
                                String::new(),
                                Bounds::new(
                                    ib.right - 250,
                                    ib.top + 172,
                                    ib.right - 150,
                                    ib.bottom.min(ib.top + 212),
                                ),
                            );
                        }
                    }
                }
            }
            y += ITEM_H;
        }
    }
}

/// Number of display positions of a list with `items` items and an ad after every
/// `ads_every` items.
pub(crate) fn list_positions(items: u32, ads_every: u32) -> u32 {
    items + items.checked_div(ads_every).unwrap_or(0)
}

/// The item at display position `p` (`None`: an ad card).
pub(crate) fn position_item(p: u32, ads_every: u32) -> Option<u32> {
    if ads_every == 0 {
        return Some(p);
    }
    let block = ads_every + 1;
    if (p + 1) % block == 0 {
        None
    } else {
        Some(p - p / block)
    }
}

fn render_external(package: &str) -> Layout {
    let mut b = Builder::new(package, package);
    let root = b.window_root(Bounds::new(0, 0, WIDTH, HEIGHT));
    let up = b.rid("navigation_up");
    b.push(
        Some(root),
        "android.widget.ImageButton",
        up,
        String::new(),
        "Navigate up".into(),
        Bounds::new(0, STATUS_BAR, ROW_H, STATUS_BAR + ROW_H),
        flags_clickable(),
        Hit::Back,
    );
    b.plain(
        root,
        "android.widget.TextView",
        "title",
        "Sponsored app".into(),
        Bounds::new(200, 300, 900, 400),
    );
    let install = b.rid("install_button");
    b.push(
        Some(root),
        "android.widget.Button",
        install,
        "Install".into(),
        String::new(),
        Bounds::new(200, 500, 900, 640),
        flags_clickable(),
        Hit::None,
    );
    b.finish(
        TruthScreen::system(&format!("external:{package}")),
        0x20_A0_60,
    )
}

/// Draws a screenshot of a layout as PNG bytes: flat panels per view, an accent colour
/// per functional screen, text as bars whose lengths follow the text. Different
/// screens look different; recaptures differ only where text changed.
#[allow(clippy::many_single_char_names)]
pub(crate) fn screenshot_png(layout: &Layout) -> Option<Vec<u8>> {
    use image::{ImageEncoder, Rgb, RgbImage};
    let (w, h) = (WIDTH as u32, HEIGHT as u32);
    let accent = layout.accent;
    let rgb = |c: u32| Rgb([(c >> 16) as u8, (c >> 8) as u8, c as u8]);
    let light = |c: u32| {
        let f = |v: u32| 200 + (v & 0xFF) / 5;
        (f(c >> 16) << 16) | (f(c >> 8) << 8) | f(c)
    };
    let mut img = RgbImage::from_pixel(w, h, rgb(light(accent)));
    let fill = |img: &mut RgbImage, bnd: Bounds, c: Rgb<u8>| {
        let l = bnd.left.clamp(0, WIDTH) as u32;
        let r = bnd.right.clamp(0, WIDTH) as u32;
        let t = bnd.top.clamp(0, HEIGHT) as u32;
        let bt = bnd.bottom.clamp(0, HEIGHT) as u32;
        for y in t..bt {
            for x in l..r {
                img.put_pixel(x, y, c);
            }
        }
    };
    // Status bar.
    fill(
        &mut img,
        Bounds::new(0, 0, WIDTH, STATUS_BAR),
        Rgb([20, 20, 20]),
    );
    for n in &layout.screen.nodes {
        let b = n.bounds;
        let class = n.class.rsplit('.').next().unwrap_or("");
        let colour = match class {
            "ViewGroup" if n.resource_id.ends_with(":id/toolbar") => Some(rgb(accent)),
            "Button" => Some(rgb(accent ^ 0x0040_4040)),
            "ImageButton" | "ImageView" => Some(rgb((accent >> 1) & 0x007F_7F7F)),
            "EditText" => Some(Rgb([250, 250, 250])),
            "BottomNavigationView" | "TabLayout" => Some(Rgb([245, 245, 245])),
            "BottomNavigationItemView" if n.flags.selected => {
                Some(rgb(light(accent ^ 0x0030_3030)))
            }
            "FrameLayout" if n.content_desc == "Sponsored" || n.content_desc == "Advertisement" => {
                Some(Rgb([255, 236, 179]))
            }
            "Switch" => Some(if n.flags.checked {
                rgb(accent)
            } else {
                Rgb([180, 180, 180])
            }),
            "LinearLayout" if n.flags.clickable => Some(Rgb([252, 252, 252])),
            "ViewGroup" if n.flags.clickable => Some(Rgb([255, 255, 255])),
            "FrameLayout" if n.parent.is_none() && b.left > 0 => Some(Rgb([255, 255, 255])),
            _ => None,
        };
        if let Some(c) = colour {
            // 4-pixel inset so neighbouring panels stay visible as separate shapes.
            let inset = if b.width() > 16 && b.height() > 16 {
                4
            } else {
                0
            };
            fill(
                &mut img,
                Bounds::new(
                    b.left + inset,
                    b.top + inset,
                    b.right - inset,
                    b.bottom - inset,
                ),
                c,
            );
        }
        let text = if n.text.is_empty() {
            &n.content_desc
        } else {
            &n.text
        };
        if !text.is_empty() && b.height() > 20 {
            // One bar per word, length by word length, so content changes move few pixels.
            let mut x = b.left + 24;
            let y = b.top + b.height() / 2 - 12;
            for word in text.split_whitespace().take(8) {
                let len = (word.chars().count() as i32 * 18).min(300);
                if x + len > b.right - 12 {
                    break;
                }
                fill(
                    &mut img,
                    Bounds::new(x, y, x + len, y + 24),
                    Rgb([60, 60, 60]),
                );
                x += len + 18;
            }
        }
    }
    let mut out = Vec::new();
    let enc = image::codecs::png::PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    );
    enc.write_image(img.as_raw(), w, h, image::ExtendedColorType::Rgb8)
        .ok()?;
    Some(out)
}

/// Appends `s` escaped for an XML attribute, exactly as [`sage_graph::escape`] does
/// (without allocating when there is nothing to escape).
fn escape_into(out: &mut String, s: &str) {
    if !s
        .bytes()
        .any(|b| matches!(b, b'&' | b'<' | b'>' | b'"' | b'\'') || b < 0x20)
    {
        out.push_str(s);
        return;
    }
    out.push_str(&sage_graph::escape(s));
}

fn push_int(out: &mut String, v: i64) {
    let mut buf = [0u8; 24];
    let mut i = buf.len();
    let neg = v < 0;
    let mut n = v.unsigned_abs();
    loop {
        i -= 1;
        buf[i] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    if neg {
        i -= 1;
        buf[i] = b'-';
    }
    // Only ASCII digits and '-' were written.
    out.push_str(std::str::from_utf8(&buf[i..]).unwrap_or("0"));
}

/// The uiautomator XML of `screen`, byte for byte what [`Screen::to_xml`] writes, about
/// three times faster (no per-attribute formatting or allocation); the simulator's hot path.
pub(crate) fn to_xml(screen: &Screen) -> String {
    let mut out = String::with_capacity(screen.nodes.len() * 400 + 128);
    out.push_str("<?xml version='1.0' encoding='UTF-8' standalone='yes' ?>");
    out.push_str("<hierarchy rotation=\"");
    push_int(&mut out, i64::from(screen.rotation));
    out.push_str("\">");
    let tf = |b: bool| if b { "true" } else { "false" };
    // (node, closing, index among its siblings)
    let mut stack: Vec<(u32, bool, usize)> =
        screen.roots.iter().rev().map(|r| (*r, false, 0)).collect();
    // Window roots have index 0, as in `Screen::to_xml`.
    while let Some((i, closing, index)) = stack.pop() {
        let Some(n) = screen.nodes.get(i as usize) else {
            continue;
        };
        if closing {
            out.push_str("</node>");
            continue;
        }
        let f = &n.flags;
        out.push_str("<node index=\"");
        push_int(&mut out, index as i64);
        out.push_str("\" text=\"");
        escape_into(&mut out, &n.text);
        out.push_str("\" resource-id=\"");
        escape_into(&mut out, &n.resource_id);
        out.push_str("\" class=\"");
        escape_into(&mut out, &n.class);
        out.push_str("\" package=\"");
        escape_into(&mut out, &n.package);
        out.push_str("\" content-desc=\"");
        escape_into(&mut out, &n.content_desc);
        for (name, v) in [
            ("\" checkable=\"", f.checkable),
            ("\" checked=\"", f.checked),
            ("\" clickable=\"", f.clickable),
            ("\" enabled=\"", f.enabled),
            ("\" focusable=\"", f.focusable),
            ("\" focused=\"", f.focused),
            ("\" scrollable=\"", f.scrollable),
            ("\" long-clickable=\"", f.long_clickable),
            ("\" password=\"", f.password),
            ("\" selected=\"", f.selected),
        ] {
            out.push_str(name);
            out.push_str(tf(v));
        }
        out.push('"');
        if let Some(v) = f.visible_to_user {
            out.push_str(" visible-to-user=\"");
            out.push_str(tf(v));
            out.push('"');
        }
        out.push_str(" bounds=\"[");
        push_int(&mut out, i64::from(n.bounds.left));
        out.push(',');
        push_int(&mut out, i64::from(n.bounds.top));
        out.push_str("][");
        push_int(&mut out, i64::from(n.bounds.right));
        out.push(',');
        push_int(&mut out, i64::from(n.bounds.bottom));
        out.push_str("]\"");
        if n.children.is_empty() {
            out.push_str(" />");
        } else {
            out.push('>');
            stack.push((i, true, 0));
            for (k, c) in n.children.iter().enumerate().rev() {
                stack.push((*c, false, k));
            }
        }
    }
    out.push_str("</hierarchy>");
    out
}
