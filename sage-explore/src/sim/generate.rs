//! The app generator: realistic size and shape, deterministic per seed.

use std::collections::HashSet;

use rand::seq::IndexedRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::model::{
    BackRule, Control, ControlClass, Effect, Field, Intro, ItemTemplate, Realism,
    SIM_FORMAT_VERSION, ScreenKind, ScreenRole, Section, SimApp, SimScreen, TextContent,
};
use super::render::{STORE_PACKAGE, mix};
use crate::error::{ExploreError, ExploreResult};

/// Smallest accepted `screens` for [`generate`].
pub const MIN_SCREENS: usize = 40;
/// Largest accepted `screens` for [`generate`].
pub const MAX_SCREENS: usize = 2000;
/// The number of functional screens `sage sim generate` uses without `--screens`.
pub const DEFAULT_SCREENS: usize = 120;

const BRANDS: &[&str] = &[
    "lumen", "nimbus", "orbit", "tandem", "quill", "harbor", "vista", "cobalt", "ember", "juniper",
    "atlas", "pebble", "meridian", "sprout", "kestrel", "fathom",
];
const KINDS: &[(&str, &str, &str)] = &[
    // (package kind, feed item noun, detail action)
    ("shop", "Product", "Add to cart"),
    ("news", "Article", "Read later"),
    ("music", "Track", "Play"),
    ("fitness", "Workout", "Start"),
    ("travel", "Trip", "Book"),
    ("social", "Post", "Like"),
    ("recipes", "Recipe", "Cook"),
    ("events", "Event", "RSVP"),
    ("video", "Video", "Watch"),
    ("learn", "Lesson", "Enroll"),
];
const AREAS: &[&str] = &[
    "Wallet",
    "Offers",
    "Rewards",
    "Orders",
    "Community",
    "Challenges",
    "Playlists",
    "Podcasts",
    "Stores",
    "Deals",
    "Coupons",
    "Gift cards",
    "Friends",
    "Groups",
    "Messages",
    "Calendar",
    "Reminders",
    "Goals",
    "Workouts",
    "Trips",
    "Bookings",
    "Tickets",
    "Maps",
    "Weather",
    "Courses",
    "Badges",
    "Marketplace",
    "Jobs",
    "Forums",
    "Photos",
    "Albums",
    "Stories",
    "Live",
    "Radio",
    "Collections",
    "Creators",
    "Clubs",
    "Lists",
    "Journal",
    "Insights",
];
const SETTINGS_CATEGORIES: &[&str] = &[
    "Notifications",
    "Privacy",
    "Account",
    "Appearance",
    "Language and region",
    "Data and storage",
    "Accessibility",
    "Security",
    "Playback",
    "Downloads",
    "Sync",
    "Advanced",
];
const PAGES: &[&str] = &[
    "Sound",
    "Vibration",
    "Email alerts",
    "Push alerts",
    "Quiet hours",
    "Theme",
    "Font size",
    "Dark mode",
    "Cache",
    "Backup",
    "Two-step verification",
    "Blocked users",
    "Ad preferences",
    "Location",
    "Permissions",
    "Autoplay",
    "Quality",
    "Storage location",
    "Wi-Fi only",
    "Experimental features",
    "Developer options",
    "Reset",
    "Export data",
    "Import data",
    "Connected apps",
    "Devices",
    "Sessions",
    "History",
    "Cookies",
    "Personalization",
    "Contacts",
    "Reminders",
    "Units",
    "Time zone",
    "Keyboard",
    "Gestures",
    "Shortcuts",
    "Widgets",
    "Battery",
    "Offline mode",
    "Feedback",
    "Beta program",
    "Linked accounts",
    "Payments",
    "Subscriptions",
    "Family",
    "Parental controls",
    "Visibility",
    "Mentions",
    "Tags",
    "Filters",
    "Sorting",
    "Layout",
    "Start page",
    "Sharing",
    "Legal",
    "Terms",
    "Open source",
    "Diagnostics",
    "Labs",
];
const TOGGLES: &[&str] = &[
    "Enable",
    "Show previews",
    "Use cellular data",
    "Auto update",
    "Show badges",
    "Sync automatically",
    "Remember me",
    "Allow sharing",
    "Send usage data",
    "Compact view",
    "Sound effects",
    "Haptic feedback",
];
/// The browser an in-app browser's "Open in browser" leaves to.
const BROWSER_PACKAGE: &str = "com.android.chrome";
const UTILITY_KINDS: &[(&str, &str, &str)] = &[
    // (package kind, record noun, record action)
    ("scanner", "Scan", "Export"),
    ("notes", "Note", "Edit"),
    ("vpn", "Connection", "Reconnect"),
    ("cleaner", "Report", "Clean again"),
    ("files", "File", "Open"),
    ("converter", "Conversion", "Copy result"),
    ("backup", "Backup", "Restore"),
];
const TOOLS: &[&str] = &[
    "Converter",
    "Scanner",
    "Calculator",
    "Timer",
    "Cleaner",
    "Compressor",
    "QR codes",
    "Password generator",
    "File manager",
    "Battery saver",
    "Speed test",
    "Translator",
    "Recorder",
    "Flashlight",
    "Stopwatch",
    "Level",
];
const ONBOARDING: &[(&str, &str)] = &[
    ("Welcome", "Everything you need, in one place."),
    ("Stay in the loop", "Get updates on what matters to you."),
    ("Pick your interests", "We will tailor the app to them."),
    ("Your privacy", "You decide what is shared."),
    ("You are all set", "Start exploring now."),
];
const FIELDS: &[&str] = &[
    "Name",
    "Email",
    "Phone",
    "Address",
    "City",
    "Postal code",
    "Note",
    "Nickname",
];

/// The structure of a generated app, as real apps differ (see docs/simulator.md).
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum Archetype {
    /// Bottom navigation (3-4 tabs), a home feed, a drawer, search, a settings tree
    /// and feature areas (the default).
    #[default]
    Tabs,
    /// No bottom navigation: the drawer is the only way between the top-level screens.
    Drawer,
    /// A tabs app whose first start shows 3-5 onboarding pages (skip, next, get
    /// started) before home; once home was reached, starts open on home.
    Onboarding,
    /// Every start opens a welcome screen: sign in, create an account, or continue as
    /// a guest to a tabs app.
    LoginFirst,
    /// A tool app with no feed, tabs or drawer: a home screen of tools, mostly
    /// settings pages and forms behind them, a history list.
    Utility,
    /// A content app whose articles and help pages open in a web view (a `web`
    /// screen: native toolbar, web content without resource-ids).
    Webview,
}

impl Archetype {
    /// Every archetype, in the order `mixed` cycles through them.
    pub const ALL: [Archetype; 6] = [
        Archetype::Tabs,
        Archetype::Drawer,
        Archetype::Onboarding,
        Archetype::LoginFirst,
        Archetype::Utility,
        Archetype::Webview,
    ];

