//! The app model: a simulated app as data (`app.json`, see docs/formats.md).

use std::collections::{BTreeSet, HashMap, HashSet, VecDeque};
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{ExploreError, ExploreResult};

/// The `format_version` this build writes and reads.
pub const SIM_FORMAT_VERSION: u32 = 1;

/// A simulated app: its package, activities and screens.
///
/// Screens are *functional* screens: every observation the simulator renders is one of
/// them (or a system surface such as the launcher), whatever its dynamic content.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimApp {
    /// Always [`SIM_FORMAT_VERSION`].
    pub format_version: u32,
    /// Android package, e.g. `com.example.shop`.
    pub package: String,
    /// Human name shown on the launcher.
    pub label: String,
    /// Seed the app was generated from (informational; 0 for hand-written apps).
    #[serde(default)]
    pub seed: u64,
    /// Fully qualified activity class names; `screens[*].activity` must be one of them.
    pub activities: Vec<String>,
    /// Id of the screen the launcher activity shows (the home tab).
    pub launch: String,
    /// Every screen of the app.
    pub screens: Vec<SimScreen>,
    /// Probability that a tap on a `crashy` screen crashes the app (realism "crashes").
    #[serde(default = "default_crash_rate")]
    pub crash_rate: f64,
    /// Resource-id obfuscation salt: 0 renders the short names of the model as they
    /// are; any other value renames every app resource-id (model and built-in widgets
    /// alike, not `android:id/...`) to a short R8-style name derived from the salt and
    /// the name, as a release build with resource shrinking does. See [`obfuscated`].
    #[serde(default, skip_serializing_if = "is_zero")]
    pub id_salt: u64,
    /// Simulated seconds each device action takes (taps, swipes, keys, starts): the
    /// clock that relative times, clocks and the 5-minute feed re-entry rule read. Real
    /// DroidBot runs show 2.9-4.3 s between events; default 3.
    #[serde(
        default = "default_seconds_per_action",
        skip_serializing_if = "is_default_seconds"
    )]
    pub seconds_per_action: u32,
    /// The realism features a device running this app starts with (every one on when
    /// absent; a partial object switches off only the fields it names as `false`).
    #[serde(default, skip_serializing_if = "Realism::is_all")]
    pub realism: Realism,
    /// A flow a start of the app shows before [`SimApp::launch`] (onboarding pages, a
    /// welcome screen with sign-in and a guest path); `None`: the app opens on `launch`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub intro: Option<Intro>,
    /// The structure the app was generated with (informational, as `seed` is;
    /// `tabs` for hand-written apps). See [`super::Archetype`].
    #[serde(default, skip_serializing_if = "super::Archetype::is_default")]
    pub archetype: super::Archetype,
}

/// A flow shown before the launch screen when the app starts (see docs/simulator.md).
///
/// Its first screen is the app's launcher activity. A start shows it when the app's
/// task is created (a cold start, or a start after BACK left the task) and either
/// `every_start` is set or the user never reached [`SimApp::launch`] on this device
/// (the app remembers a finished onboarding in its data, which a restart keeps).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Intro {
    /// The first screen of the flow (a `full` screen).
    pub screen: String,
    /// Shown on every start, not only until the launch screen was reached once (a
    /// login-first app that asks again until the user signs in).
    #[serde(default)]
    pub every_start: bool,
}

/// [`SimApp::seconds_per_action`] when the app does not say.
pub const DEFAULT_SECONDS_PER_ACTION: u32 = 3;

fn default_seconds_per_action() -> u32 {
    DEFAULT_SECONDS_PER_ACTION
}

#[allow(clippy::trivially_copy_pass_by_ref)] // serde's skip_serializing_if takes a reference
fn is_default_seconds(v: &u32) -> bool {
    *v == DEFAULT_SECONDS_PER_ACTION
}

#[allow(clippy::trivially_copy_pass_by_ref)] // serde's skip_serializing_if takes a reference
fn is_zero(v: &u64) -> bool {
    *v == 0
}

/// The resource-id short name `name` is rendered as under obfuscation salt `salt`
/// (`name` itself when `salt` is 0): 3-5 lowercase letters and digits.
pub fn obfuscated(name: &str, salt: u64) -> String {
    if salt == 0 {
        return name.to_string();
    }
    let h = name.bytes().fold(salt ^ 0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    });
    let mut x = super::render::mix(h);
    const DIGITS: &[u8] = b"abcdefghijklmnopqrstuvwxyz0123456789";
    let len = 3 + (x % 3) as usize;
    let mut out = String::with_capacity(len);
    // First character a letter, as Java identifiers require.
    out.push(DIGITS[(x % 26) as usize] as char);
    for _ in 1..len {
        x /= 26;
        x = super::render::mix(x);
        out.push(DIGITS[(x % 36) as usize] as char);
    }
    out
}

fn default_crash_rate() -> f64 {
    0.25
}

/// What a screen is for, as far as the truth is concerned.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScreenRole {
    /// A functional screen of the app: counted in the truth.
    #[default]
    Functional,
    /// A promo overlay or interstitial: not counted as a functional screen.
    Distraction,
}

/// How a screen is drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScreenKind {
    /// A full-screen activity or fragment.
    #[default]
    Full,
    /// A dialog window centred over the screen below.
    Dialog,
    /// A navigation drawer sliding over the screen below; its items show which
    /// screen is below as selected.
    Drawer,
    /// A full screen whose content (every section after the toolbar) is a web page in
    /// an `android.webkit.WebView`: its nodes carry no resource-id and the classes a
    /// WebView's accessibility tree reports (`android.view.View`, `android.widget.Image`).
    Web,
}

/// What BACK does on a screen (the back quirks are active only with
/// [`Realism::back_quirks`]; otherwise every screen behaves as `pop`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BackRule {
    /// Return to the screen below (standard Android).
    #[default]
    Pop,
    /// Clear the back stack and land on the home tab.
    HomeTab,
    /// A non-cancelable dialog: BACK does nothing.
    Swallow,
}

/// One screen of the app.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimScreen {
    /// The functional screen id (the truth), unique in the app.
    pub id: String,
    /// Activity class name (one of [`SimApp::activities`]).
    pub activity: String,
    /// Title, shown in the toolbar or dialog title.
    pub title: String,
    /// Functional screen or distraction.
    #[serde(default)]
    pub role: ScreenRole,
    /// Full screen, dialog or drawer.
    #[serde(default)]
    pub kind: ScreenKind,
    /// Resource-id (short form) of the content container; distinct layouts have distinct
    /// containers, as in real apps.
    #[serde(default)]
    pub layout: String,
    /// The content, top to bottom.
    pub sections: Vec<Section>,
    /// What BACK does.
    #[serde(default)]
    pub back: BackRule,
    /// The first dump after entering the screen fails (realism "slow screens").
    #[serde(default)]
    pub slow: bool,
    /// Taps here crash the app with [`SimApp::crash_rate`] (realism "crashes").
    #[serde(default)]
    pub crashy: bool,
    /// A promo overlay (a distraction screen) shown on the first visit in each app
    /// process (realism "distraction").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub promo: Option<String>,
}