    /// The name used on the command line and in `app.json`.
    pub fn name(self) -> &'static str {
        match self {
            Archetype::Tabs => "tabs",
            Archetype::Drawer => "drawer",
            Archetype::Onboarding => "onboarding",
            Archetype::LoginFirst => "login-first",
            Archetype::Utility => "utility",
            Archetype::Webview => "webview",
        }
    }

    /// The archetype named `name` (`login_first` is accepted for `login-first`).
    pub fn from_name(name: &str) -> Option<Self> {
        let n = name.trim().replace('_', "-");
        Self::ALL.into_iter().find(|a| a.name() == n)
    }

    /// The archetype of app `seed` in a mixed set: seeds 1, 2, 3, ... cycle through
    /// [`Archetype::ALL`] (seed 1 is `tabs`, seed 7 `tabs` again).
    pub fn mixed(seed: u64) -> Self {
        Self::ALL[(seed.wrapping_sub(1) % Self::ALL.len() as u64) as usize]
    }

    /// Whether this is the default (`tabs`).
    #[allow(clippy::trivially_copy_pass_by_ref)] // serde's skip_serializing_if takes a reference
    pub fn is_default(&self) -> bool {
        *self == Archetype::Tabs
    }
}

impl std::fmt::Display for Archetype {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Which archetype each app of a set gets: one for all, or `mixed` (by seed, see
/// [`Archetype::mixed`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ArchetypeChoice {
    /// Every app has this archetype.
    One(Archetype),
    /// App `seed` has [`Archetype::mixed`]`(seed)`.
    #[default]
    Mixed,
}

impl ArchetypeChoice {
    /// `mixed` or an archetype name.
    ///
    /// # Errors
    /// [`ExploreError::Parameter`] listing the names when `name` is none of them.
    pub fn parse(name: &str) -> ExploreResult<Self> {
        if name.trim() == "mixed" {
            return Ok(ArchetypeChoice::Mixed);
        }
        Archetype::from_name(name)
            .map(ArchetypeChoice::One)
            .ok_or_else(|| {
                ExploreError::Parameter(format!(
                    "archetype {name:?} is unknown (known: mixed, {})",
                    Archetype::ALL.map(Archetype::name).join(", ")
                ))
            })
    }

    /// The archetype of app `seed`.
    pub fn of(self, seed: u64) -> Archetype {
        match self {
            ArchetypeChoice::One(a) => a,
            ArchetypeChoice::Mixed => Archetype::mixed(seed),
        }
    }

    /// `mixed` or the archetype's name.
    pub fn name(self) -> &'static str {
        match self {
            ArchetypeChoice::One(a) => a.name(),
            ArchetypeChoice::Mixed => "mixed",
        }
    }
}

/// Parses the part of an app spec after `sim:gen:`: `SEED` (a `tabs` app),
/// `ARCHETYPE:SEED` or `mixed:SEED` (the archetype [`Archetype::mixed`] gives the seed).
///
/// # Errors
/// [`ExploreError::Parameter`] naming the seed that is not a number or the unknown
/// archetype.
pub fn parse_gen_spec(spec: &str) -> ExploreResult<(Archetype, u64)> {
    let (choice, seed) = match spec.rsplit_once(':') {
        Some((name, seed)) => (ArchetypeChoice::parse(name)?, seed),
        None => (ArchetypeChoice::One(Archetype::Tabs), spec),
    };
    let seed: u64 = seed.trim().parse().map_err(|_| {
        ExploreError::Parameter(format!(
            "sim:gen:{spec}: the seed {seed:?} is not a number (expected sim:gen:SEED or sim:gen:ARCHETYPE:SEED)"
        ))
    })?;
    Ok((choice.of(seed), seed))
}

fn slug(s: &str) -> String {
    let mut out = String::new();
    for c in s.chars() {
        if c.is_ascii_alphanumeric() {
            out.push(c.to_ascii_lowercase());
        } else if !out.ends_with('_') && !out.is_empty() {
            out.push('_');
        }
    }
    out.trim_end_matches('_').to_string()
}

fn camel(s: &str) -> String {
    s.split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(|w| {
            let mut c = w.chars();
            c.next()
                .map(|f| f.to_ascii_uppercase().to_string() + c.as_str())
                .unwrap_or_default()
        })
        .collect()
}

fn up() -> Control {
    Control {
        id: String::new(),
        class: ControlClass::Icon,
        text: String::new(),
        desc: "Navigate up".into(),
        on_tap: Effect::Back,
    }
}

fn row(text: &str, on_tap: Effect) -> Control {
    Control {
        id: format!("row_{}", slug(text)),
        class: ControlClass::Row,
        text: text.into(),
        desc: String::new(),
        on_tap,
    }
}

fn button(id: &str, text: &str, on_tap: Effect) -> Control {
    Control {
        id: id.into(),
        class: ControlClass::Button,
        text: text.into(),
        desc: String::new(),
        on_tap,
    }
}

fn icon(id: &str, desc: &str, on_tap: Effect) -> Control {
    Control {
        id: id.into(),
        class: ControlClass::Icon,
        text: String::new(),
        desc: desc.into(),
        on_tap,
    }
}

fn open(id: &str) -> Effect {
    Effect::Open { screen: id.into() }
}

struct Gen {
    rng: ChaCha8Rng,
    activity_prefix: String,
    screens: Vec<SimScreen>,
    activities: Vec<String>,
    ids: HashSet<String>,
    noun: &'static str,
    verb: &'static str,
    share: String,
    /// Detail and text pages are web pages ([`ScreenKind::Web`]).
    web: bool,
}

impl Gen {
    fn uid(&mut self, base: &str) -> String {
        let mut id = base.to_string();
        let mut n = 2;
        while self.ids.contains(&id) {
            id = format!("{base}_{n}");
            n += 1;
        }
        self.ids.insert(id.clone());
        id
    }

    fn activity(&mut self, name: &str) -> String {
        let full = format!("{}{}", self.activity_prefix, name);
        if !self.activities.contains(&full) {
            self.activities.push(full.clone());
        }
        full
    }

    #[allow(clippy::too_many_arguments)]
    fn add(
        &mut self,
        id: String,
        activity: &str,
        title: &str,
        kind: ScreenKind,
        layout: &str,
        sections: Vec<Section>,
    ) -> String {
        self.screens.push(SimScreen {
            id: id.clone(),
            activity: activity.to_string(),
            title: title.to_string(),
            role: ScreenRole::Functional,
            kind,
            layout: layout.to_string(),
            sections,
            back: BackRule::Pop,
            slow: false,
            crashy: false,
            promo: None,
        });
        id
    }

    fn pick<'a>(&mut self, pool: &'a [&'a str]) -> &'a str {
        pool.choose(&mut self.rng).copied().unwrap_or("Page")
    }

    /// A detail template page (what every item of a list opens). Each list has its own
    /// template with its own layout root (named after its id, `home_feed_detail`), as each feature of a real app
    /// inflates its own layout: the items of one list share it (one functional screen),
    /// while the details of two lists are different screens in the dump too.
    fn detail(&mut self, path: &str, activity: &str, noun: &str) -> String {
        let id = self.uid(&format!("{path}.detail"));
        let container = slug(&id);
        let share = self.share.clone();
        let mut actions = vec![
            icon("action_share", "Share", open(&share)),
            icon("action_favorite", "Add to favorites", Effect::Toggle),
        ];
        if self.web {
            // An in-app browser's toolbar: open the page in the browser app.
            actions.push(icon(
                "action_open_in_browser",
                "Open in browser",
                Effect::Leave {
                    package: BROWSER_PACKAGE.into(),
                },
            ));
        }
        let sections = vec![
            Section::Toolbar {
                nav: Some(up()),
                actions,
            },
            Section::Text {
                id: "detail_title".into(),
                text: String::new(),
                content: TextContent::Item,
            },
            Section::Text {
                id: "detail_meta".into(),
                text: "Updated".into(),
                content: TextContent::Counter,
            },
            Section::Rows {
                controls: vec![
                    button("btn_primary", self.verb, Effect::None),
                    {
                        let mut c = row("Comments", Effect::None);
                        c.desc = "See what people say".into();
                        c
                    },
                    {
                        let mut c = row("Report a problem", Effect::None);
                        c.desc = "Tell us what is wrong".into();
                        c
                    },
                ],
            },
        ];
        let title = noun.to_string();
        let kind = if self.web {
            ScreenKind::Web
        } else {
            ScreenKind::Full
        };
        self.add(id, activity, &title, kind, &container, sections)
    }

    /// A leaf page: settings toggles, a form, a confirmation or choice dialog, or text.
    fn leaf(&mut self, path: &str, title: &str, activity: &str, layout: &str) -> String {
        let id = self.uid(&format!("{path}.{}", slug(title)));
        let r: f64 = self.rng.random();
        if r < 0.4 {
            let n = self.rng.random_range(1..=4);
            let mut controls = Vec::new();
            for i in 0..n {
                let t = self.pick(TOGGLES);
                let mut c = row(&format!("{t} {}", title.to_lowercase()), Effect::Toggle);
                c.id = format!("switch_{i}_{}", slug(t));
                c.class = if self.rng.random_bool(0.7) {
                    ControlClass::Switch
                } else {
                    ControlClass::Checkbox
                };
                controls.push(c);
            }
            let sections = vec![
                Section::Toolbar {
                    nav: Some(up()),
                    actions: vec![],
                },
                Section::Text {
                    id: "summary".into(),
                    text: format!("Choose how {} works.", title.to_lowercase()),
                    content: TextContent::Static,
                },
                Section::Rows { controls },
            ];
            self.add(id, activity, title, ScreenKind::Full, layout, sections)
        } else if r < 0.6 {
            let n = self.rng.random_range(1..=3);
            let mut fields = Vec::new();
            for i in 0..n {
                let f = self.pick(FIELDS);
                fields.push(Field {
                    id: format!("input_{i}_{}", slug(f)),
                    hint: f.into(),
                    password: false,
                });
            }
            let sections = vec![
                Section::Toolbar {
                    nav: Some(up()),
                    actions: vec![],
                },
                Section::Form {
                    fields,
                    submit: button("btn_save", "Save", Effect::Back),
                },
            ];
            self.add(
                id,
                activity,
                title,
                ScreenKind::Full,
                "form_container",
                sections,
            )
        } else if r < 0.8 {
            let sections = vec![
                Section::Text {
                    id: "android:id/message".into(),
                    text: format!("{title}: are you sure?"),
                    content: TextContent::Static,
                },
                Section::Rows {
                    controls: vec![
                        button("android:id/button2", "Cancel", Effect::Back),
                        button("android:id/button1", "OK", Effect::Back),
                    ],
                },
            ];
            let id = self.add(id, activity, title, ScreenKind::Dialog, "", sections);
            if self.rng.random_bool(0.35) {
                if let Some(s) = self.screens.last_mut() {
                    s.back = BackRule::Swallow;
                }
            }
            id
        } else if r < 0.9 {
            let n = self.rng.random_range(2..=4);
            let mut controls = Vec::new();
            for i in 0..n {
                let mut c = button(
                    &format!("option_{i}"),
                    &format!("Option {}", i + 1),
                    Effect::Back,
                );
                c.class = ControlClass::Checkbox;
                controls.push(c);
            }
            controls.push(button("android:id/button2", "Cancel", Effect::Back));
            self.add(
                id,
                activity,
                title,
                ScreenKind::Dialog,
                "select_dialog_listview",
                vec![Section::Rows { controls }],
            )
        } else {
            let sections = vec![
                Section::Toolbar {
                    nav: Some(up()),
                    actions: vec![],
                },
                Section::Text {
                    id: "body".into(),
                    text: format!("About {}.", title.to_lowercase()),
                    content: TextContent::Static,
                },
                Section::Text {
                    id: "body_more".into(),
                    text: "Last updated".into(),
                    content: TextContent::Clock,
                },
            ];
            let kind = if self.web {
                ScreenKind::Web
            } else {
                ScreenKind::Full
            };
            self.add(id, activity, title, kind, "web_container", sections)
        }
    }

    /// A subtree of exactly `budget` screens rooted at a page titled `title`.
    #[allow(clippy::too_many_arguments)]
    fn tree(
        &mut self,
        path: &str,
        title: &str,
        activity: &str,
        layout: &str,
        budget: usize,
        depth: u32,
        max_depth: u32,
        pool: &[&str],
    ) -> String {
        if budget <= 1 {
            return self.leaf(path, title, activity, layout);
        }
        let id = self.uid(&format!("{path}.{}", slug(title)));
        let slot = self.screens.len();
        self.add(
            id.clone(),
            activity,
            title,
            ScreenKind::Full,
            layout,
            Vec::new(),
        );
        let mut remaining = budget - 1;
        let mut sections = vec![Section::Toolbar {
            nav: Some(up()),
            actions: vec![],
        }];
        let mut list = None;
        if remaining >= 3 && self.rng.random_bool(0.3) {
            let noun = self.noun;
            let d = self.detail(&id, activity, noun);
            remaining -= 1;
            list = Some(Section::List {
                id: "recycler_view".into(),
                items: self.rng.random_range(8..=40),
                item: ItemTemplate {
                    id: "list_item".into(),
                    title: format!("{title} {}", noun.to_lowercase()),
                    opens: Some(d),
                    subtitle: self.rng.random_bool(0.5),
                    image: self.rng.random_bool(0.5),
                },
                ads_every: 0,
                feed: false,
            });
        }
        let cap = if list.is_some() { 4 } else { 8 };
        let k = if depth + 1 >= max_depth {
            remaining.min(cap)
        } else {
            self.rng
                .random_range(2.min(remaining)..=remaining.min(cap).max(1))
        };
        // Split `remaining` into k positive parts.
        let mut parts = vec![1usize; k];
        for _ in 0..remaining - k {
            let i = self.rng.random_range(0..k);
            parts[i] += 1;
        }
        let mut controls = Vec::new();
        let mut used: Vec<&str> = Vec::new();
        for part in parts {
            let mut t = self.pick(pool);
            for _ in 0..4 {
                if !used.contains(&t) {
                    break;
                }
                t = self.pick(pool);
            }
            used.push(t);
            let child = self.tree(&id, t, activity, layout, part, depth + 1, max_depth, PAGES);
            controls.push(row(t, open(&child)));
        }
        if list.is_none() && controls.len() < 7 && self.rng.random_bool(0.4) {
            let t = self.pick(TOGGLES);
            let mut c = row(t, Effect::Toggle);
            c.class = ControlClass::Switch;
            c.id = format!("switch_{}", slug(t));
            controls.push(c);
        }
        sections.push(Section::Rows { controls });
        if let Some(l) = list {
            sections.push(l);
        }
        self.screens[slot].sections = sections;
        id
    }
}

/// Generates an app with about `screens` functional screens (some behind a login
/// wall), deterministically from `seed`: bottom tabs and a drawer, a feed with a detail
/// template, search with results, a settings tree 3-5 levels deep, feature areas with
/// lists, detail pages, forms and dialogs, promo overlays, ads, and the quirks of
/// [`super::model::Realism`]. Activities: 10-40.
///
/// # Complexity
/// O(screens).
pub fn generate(seed: u64, screens: usize) -> ExploreResult<SimApp> {
    generate_as(seed, screens, Archetype::Tabs)
}

/// Generates an app of `archetype` with about `screens` functional screens,
/// deterministically from `seed` ([`generate`] is `tabs`). See [`Archetype`].
///
/// # Complexity
/// O(screens).
pub fn generate_as(seed: u64, screens: usize, archetype: Archetype) -> ExploreResult<SimApp> {
    if !(MIN_SCREENS..=MAX_SCREENS).contains(&screens) {
        return Err(ExploreError::Parameter(format!(
            "screens: {screens} is out of range: generate between {MIN_SCREENS} and {MAX_SCREENS} functional screens"
        )));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(mix(seed ^ 0x6E4E_0001));
    let brand = BRANDS.choose(&mut rng).copied().unwrap_or("lumen");
    let kinds = if archetype == Archetype::Utility {
        UTILITY_KINDS
    } else {
        KINDS
    };
    let &(kind, noun, verb) = kinds.choose(&mut rng).unwrap_or(&kinds[0]);
    let package = format!("com.{brand}.{kind}");
    let label = format!("{} {}", camel(brand), camel(kind));
    let mut g = Gen {
        rng,
        activity_prefix: format!("{package}.ui."),
        screens: Vec::new(),
        activities: Vec::new(),
        ids: HashSet::new(),
        noun,
        verb,
        share: String::new(),
        web: archetype == Archetype::Webview,
    };
    let (main, intro) = if archetype == Archetype::Utility {
        (utility_app(&mut g, seed, screens, &label), None)
    } else {
        tabs_app(&mut g, seed, screens, &label, archetype)
    };
    finish(g, seed, package, label, &main, intro, archetype)
}

/// The screens of the tab-based archetypes (`tabs`, `drawer`, `onboarding`,
/// `login-first`, `webview`): returns the main activity and the intro flow.
fn tabs_app(
    g: &mut Gen,
    seed: u64,
    screens: usize,
    label: &str,
    archetype: Archetype,
) -> (String, Option<Intro>) {
    let noun = g.noun;
    let main = g.activity("MainActivity");
    let detail_act = g.activity("DetailActivity");
    let search_act = g.activity("SearchActivity");
    let login_act = g.activity("auth.LoginActivity");
    let account_act = g.activity("account.AccountActivity");
    let settings_act = g.activity("settings.SettingsActivity");

    // Reserved ids of the core screens.
    for id in [
        "home",
        "drawer",
        "search",
        "search.results",
        "notifications",
        "profile",
        "login",
        "share",
        "about",
    ] {
        g.ids.insert(id.into());
    }
    g.share = "share".into();
    let tab_names = ["Home", "Explore", "Library", "Profile"];
    let tab_ids = ["home", "explore", "library", "profile"];
    for id in &tab_ids[1..3] {
        g.ids.insert((*id).into());
    }
    let n_tabs = if g.rng.random_bool(0.5) { 4 } else { 3 };
    let tabs_section = |selected: usize| Section::Tabs {
        id: "bottom_navigation".into(),
        bottom: true,
        items: (0..n_tabs)
            .map(|i| {
                let (name, id) = if n_tabs == 3 && i == 2 {
                    (tab_names[3], tab_ids[3])
                } else {
                    (tab_names[i], tab_ids[i])
                };
                Control {
                    id: format!("nav_{id}"),
                    class: ControlClass::Tab,
                    text: name.into(),
                    desc: name.into(),
                    on_tap: Effect::Switch { screen: id.into() },
                }
            })
            .collect(),
        selected,
    };
    let main_toolbar = |extra: Vec<Control>| {
        let mut actions = vec![icon("action_search", "Search", open("search"))];
        actions.extend(extra);
        Section::Toolbar {
            nav: Some(icon("", "Open navigation drawer", open("drawer"))),
            actions,
        }
    };

    // Home: a feed whose cards all open one detail template.
    let feed_detail = g.detail("home.feed", &detail_act, noun);
    let ads_every = g.rng.random_range(4..=6);
    let n_feed = g.rng.random_range(30..=80);
    let n_notif = g.rng.random_range(5..=25);
    let n_results = g.rng.random_range(10..=50);
    let n_saved = g.rng.random_range(6..=30);
    g.add(
        "home".into(),
        &main,
        label,
        ScreenKind::Full,
        "fragment_home",
        vec![
            main_toolbar(vec![icon(
                "action_notifications",
                "Notifications",
                open("notifications"),
            )]),
            Section::Text {
                id: "header_count".into(),
                text: "New for you:".into(),
                content: TextContent::Counter,
            },
            Section::List {
                id: "feed".into(),
                items: n_feed,
                item: ItemTemplate {
                    id: "feed_card".into(),
                    title: noun.into(),
                    opens: Some(feed_detail.clone()),
                    subtitle: true,
                    image: true,
                },
                ads_every,
                feed: true,
            },
            tabs_section(0),
        ],
    );
    g.add(
        "notifications".into(),
        &main,
        "Notifications",
        ScreenKind::Full,
        "fragment_notifications",
        vec![
            Section::Toolbar {
                nav: Some(up()),
                actions: vec![icon("action_mark_read", "Mark all as read", Effect::None)],
            },
            Section::List {
                id: "notification_list".into(),
                items: n_notif,
                item: ItemTemplate {
                    id: "notification_item".into(),
                    title: "Notification".into(),
                    opens: Some(feed_detail.clone()),
                    subtitle: true,
                    image: false,
                },
                ads_every: 0,
                feed: true,
            },
        ],
    );
    // Search and results.
    let result_detail = g.detail("search.results", &detail_act, noun);
    g.add(
        "search".into(),
        &search_act,
        "Search",
        ScreenKind::Full,
        "search_container",
        vec![
            Section::Toolbar {
                nav: Some(up()),
                actions: vec![],
            },
            Section::Search {
                id: "search_src_text".into(),
                hint: format!("Search {}s", noun.to_lowercase()),
                results: "search.results".into(),
            },
            Section::Text {
                id: "recent_header".into(),
                text: "Recent searches".into(),
                content: TextContent::Static,
            },
            Section::Rows {
                controls: (0..3)
                    .map(|i| {
                        let mut c = row(&format!("Recent {}", i + 1), open("search.results"));
                        c.class = ControlClass::Link;
                        c.id = "recent_query".into();
                        c.text = super::render::words(mix(seed ^ i), 2);
                        c
                    })
                    .collect(),
            },
        ],
    );
    g.add(
        "search.results".into(),
        &search_act,
        "Results",
        ScreenKind::Full,
        "results_container",
        vec![
            Section::Toolbar {
                nav: Some(up()),
                actions: vec![icon("action_filter", "Filter", Effect::None)],
            },
            Section::List {
                id: "results_list".into(),
                items: n_results,
                item: ItemTemplate {
                    id: "result_item".into(),
                    title: format!("{noun} result"),
                    opens: Some(result_detail),
                    subtitle: true,
                    image: true,
                },
                ads_every: 0,
                feed: true,
            },
        ],
    );
    g.add(
        "share".into(),
        &detail_act,
        "Share via",
        ScreenKind::Dialog,
        "resolver_list",
        vec![Section::Rows {
            controls: ["Messages", "Email", "Copy link", "More"]
                .iter()
                .map(|t| {
                    let mut c = button(&format!("share_{}", slug(t)), t, Effect::Back);
                    c.class = ControlClass::Row;
                    c
                })
                .collect(),
        }],
    );

    // The intro flow's screens (built below, after the sign-in screen).
    let intro_screens = match archetype {
        Archetype::Onboarding => g.rng.random_range(3..=5),
        Archetype::LoginFirst => 2,
        _ => 0,
    };
    // Budgets of the big subtrees.
    let core_before_trees = 9 + 3; // the screens above, the tabs and login below
    let rest = screens
        .saturating_sub(core_before_trees + 4 + intro_screens)
        .max(20);
    let settings_budget = (rest / 4).max(10);
    let gated_budget = (rest / 10).max(4);
    let explore_budget = (rest / 10).max(3);
    let library_budget = (rest / 12).max(3);
    let area_budget = rest
        .saturating_sub(settings_budget + gated_budget + explore_budget + library_budget)
        .max(6);

    // Settings tree, 3-5 deep.
    let max_depth = g.rng.random_range(3..=5);
    let settings = g.tree(
        "settings",
        "Settings",
        &settings_act,
        "settings_container",
        settings_budget,
        1,
        max_depth,
        SETTINGS_CATEGORIES,
    );
    // Behind the login wall.
    let account = g.tree(
        "account",
        "My account",
        &account_act,
        "account_container",
        gated_budget,
        1,
        3,
        PAGES,
    );
    let forgot = g.leaf("login", "Forgot password", &login_act, "form_container");
    g.add(
        "login".into(),
        &login_act,
        "Sign in",
        ScreenKind::Full,
        "login_container",
        vec![
            Section::Toolbar {
                nav: Some(up()),
                actions: vec![],
            },
            Section::Form {
                fields: vec![
                    Field {
                        id: "email".into(),
                        hint: "Email".into(),
                        password: false,
                    },
                    Field {
                        id: "password".into(),
                        hint: "Password".into(),
                        password: true,
                    },
                ],
                submit: button(
                    "btn_sign_in",
                    "Sign in",
                    Effect::Login {
                        screen: account.clone(),
                    },
                ),
            },
            Section::Rows {
                controls: vec![{
                    let mut c = row("Forgot password?", open(&forgot));
                    c.class = ControlClass::Link;
                    c.id = "link_forgot".into();
                    c
                }],
            },
        ],
    );
    // Feature areas, each with its own activity.
    let n_areas = (area_budget / 10).clamp(2, 28);
    let mut area_entries = Vec::new();
    let mut area_names: Vec<&str> = AREAS.to_vec();
    for i in (1..area_names.len()).rev() {
        let j = g.rng.random_range(0..=i);
        area_names.swap(i, j);
    }
    let mut parts = vec![1usize; n_areas];
    for _ in 0..area_budget - n_areas {
        let i = g.rng.random_range(0..n_areas);
        parts[i] += 1;
    }
    for (i, part) in parts.into_iter().enumerate() {
        let name = area_names[i % area_names.len()];
        let act = g.activity(&format!("{}.{}Activity", slug(name), camel(name)));
        let depth = g.rng.random_range(2..=4);
        let id = g.tree(
            "area",
            name,
            &act,
            &format!("fragment_{}", slug(name)),
            part,
            1,
            depth,
            PAGES,
        );
        area_entries.push((name, id));
    }
    // Explore tab: categories opening one category template, plus sub-pages.
    let category = g.detail("explore.category", &main, "Category");
    let explore_pages = g.tree(
        "explore",
        "Explore",
        &main,
        "fragment_explore",
        explore_budget,
        1,
        2,
        PAGES,
    );
    let explore_tab_sections = vec![
        main_toolbar(vec![]),
        Section::Tabs {
            id: "explore_tabs".into(),
            bottom: false,
            items: vec![
                Control {
                    id: String::new(),
                    class: ControlClass::Tab,
                    text: "For you".into(),
                    desc: String::new(),
                    on_tap: Effect::None,
                },
                Control {
                    id: String::new(),
                    class: ControlClass::Tab,
                    text: "Browse".into(),
                    desc: String::new(),
                    on_tap: open(&explore_pages),
                },
            ],
            selected: 0,
        },
        Section::List {
            id: "category_grid".into(),
            items: g.rng.random_range(12..=30),
            item: ItemTemplate {
                id: "category_card".into(),
                title: "Category".into(),
                opens: Some(category),
                subtitle: false,
                image: true,
            },
            ads_every: 0,
            feed: false,
        },
        Section::Banner {
            id: "adView".into(),
            text: "Try Premium free for 30 days".into(),
            package: STORE_PACKAGE.into(),
        },
        tabs_section(1),
    ];
    g.add(
        "explore".into(),
        &main,
        "Explore",
        ScreenKind::Full,
        "fragment_explore",
        explore_tab_sections,
    );
    // Library tab (only with 4 tabs): saved items and sub-pages.
    if n_tabs == 4 {
        let saved_detail = g.detail("library.saved", &detail_act, noun);
        let more = g.tree(
            "library",
            "Collections",
            &main,
            "fragment_library",
            library_budget,
            1,
            2,
            PAGES,
        );
        g.add(
            "library".into(),
            &main,
            "Library",
            ScreenKind::Full,
            "fragment_library",
            vec![
                main_toolbar(vec![]),
                Section::Rows {
                    controls: vec![row("Collections", open(&more))],
                },
                Section::List {
                    id: "saved_list".into(),
                    items: n_saved,
                    item: ItemTemplate {
                        id: "saved_item".into(),
                        title: format!("Saved {}", noun.to_lowercase()),
                        opens: Some(saved_detail),
                        subtitle: true,
                        image: false,
                    },
                    ads_every: 0,
                    feed: false,
                },
                tabs_section(2),
            ],
        );
    }
    add_about(g, &settings_act, &main, seed);
    // Profile tab: sign-in, settings, about and some areas.
    let mut profile_rows = vec![
        row("Sign in", open("login")),
        row("Settings", open(&settings)),
        row("About", open("about")),
    ];
    let mut drawer_rows: Vec<Control> = Vec::new();
    for i in 0..n_tabs {
        let (name, id) = if n_tabs == 3 && i == 2 {
            (tab_names[3], tab_ids[3])
        } else {
            (tab_names[i], tab_ids[i])
        };
        drawer_rows.push(row(name, Effect::Switch { screen: id.into() }));
    }
    for (i, (name, id)) in area_entries.iter().enumerate() {
        // Half the areas are in the drawer, the others on the profile tab (or both
        // when space runs out), as entry points are scattered in real apps.
        if i % 2 == 0 && drawer_rows.len() < 9 {
            drawer_rows.push(row(name, open(id)));
        } else if profile_rows.len() < 7 {
            profile_rows.push(row(name, open(id)));
        } else if drawer_rows.len() < 9 {
            drawer_rows.push(row(name, open(id)));
        } else {
            // No room left on either: hang it under a random existing area hub.
            let host = g.rng.random_range(0..i);
            let host_id = area_entries[host].1.clone();
            if let Some(s) = g.screens.iter_mut().find(|s| s.id == host_id) {
                if let Some(Section::Rows { controls }) = s
                    .sections
                    .iter_mut()
                    .find(|x| matches!(x, Section::Rows { .. }))
                {
                    controls.push(row(name, open(id)));
                }
            }
        }
    }
    drawer_rows.push(row("Settings", open(&settings)));
    let mut profile_sections = vec![main_toolbar(vec![])];
    profile_sections.push(Section::Text {
        id: "profile_name".into(),
        text: "Guest".into(),
        content: TextContent::Static,
    });
    profile_sections.push(Section::Rows {
        controls: profile_rows,
    });
    profile_sections.push(tabs_section(n_tabs - 1));
    g.add(
        "profile".into(),
        &main,
        "Profile",
        ScreenKind::Full,
        "fragment_profile",
        profile_sections,
    );
    g.add(
        "drawer".into(),
        &main,
        "Menu",
        ScreenKind::Drawer,
        "nav_view",
        vec![Section::Rows {
            controls: drawer_rows,
        }],
    );
    let intro = intro_flow(g, archetype, intro_screens, &account);
    if archetype == Archetype::Drawer {
        // No bottom navigation: the drawer alone leads between the top-level screens.
        for s in &mut g.screens {
            s.sections
                .retain(|x| !matches!(x, Section::Tabs { bottom: true, .. }));
        }
    }
    (main, intro)
}

/// The intro flow of `archetype` (`intro_screens` screens): onboarding pages, or a
/// welcome screen with sign-in, sign-up and a guest path. `account` is the screen
/// behind the sign-in wall.
fn intro_flow(
    g: &mut Gen,
    archetype: Archetype,
    intro_screens: usize,
    account: &str,
) -> Option<Intro> {
    match archetype {
        Archetype::Onboarding => {
            let act = g.activity("onboarding.OnboardingActivity");
            let n = intro_screens.max(1);
            let ids: Vec<String> = (1..=n).map(|k| g.uid(&format!("onboarding.{k}"))).collect();
            // Which page asks for interests (checkboxes), if any.
            let interests = if n >= 4 { Some(2) } else { None };
            for (k, id) in ids.iter().enumerate() {
                let (title, body) = if Some(k) == interests {
                    ONBOARDING[2]
                } else if k + 1 == n {
                    ONBOARDING[4]
                } else {
                    ONBOARDING[[0, 1, 3][k.min(2)]]
                };
                let mut sections = vec![
                    Section::Text {
                        id: "onboarding_title".into(),
                        text: title.into(),
                        content: TextContent::Static,
                    },
                    Section::Text {
                        id: "onboarding_body".into(),
                        text: body.into(),
                        content: TextContent::Static,
                    },
                    Section::Text {
                        id: "page_indicator".into(),
                        text: format!("{} of {n}", k + 1),
                        content: TextContent::Static,
                    },
                ];
                let mut layout = "onboarding_pager";
                if Some(k) == interests {
                    layout = "onboarding_interests";
                    let mut controls = Vec::new();
                    for (i, t) in ["News", "Sports", "Music", "Food", "Travel"]
                        .iter()
                        .enumerate()
                    {
                        let mut c = row(t, Effect::Toggle);
                        c.class = ControlClass::Checkbox;
                        c.id = format!("interest_{i}");
                        controls.push(c);
                    }
                    sections.push(Section::Rows { controls });
                }
                let home = Effect::Switch {
                    screen: "home".into(),
                };
                let mut controls = Vec::new();
                if k + 1 < n {
                    let mut skip = row("Skip", home.clone());
                    skip.class = ControlClass::Link;
                    skip.id = "btn_skip".into();
                    controls.push(skip);
                    controls.push(button(
                        "btn_next",
                        "Next",
                        Effect::Switch {
                            screen: ids[k + 1].clone(),
                        },
                    ));
                } else {
                    controls.push(button("btn_get_started", "Get started", home));
                    let mut c = row("I already have an account", open("login"));
                    c.class = ControlClass::Link;
                    c.id = "link_sign_in".into();
                    controls.push(c);
                }
                sections.push(Section::Rows { controls });
                let title = format!("{title} ({} of {n})", k + 1);
                g.add(id.clone(), &act, &title, ScreenKind::Full, layout, sections);
            }
            Some(Intro {
                screen: ids[0].clone(),
                every_start: false,
            })
        }
        Archetype::LoginFirst => {
            let act = g.activity("auth.WelcomeActivity");
            let welcome = g.uid("welcome");
            let signup = g.uid("signup");
            g.add(
                signup.clone(),
                &act,
                "Create account",
                ScreenKind::Full,
                "signup_container",
                vec![
                    Section::Toolbar {
                        nav: Some(up()),
                        actions: vec![],
                    },
                    Section::Form {
                        fields: vec![
                            Field {
                                id: "input_name".into(),
                                hint: "Name".into(),
                                password: false,
                            },
                            Field {
                                id: "input_email".into(),
                                hint: "Email".into(),
                                password: false,
                            },
                            Field {
                                id: "input_password".into(),
                                hint: "Password".into(),
                                password: true,
                            },
                        ],
                        submit: button(
                            "btn_create_account",
                            "Create account",
                            Effect::Login {
                                screen: account.to_string(),
                            },
                        ),
                    },
                ],
            );
            let label = g
                .screens
                .iter()
                .find(|s| s.id == "home")
                .map_or_else(String::new, |s| s.title.clone());
            let mut guest = row("Continue as guest", open("home"));
            guest.on_tap = Effect::Switch {
                screen: "home".into(),
            };
            guest.class = ControlClass::Link;
            guest.id = "btn_guest".into();
            g.add(
                welcome.clone(),
                &act,
                &format!("Welcome to {label}"),
                ScreenKind::Full,
                "welcome_container",
                vec![
                    Section::Text {
                        id: "welcome_title".into(),
                        text: format!("Welcome to {label}"),
                        content: TextContent::Static,
                    },
                    Section::Text {
                        id: "welcome_body".into(),
                        text: "Sign in to sync across your devices.".into(),
                        content: TextContent::Static,
                    },
                    Section::Rows {
                        controls: vec![
                            button("btn_sign_in", "Sign in", open("login")),
                            button("btn_create_account", "Create account", open(&signup)),
                            guest,
                        ],
                    },
                ],
            );
            Some(Intro {
                screen: welcome,
                every_start: true,
            })
        }
        _ => None,
    }
}

/// The About screen of the settings tree: the version, open source licenses and a rating.
fn add_about(g: &mut Gen, settings_act: &str, main: &str, seed: u64) {
    let licenses = g.leaf(
        "about",
        "Open source licenses",
        settings_act,
        "web_container",
    );
    let rate = g.leaf("about", "Rate this app", main, "");
    g.add(
        "about".into(),
        settings_act,
        "About",
        ScreenKind::Full,
        "about_container",
        vec![
            Section::Toolbar {
                nav: Some(up()),
                actions: vec![],
            },
            Section::Text {
                id: "version".into(),
                text: format!("Version {}.{}", seed % 9 + 1, seed % 17),
                content: TextContent::Static,
            },
            Section::Rows {
                controls: vec![
                    row("Open source licenses", open(&licenses)),
                    row("Rate this app", open(&rate)),
                ],
            },
        ],
    );
}

/// The screens of a `utility` app: a home screen of tools (each a subtree of settings
/// pages and forms), a history list, a large settings tree with a sign-in for sync,
/// about and share. Returns the main activity.
fn utility_app(g: &mut Gen, seed: u64, screens: usize, label: &str) -> String {
    let main = g.activity("MainActivity");
    let history_act = g.activity("history.HistoryActivity");
    let settings_act = g.activity("settings.SettingsActivity");
    let login_act = g.activity("auth.LoginActivity");
    let account_act = g.activity("account.AccountActivity");
    for id in ["home", "history", "login", "share", "about"] {
        g.ids.insert(id.into());
    }
    g.share = "share".into();
    let noun = g.noun;
    let history_detail = g.detail("history", &history_act, noun);
    let n_history = g.rng.random_range(5..=30);
    g.add(
        "history".into(),
        &history_act,
        "History",
        ScreenKind::Full,
        "history_container",
        vec![
            Section::Toolbar {
                nav: Some(up()),
                actions: vec![icon("action_clear", "Clear history", Effect::None)],
            },
            Section::List {
                id: "history_list".into(),
                items: n_history,
                item: ItemTemplate {
                    id: "history_item".into(),
                    title: format!("{noun} record"),
                    opens: Some(history_detail),
                    subtitle: true,
                    image: false,
                },
                ads_every: 0,
                feed: false,
            },
        ],
    );
    g.add(
        "share".into(),
        &history_act,
        "Share via",
        ScreenKind::Dialog,
        "resolver_list",
        vec![Section::Rows {
            controls: ["Messages", "Email", "Copy link", "More"]
                .iter()
                .map(|t| {
                    let mut c = button(&format!("share_{}", slug(t)), t, Effect::Back);
                    c.class = ControlClass::Row;
                    c
                })
                .collect(),
        }],
    );
    // Budgets: settings are the largest part, the tools share the rest.
    let core = 9; // home, history and its detail, share, about and its two, login, forgot
    let rest = screens.saturating_sub(core).max(20);
    let gated_budget = (rest / 12).max(3);
    let settings_budget = (rest * 9 / 20).max(10);
    let tools_budget = rest.saturating_sub(settings_budget + gated_budget).max(6);
    let max_depth = g.rng.random_range(3..=5);
    let settings = g.tree(
        "settings",
        "Settings",
        &settings_act,
        "settings_container",
        settings_budget,
        1,
        max_depth,
        SETTINGS_CATEGORIES,
    );
    let account = g.tree(
        "account",
        "Sync account",
        &account_act,
        "account_container",
        gated_budget,
        1,
        3,
        PAGES,
    );
    let forgot = g.leaf("login", "Forgot password", &login_act, "form_container");
    g.add(
        "login".into(),
        &login_act,
        "Sign in to sync",
        ScreenKind::Full,
        "login_container",
        vec![
            Section::Toolbar {
                nav: Some(up()),
                actions: vec![],
            },
            Section::Form {
                fields: vec![
                    Field {
                        id: "email".into(),
                        hint: "Email".into(),
                        password: false,
                    },
                    Field {
                        id: "password".into(),
                        hint: "Password".into(),
                        password: true,
                    },
                ],
                submit: button("btn_sign_in", "Sign in", Effect::Login { screen: account }),
            },
            Section::Rows {
                controls: vec![{
                    let mut c = row("Forgot password?", open(&forgot));
                    c.class = ControlClass::Link;
                    c.id = "link_forgot".into();
                    c
                }],
            },
        ],
    );
    // The settings root offers the sign-in for sync.
    if let Some(s) = g.screens.iter_mut().find(|s| s.id == settings) {
        if let Some(Section::Rows { controls }) = s
            .sections
            .iter_mut()
            .find(|x| matches!(x, Section::Rows { .. }))
        {
            controls.insert(0, row("Sign in to sync", open("login")));
        }
    }
    // Tools, each with its own activity and layout.
    let n_tools = (tools_budget / 12).clamp(3, 9).min(tools_budget);
    let mut names: Vec<&str> = TOOLS.to_vec();
    for i in (1..names.len()).rev() {
        let j = g.rng.random_range(0..=i);
        names.swap(i, j);
    }
    let mut parts = vec![1usize; n_tools];
    for _ in 0..tools_budget - n_tools {
        let i = g.rng.random_range(0..n_tools);
        parts[i] += 1;
    }
    let mut tool_rows = Vec::new();
    for (i, part) in parts.into_iter().enumerate() {
        let name = names[i % names.len()];
        let act = g.activity(&format!("tools.{}Activity", camel(name)));
        let depth = g.rng.random_range(2..=3);
        let id = g.tree(
            "tool",
            name,
            &act,
            &format!("tool_{}", slug(name)),
            part,
            1,
            depth,
            PAGES,
        );
        tool_rows.push(row(name, open(&id)));
    }
    add_about(g, &settings_act, &main, seed);
    tool_rows.push(row("History", open("history")));
    g.add(
        "home".into(),
        &main,
        label,
        ScreenKind::Full,
        "tools_home",
        vec![
            Section::Toolbar {
                nav: None,
                actions: vec![
                    icon("action_settings", "Settings", open(&settings)),
                    icon("action_about", "About", open("about")),
                ],
            },
            Section::Text {
                id: "storage_summary".into(),
                text: "Items this month:".into(),
                content: TextContent::Counter,
            },
            Section::Rows {
                controls: tool_rows,
            },
        ],
    );
    main
}

/// Promo overlays, quirks, activities and the app record, shared by every archetype.
fn finish(
    mut g: Gen,
    seed: u64,
    package: String,
    label: String,
    main: &str,
    intro: Option<Intro>,
    archetype: Archetype,
) -> ExploreResult<SimApp> {
    let main = main.to_string();
    let intro_activity = intro
        .as_ref()
        .and_then(|i| g.screens.iter().find(|s| s.id == i.screen))
        .map(|s| s.activity.clone());
    // Promo overlays (distraction), shown on the first visit of some screens.
    let n_promos = g.rng.random_range(2..=4);
    let full: Vec<usize> = (0..g.screens.len())
        .filter(|&i| {
            g.screens[i].kind == ScreenKind::Full
                && g.screens[i].role == ScreenRole::Functional
                && intro_activity.as_deref() != Some(g.screens[i].activity.as_str())
        })
        .collect();
    for p in 0..n_promos {
        let id = g.uid(&format!("promo.{p}"));
        let offer = [
            "Get 50% off Premium",
            "Invite friends, earn rewards",
            "New: dark mode",
            "Limited offer",
        ][p % 4];
        g.screens.push(SimScreen {
            id: id.clone(),
            activity: main.clone(),
            title: offer.into(),
            role: ScreenRole::Distraction,
            kind: ScreenKind::Dialog,
            layout: "promo_container".into(),
            sections: vec![
                Section::Toolbar {
                    nav: Some(icon("promo_close", "Close", Effect::Back)),
                    actions: vec![],
                },
                Section::Rows {
                    controls: vec![
                        button(
                            "promo_cta",
                            "Get offer",
                            Effect::Leave {
                                package: STORE_PACKAGE.into(),
                            },
                        ),
                        button("promo_dismiss", "No thanks", Effect::Back),
                    ],
                },
            ],
            back: BackRule::Pop,
            slow: false,
            crashy: false,
            promo: None,
        });
        let host = if p == 0 && g.rng.random_bool(0.5) {
            0
        } else {
            full[g.rng.random_range(0..full.len())]
        };
        if g.screens[host].promo.is_none() {
            g.screens[host].promo = Some(id);
        }
    }
    // Quirks: slow screens, crashy screens, BACK to the home tab, ad banners.
    let n = g.screens.len();
    for i in 0..n {
        let s = &mut g.screens[i];
        if s.role != ScreenRole::Functional || s.kind != ScreenKind::Full || s.id == "home" {
            continue;
        }
        // The intro flow keeps Android's plain BACK (it leaves the app).
        if intro_activity.as_deref() == Some(s.activity.as_str()) {
            continue;
        }
        let r: f64 = g.rng.random();
        if r < 0.06 {
            s.slow = true;
        } else if r < 0.09 {
            s.crashy = true;
        } else if r < 0.14 && !s.activity.ends_with(".MainActivity") {
            s.back = BackRule::HomeTab;
        }
        let has_list = s.sections.iter().any(|x| matches!(x, Section::List { .. }));
        if has_list
            && g.rng.random_bool(0.25)
            && !s
                .sections
                .iter()
                .any(|x| matches!(x, Section::Banner { .. }))
        {
            s.sections.push(Section::Banner {
                id: "adView".into(),
                text: "Sponsored: download now".into(),
                package: STORE_PACKAGE.into(),
            });
        }
    }
    // Area detail pages get their own activity sometimes, so activity counts look real.
    let mut k = 0;
    for i in 0..n {
        if g.activities.len() >= 40 {
            break;
        }
        if g.screens[i].id.starts_with("area.") && g.screens[i].id.ends_with(".detail") {
            k += 1;
            let act = g.activity(&format!("detail.Detail{k}Activity"));
            g.screens[i].activity = act;
        }
    }
    while g.activities.len() < 10 {
        let n = g.activities.len();
        let act = g.activity(&format!("misc.Misc{n}Activity"));
        if let Some(s) = g.screens.iter_mut().find(|s| {
            s.kind == ScreenKind::Full
                && s.id.starts_with("settings.")
                && s.activity != act
                && !s.activity.contains("misc.")
        }) {
            s.activity = act;
        }
    }
    let app = SimApp {
        format_version: SIM_FORMAT_VERSION,
        package,
        label,
        seed,
        activities: g.activities,
        launch: "home".into(),
        screens: g.screens,
        crash_rate: 0.25,
        id_salt: 0,
        seconds_per_action: super::model::DEFAULT_SECONDS_PER_ACTION,
        realism: Realism::all(),
        intro,
        archetype,
    };
    app.validate("<generated>")?;
    Ok(app)
}