/// A part of a screen's content.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Section {
    /// The top app bar: title, an optional navigation button (up arrow or drawer
    /// toggle) and action buttons.
    Toolbar {
        /// Navigation button on the left.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        nav: Option<Control>,
        /// Action buttons on the right.
        #[serde(default)]
        actions: Vec<Control>,
    },
    /// A column of controls (buttons, settings rows, switches, checkboxes).
    Rows {
        /// The controls, top to bottom.
        controls: Vec<Control>,
    },
    /// A line of text.
    Text {
        /// Short resource-id.
        id: String,
        /// The text (for `static`), or a prefix.
        #[serde(default)]
        text: String,
        /// Where the text comes from.
        #[serde(default)]
        content: TextContent,
    },
    /// A scrolling list of homogeneous items, all opening the same detail screen.
    List {
        /// Short resource-id of the list (a RecyclerView).
        id: String,
        /// Number of items (realism "homogeneous lists" off: at most 2 shown).
        items: u32,
        /// How each item looks and what it opens.
        item: ItemTemplate,
        /// Every `ads_every`-th card is a sponsored ad leaving the app (0: none;
        /// realism "distraction").
        #[serde(default)]
        ads_every: u32,
        /// A feed (realism "dynamic content"): newest items first, with relative post
        /// times; new items are prepended when its content epoch changes (a cold start,
        /// a pull-to-refresh, a re-entry after 5 simulated minutes away). See
        /// docs/simulator.md.
        #[serde(default)]
        feed: bool,
    },
    /// A search box: an edit field and a search button opening `results`.
    Search {
        /// Short resource-id of the edit field.
        id: String,
        /// Hint text.
        hint: String,
        /// Screen the search button opens.
        results: String,
    },
    /// A form (e.g. sign-in): edit fields and a submit control.
    Form {
        /// The fields.
        fields: Vec<Field>,
        /// The submit button.
        submit: Control,
    },
    /// An ad banner that leaves the app when tapped (realism "distraction").
    Banner {
        /// Short resource-id.
        id: String,
        /// Ad text.
        text: String,
        /// Package the ad opens.
        package: String,
    },
    /// A tab bar (bottom navigation or top tabs) with one selected item.
    Tabs {
        /// Short resource-id of the bar.
        id: String,
        /// At the bottom of the screen (bottom navigation) or under the toolbar.
        #[serde(default)]
        bottom: bool,
        /// The tabs; their effects are usually `switch`.
        items: Vec<Control>,
        /// Index of the selected tab.
        selected: usize,
    },
}

/// Where a [`Section::Text`] gets its text.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TextContent {
    /// Fixed text.
    #[default]
    Static,
    /// A counter ("12 new") that changes when the app's content epoch changes (a cold
    /// start or a feed refresh).
    Counter,
    /// A time of day ("Last updated 10:42"): the simulated time when the screen was
    /// loaded (entered, scrolled or refreshed), at minute granularity.
    Clock,
    /// The content of the list item that opened this screen (detail pages).
    Item,
}

/// How the items of a list look and what they open.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ItemTemplate {
    /// Short resource-id of an item's root.
    pub id: String,
    /// Base text of item titles (items read "<title> <n>" unless dynamic).
    pub title: String,
    /// The detail screen every item opens (`None`: items are not clickable).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opens: Option<String>,
    /// Items have a subtitle line.
    #[serde(default)]
    pub subtitle: bool,
    /// Items have a thumbnail image.
    #[serde(default)]
    pub image: bool,
}

/// An edit field of a form.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Field {
    /// Short resource-id.
    pub id: String,
    /// Hint text.
    pub hint: String,
    /// A password field.
    #[serde(default)]
    pub password: bool,
}

/// The widget class of a control.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlClass {
    /// `android.widget.Button`.
    #[default]
    Button,
    /// A clickable row (`LinearLayout` with a title `TextView`), as in settings.
    Row,
    /// `android.widget.ImageButton` (icon with a content description).
    Icon,
    /// A row with an `android.widget.Switch`.
    Switch,
    /// `android.widget.CheckBox`.
    Checkbox,
    /// A tab item.
    Tab,
    /// A clickable `TextView` (a link).
    Link,
}

/// A control: what it looks like and what a tap does.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Control {
    /// Short resource-id (`btn_save`); empty for none.
    #[serde(default)]
    pub id: String,
    /// Widget class.
    #[serde(default)]
    pub class: ControlClass,
    /// Visible text.
    #[serde(default)]
    pub text: String,
    /// Content description.
    #[serde(default)]
    pub desc: String,
    /// What a tap does.
    #[serde(default)]
    pub on_tap: Effect,
}

fn step_by() -> i64 {
    1
}

/// What tapping a control does.
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(tag = "do", rename_all = "snake_case")]
pub enum Effect {
    /// Nothing visible.
    #[default]
    None,
    /// Open a screen on top of the back stack.
    Open {
        /// Target screen id.
        screen: String,
    },
    /// Replace the top of the back stack (tabs, drawer items).
    Switch {
        /// Target screen id.
        screen: String,
    },
    /// Same as the BACK key (Cancel, OK, up arrow).
    Back,
    /// Step a counter shown in the control's text: the text reads `"{text} {value}{suffix}"`
    /// (the value alone when `text` is empty), the value starts at `from` and every tap
    /// adds `by` (a quantity's "+", a habit's "−", a text-size button). Kept per control
    /// and per content argument (each item of a list has its own count) for the app
    /// process and beyond, as toggles are.
    Step {
        /// Added by every tap (negative to count down).
        #[serde(default = "step_by")]
        by: i64,
        /// The value before the first tap.
        #[serde(default)]
        from: i64,
        /// Written after the value (`%`).
        #[serde(default)]
        suffix: String,
    },
    /// Flip a switch or checkbox (persists for the app process and beyond).
    Toggle,
    /// A sign-in submit: opens `screen` only when login walls are off; with login
    /// walls on it shows an error and stays.
    Login {
        /// The screen behind the wall.
        screen: String,
    },
    /// Leave the app to another package (an ad).
    Leave {
        /// The package that comes to the foreground.
        package: String,
    },
}

impl Effect {
    /// The screen this effect navigates to, if any.
    pub fn target(&self) -> Option<&str> {
        match self {
            Effect::Open { screen } | Effect::Switch { screen } | Effect::Login { screen } => {
                Some(screen)
            }
            _ => None,
        }
    }
}

/// The realism features of the simulator, each switchable (all on by default).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(default)]
pub struct Realism {
    /// Feeds get new items by content epoch (cold start, pull-to-refresh, re-entry
    /// after 5 simulated minutes away), post times read "N min ago" from the clock,
    /// counters follow the content epoch and clocks move with the simulated time.
    pub dynamic_content: bool,
    /// Lists are long (off: at most 2 items).
    pub homogeneous_lists: bool,
    /// Ad cards, banners, promo overlays and ads that leave the app.
    pub distraction: bool,
    /// Tabs and drawers mark the current item as selected.
    pub selected_state: bool,
    /// BACK to the home tab, double BACK to exit, dialogs that swallow BACK.
    pub back_quirks: bool,
    /// Sign-in forms cannot be passed.
    pub login_walls: bool,
    /// A system permission dialog on the first launch.
    pub permission_dialog: bool,
    /// Occasional crashes to the launcher on `crashy` screens.
    pub crashes: bool,
    /// The first dump of a `slow` screen fails.
    pub slow_screens: bool,
}

impl Default for Realism {
    fn default() -> Self {
        Realism::all()
    }
}

impl Realism {
    /// The field names, as in JSON and `sage sim generate --realism NAME=on|off`.
    pub const NAMES: [&'static str; 9] = [
        "dynamic_content",
        "homogeneous_lists",
        "distraction",
        "selected_state",
        "back_quirks",
        "login_walls",
        "permission_dialog",
        "crashes",
        "slow_screens",
    ];

    /// The switch named `name` (a [`Realism::NAMES`] entry; `-` may stand for `_`).
    pub fn get_mut(&mut self, name: &str) -> Option<&mut bool> {
        Some(match name.replace('-', "_").as_str() {
            "dynamic_content" => &mut self.dynamic_content,
            "homogeneous_lists" => &mut self.homogeneous_lists,
            "distraction" => &mut self.distraction,
            "selected_state" => &mut self.selected_state,
            "back_quirks" => &mut self.back_quirks,
            "login_walls" => &mut self.login_walls,
            "permission_dialog" => &mut self.permission_dialog,
            "crashes" => &mut self.crashes,
            "slow_screens" => &mut self.slow_screens,
            _ => return None,
        })
    }

    /// Applies `NAME=on|off[,NAME=on|off...]` (also `true/false`, `1/0`) to `self`.
    ///
    /// # Errors
    /// [`ExploreError::Setting`] naming the item that is not `NAME=on|off` or the
    /// unknown name.
    pub fn apply_spec(&mut self, spec: &str) -> ExploreResult<()> {
        for item in spec.split(',').map(str::trim).filter(|x| !x.is_empty()) {
            let Some((name, value)) = item.split_once('=') else {
                return Err(ExploreError::Setting(format!(
                    "realism {item:?}: expected NAME=on|off"
                )));
            };
            let on = match value.trim() {
                "on" | "true" | "1" => true,
                "off" | "false" | "0" => false,
                v => {
                    return Err(ExploreError::Setting(format!(
                        "realism {item:?}: value {v:?} is not on or off"
                    )));
                }
            };
            let Some(field) = self.get_mut(name.trim()) else {
                return Err(ExploreError::Setting(format!(
                    "realism {item:?}: unknown switch {:?} (known: {})",
                    name.trim(),
                    Self::NAMES.join(", ")
                )));
            };
            *field = on;
        }
        Ok(())
    }

    /// Whether every feature is on (the default).
    #[allow(clippy::trivially_copy_pass_by_ref)] // serde's skip_serializing_if takes a reference
    pub fn is_all(&self) -> bool {
        *self == Realism::all()
    }

    /// Every feature on.
    pub const fn all() -> Self {
        Realism {
            dynamic_content: true,
            homogeneous_lists: true,
            distraction: true,
            selected_state: true,
            back_quirks: true,
            login_walls: true,
            permission_dialog: true,
            crashes: true,
            slow_screens: true,
        }
    }

    /// Every feature off: a static, well-behaved app.
    pub const fn none() -> Self {
        Realism {
            dynamic_content: false,
            homogeneous_lists: false,
            distraction: false,
            selected_state: false,
            back_quirks: false,
            login_walls: false,
            permission_dialog: false,
            crashes: false,
            slow_screens: false,
        }
    }
}

impl SimApp {
    /// Parses and validates an app model. `origin` names the input in errors.
    pub fn from_json(text: &str, origin: &str) -> ExploreResult<Self> {
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| ExploreError::App {
                origin: origin.to_string(),
                message: format!(
                    "line {}, column {}: invalid JSON: {e}",
                    e.line(),
                    e.column()
                ),
            })?;
        match value
            .get("format_version")
            .and_then(serde_json::Value::as_u64)
        {
            Some(v) if v == u64::from(SIM_FORMAT_VERSION) => {}
            Some(v) => {
                return Err(ExploreError::App {
                    origin: origin.to_string(),
                    message: format!(
                        "field `format_version`: version {v} is not supported (this build reads {SIM_FORMAT_VERSION})"
                    ),
                });
            }
            None => {
                return Err(ExploreError::App {
                    origin: origin.to_string(),
                    message: "field `format_version`: missing or not a number".into(),
                });
            }
        }
        // Deserialise from the text again (not the Value) so errors carry a position.
        let app: SimApp = serde_json::from_str(text).map_err(|e| ExploreError::App {
            origin: origin.to_string(),
            message: format!("line {}, column {}: {e}", e.line(), e.column()),
        })?;
        app.validate(origin)?;
        Ok(app)
    }

    /// Reads and validates `app.json`.
    pub fn load(path: &Path) -> ExploreResult<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| ExploreError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json(&text, &path.display().to_string())
    }

    /// The model as pretty JSON (deterministic: same app, same bytes).
    pub fn to_json(&self) -> String {
        // Serialising plain data with string keys cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Writes `app.json`.
    pub fn save(&self, path: &Path) -> ExploreResult<()> {
        let mut text = self.to_json();
        text.push('\n');
        crate::explorer::write_atomic(path, text.as_bytes())
    }

    /// Index of the screen with id `id`.
    ///
    /// # Complexity
    /// O(screens); the simulator keeps its own index for hot paths.
    pub fn screen_index(&self, id: &str) -> Option<usize> {
        self.screens.iter().position(|s| s.id == id)
    }

    /// The screen with id `id`.
    pub fn screen(&self, id: &str) -> Option<&SimScreen> {
        self.screens.iter().find(|s| s.id == id)
    }

    /// Checks the model is consistent: unique screen ids, known activities, existing
    /// targets, a full-screen launch screen.
    pub fn validate(&self, origin: &str) -> ExploreResult<()> {
        let bad = |screen: &str, message: String| ExploreError::InvalidApp {
            origin: origin.to_string(),
            screen: screen.to_string(),
            message,
        };
        if self.package.is_empty() || !self.package.contains('.') {
            return Err(ExploreError::App {
                origin: origin.to_string(),
                message: format!(
                    "field `package`: {:?} is not an Android package name",
                    self.package
                ),
            });
        }
        let activities: HashSet<&str> = self.activities.iter().map(String::as_str).collect();
        let mut ids: HashSet<&str> = HashSet::new();
        for s in &self.screens {
            if s.id.is_empty() {
                return Err(bad("", "field `id` is empty".into()));
            }
            if !ids.insert(&s.id) {
                return Err(bad(&s.id, "duplicated screen id".into()));
            }
            if !activities.contains(s.activity.as_str()) {
                return Err(bad(
                    &s.id,
                    format!("field `activity`: {:?} is not in `activities`", s.activity),
                ));
            }
        }
        match self.screen(&self.launch) {
            None => {
                return Err(ExploreError::App {
                    origin: origin.to_string(),
                    message: format!("field `launch`: no screen has id {:?}", self.launch),
                });
            }
            Some(s) if s.kind != ScreenKind::Full => {
                return Err(bad(&s.id, "the launch screen must have kind `full`".into()));
            }
            Some(_) => {}
        }
        if let Some(intro) = &self.intro {
            match self.screen(&intro.screen) {
                None => {
                    return Err(ExploreError::App {
                        origin: origin.to_string(),
                        message: format!(
                            "field `intro.screen`: no screen has id {:?}",
                            intro.screen
                        ),
                    });
                }
                Some(s) if s.kind != ScreenKind::Full => {
                    return Err(bad(
                        &s.id,
                        "the intro screen (`intro.screen`) must have kind `full`".into(),
                    ));
                }
                Some(_) => {}
            }
        }
        if !(1..=600).contains(&self.seconds_per_action) {
            return Err(ExploreError::App {
                origin: origin.to_string(),
                message: format!(
                    "field `seconds_per_action`: {} is not in 1..=600",
                    self.seconds_per_action
                ),
            });
        }
        if !(0.0..=1.0).contains(&self.crash_rate) {
            return Err(ExploreError::App {
                origin: origin.to_string(),
                message: format!("field `crash_rate`: {} is not in [0, 1]", self.crash_rate),
            });
        }
        for s in &self.screens {
            if let Some(p) = &s.promo {
                match self.screen(p) {
                    None => {
                        return Err(bad(&s.id, format!("field `promo`: no screen has id {p:?}")));
                    }
                    Some(ps) if ps.kind != ScreenKind::Dialog => {
                        return Err(bad(
                            &s.id,
                            format!("field `promo`: screen {p:?} must have kind `dialog`"),
                        ));
                    }
                    Some(_) => {}
                }
            }
            for (i, sec) in s.sections.iter().enumerate() {
                let mut targets: Vec<(&str, &str)> = Vec::new();
                match sec {
                    Section::List { item, .. } => {
                        if let Some(o) = &item.opens {
                            targets.push(("item.opens", o));
                        }
                    }
                    Section::Search { results, .. } => targets.push(("results", results)),
                    Section::Tabs {
                        items, selected, ..
                    } if *selected >= items.len() => {
                        return Err(bad(
                            &s.id,
                            format!(
                                "sections[{i}]: `selected` {selected} but only {} tabs",
                                items.len()
                            ),
                        ));
                    }
                    _ => {}
                }
                for c in section_controls(sec) {
                    if let Some(t) = c.on_tap.target() {
                        targets.push(("on_tap.screen", t));
                    }
                }
                for (field, t) in targets {
                    if !ids.contains(t) {
                        return Err(bad(
                            &s.id,
                            format!("sections[{i}].{field}: no screen has id {t:?}"),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// The screen a start of the app shows first: the intro's first screen, else
    /// `launch`.
    pub fn first_screen(&self) -> &str {
        self.intro
            .as_ref()
            .map_or(self.launch.as_str(), |i| i.screen.as_str())
    }

    /// The functional screens reachable from launch (and the intro) without credentials under
    /// `realism` (with login walls off, the screens behind them count too).
    ///
    /// # Complexity
    /// O(screens + controls): one breadth-first search.
    pub fn reachable(&self, realism: &Realism) -> BTreeSet<String> {
        let index: HashMap<&str, usize> = self
            .screens
            .iter()
            .enumerate()
            .map(|(i, s)| (s.id.as_str(), i))
            .collect();
        let mut seen = vec![false; self.screens.len()];
        let mut queue = VecDeque::new();
        let starts = self.intro.iter().map(|i| i.screen.as_str());
        for start in starts.chain([self.launch.as_str()]) {
            if let Some(&l) = index.get(start) {
                if !seen[l] {
                    seen[l] = true;
                    queue.push_back(l);
                }
            }
        }
        while let Some(i) = queue.pop_front() {
            let s = &self.screens[i];
            let mut next: Vec<&str> = Vec::new();
            if realism.distraction {
                if let Some(p) = &s.promo {
                    next.push(p);
                }
            }
            for sec in &s.sections {
                match sec {
                    Section::List { item, .. } => next.extend(item.opens.as_deref()),
                    Section::Search { results, .. } => next.push(results),
                    _ => {}
                }
                for c in section_controls(sec) {
                    match &c.on_tap {
                        Effect::Open { screen } | Effect::Switch { screen } => next.push(screen),
                        Effect::Login { screen } if !realism.login_walls => next.push(screen),
                        _ => {}
                    }
                }
            }
            for t in next {
                if let Some(&j) = index.get(t) {
                    if !seen[j] {
                        seen[j] = true;
                        queue.push_back(j);
                    }
                }
            }
        }
        self.screens
            .iter()
            .zip(seen)
            .filter(|(s, r)| *r && s.role == ScreenRole::Functional)
            .map(|(s, _)| s.id.clone())
            .collect()
    }

    /// For each screen, the screens one tap away under `realism` (promo overlays with
    /// distraction on, the screens behind sign-in forms with login walls off).
    ///
    /// # Complexity
    /// O(screens + controls).
    pub fn successors(&self, realism: &Realism) -> HashMap<String, Vec<String>> {
        self.screens
            .iter()
            .map(|s| {
                let mut next: Vec<String> = Vec::new();
                if realism.distraction {
                    next.extend(s.promo.clone());
                }
                for sec in &s.sections {
                    match sec {
                        Section::List { item, .. } => next.extend(item.opens.clone()),
                        Section::Search { results, .. } => next.push(results.clone()),
                        _ => {}
                    }
                    for c in section_controls(sec) {
                        match &c.on_tap {
                            Effect::Open { screen } | Effect::Switch { screen } => {
                                next.push(screen.clone());
                            }
                            Effect::Login { screen } if !realism.login_walls => {
                                next.push(screen.clone());
                            }
                            _ => {}
                        }
                    }
                }
                (s.id.clone(), next)
            })
            .collect()
    }

    /// Number of functional screens in the model (reachable or not).
    pub fn functional_screens(&self) -> usize {
        self.screens
            .iter()
            .filter(|s| s.role == ScreenRole::Functional)
            .count()
    }
}

/// Every control of a section, in drawing order.
pub(crate) fn section_controls(sec: &Section) -> Vec<&Control> {
    match sec {
        Section::Toolbar { nav, actions } => nav.iter().chain(actions.iter()).collect(),
        Section::Rows { controls } => controls.iter().collect(),
        Section::Form { submit, .. } => vec![submit],
        Section::Tabs { items, .. } => items.iter().collect(),
        Section::Text { .. }
        | Section::List { .. }
        | Section::Search { .. }
        | Section::Banner { .. } => Vec::new(),
    }
}

/// Mutable access to every control of a section (for drift).
pub(crate) fn section_controls_mut(sec: &mut Section) -> Vec<&mut Control> {
    match sec {
        Section::Toolbar { nav, actions } => nav.iter_mut().chain(actions.iter_mut()).collect(),
        Section::Rows { controls } => controls.iter_mut().collect(),
        Section::Form { submit, .. } => vec![submit],
        Section::Tabs { items, .. } => items.iter_mut().collect(),
        Section::Text { .. }
        | Section::List { .. }
        | Section::Search { .. }
        | Section::Banner { .. } => Vec::new(),
    }
}
