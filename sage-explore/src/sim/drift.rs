//! Version drift: a v2 of an app with the changes seen between real app versions, and
//! a log of what changed (docs/formats.md).

use std::path::Path;

use rand::seq::IndexedRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::model::{
    BackRule, Control, ControlClass, Effect, ScreenKind, ScreenRole, Section, SimApp, SimScreen,
    section_controls, section_controls_mut,
};
use super::render::mix;
use crate::error::{ExploreError, ExploreResult};

/// The `format_version` of drift logs.
pub const DRIFT_LOG_FORMAT_VERSION: u32 = 1;

/// How many changes of each kind [`drift`] makes (it makes fewer when the app offers
/// no place for one; the log tells what was done).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct DriftSettings {
    /// Controls renamed.
    pub renames: usize,
    /// Entry points moved to another screen.
    pub moves: usize,
    /// Steps added (an intermediate screen on the way to a target).
    pub added_steps: usize,
    /// Steps removed (a shortcut past an intermediate screen).
    pub removed_steps: usize,
    /// Detours inserted (an interstitial dialog before a target).
    pub detours: usize,
    /// Re-obfuscate every resource-id.
    pub reobfuscate: bool,
}

impl Default for DriftSettings {
    fn default() -> Self {
        DriftSettings {
            renames: 4,
            moves: 2,
            added_steps: 2,
            removed_steps: 1,
            detours: 1,
            reobfuscate: true,
        }
    }
}

/// One change between the two versions.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case")]
pub enum DriftChange {
    /// A control's text changed.
    ControlRenamed {
        /// Screen the control is on.
        screen: String,
        /// The control's resource-id (short name, before re-obfuscation).
        control: String,
        /// Old text.
        from: String,
        /// New text.
        to: String,
    },
    /// An entry point moved from one screen to another.
    EntryMoved {
        /// The control's text.
        control: String,
        /// Where it was.
        from_screen: String,
        /// Where it is now.
        to_screen: String,
        /// The screen it opens.
        target: String,
    },
    /// A new intermediate screen now stands between a control and its target.
    StepAdded {
        /// Screen of the control.
        screen: String,
        /// The control's text.
        control: String,
        /// The new screen's id.
        inserted: String,
        /// The original target.
        target: String,
    },
    /// A control now opens its target's child directly, skipping a screen.
    StepRemoved {
        /// Screen of the control.
        screen: String,
        /// The control's text.
        control: String,
        /// The screen no longer on the way.
        skipped: String,
        /// The screen now opened directly.
        target: String,
    },
    /// An interstitial dialog now appears before the target.
    DetourInserted {
        /// Screen of the control.
        screen: String,
        /// The control's text.
        control: String,
        /// The new dialog's id.
        detour: String,
        /// The original target, reached through the dialog's "Continue".
        target: String,
    },
    /// Every resource-id was re-obfuscated.
    IdsReobfuscated {
        /// The new salt ([`SimApp::id_salt`]).
        salt: u64,
        /// Examples of the renaming, `old -> new` as rendered (first 20 in model order).
        examples: Vec<(String, String)>,
    },
}

/// What [`drift`] changed.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct DriftLog {
    /// Always [`DRIFT_LOG_FORMAT_VERSION`].
    pub format_version: u32,
    /// Package of the app.
    pub package: String,
    /// Seed of the drift.
    pub seed: u64,
    /// The changes, in the order they were made.
    pub changes: Vec<DriftChange>,
}

impl DriftLog {
    /// The log as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Writes the log.
    pub fn save(&self, path: &Path) -> ExploreResult<()> {
        let mut t = self.to_json();
        t.push('\n');
        crate::explorer::write_atomic(path, t.as_bytes())
    }

    /// Parses a log; `origin` names the input in errors.
    pub fn from_json(text: &str, origin: &str) -> ExploreResult<Self> {
        let log: DriftLog = serde_json::from_str(text).map_err(|e| ExploreError::App {
            origin: origin.to_string(),
            message: format!("line {}, column {}: {e}", e.line(), e.column()),
        })?;
        if log.format_version != DRIFT_LOG_FORMAT_VERSION {
            return Err(ExploreError::App {
                origin: origin.to_string(),
                message: format!(
                    "field `format_version`: version {} is not supported (this build reads {DRIFT_LOG_FORMAT_VERSION})",
                    log.format_version
                ),
            });
        }
        Ok(log)
    }
}

const SYNONYMS: &[(&str, &str)] = &[
    ("Settings", "Preferences"),
    ("Sign in", "Log in"),
    ("Profile", "Account"),
    ("Search", "Find"),
    ("Notifications", "Alerts"),
    ("About", "Info"),
    ("Save", "Done"),
    ("Home", "Start"),
    ("Explore", "Discover"),
    ("Library", "Collection"),
    ("Privacy", "Privacy and safety"),
    ("Appearance", "Display"),
    ("Security", "Security and login"),
    ("Downloads", "Offline"),
    ("Theme", "Colors"),
    ("History", "Activity"),
    ("Help", "Support"),
];

fn renamed(text: &str, rng: &mut ChaCha8Rng) -> String {
    if let Some((_, to)) = SYNONYMS.iter().find(|(from, _)| *from == text) {
        return (*to).to_string();
    }
    if let Some((from, _)) = SYNONYMS.iter().find(|(_, to)| *to == text) {
        return (*from).to_string();
    }
    match rng.random_range(0..3) {
        0 => format!("{text} settings"),
        1 => format!("Manage {}", text.to_lowercase()),
        _ => format!("My {}", text.to_lowercase()),
    }
}

/// Where a control is: (screen index, section index, control index).
type ControlAt = (usize, usize, usize);

/// Every control opening another
/// full screen, in model order.
fn open_controls(app: &SimApp) -> Vec<ControlAt> {
    let mut out = Vec::new();
    for (si, s) in app.screens.iter().enumerate() {
        if s.role != ScreenRole::Functional || s.kind == ScreenKind::Drawer {
            continue;
        }
        for (ki, sec) in s.sections.iter().enumerate() {
            if !matches!(sec, Section::Rows { .. }) {
                continue;
            }
            for (ci, c) in section_controls(sec).iter().enumerate() {
                if let Effect::Open { screen } = &c.on_tap {
                    if app
                        .screen(screen)
                        .is_some_and(|t| t.kind == ScreenKind::Full)
                    {
                        out.push((si, ki, ci));
                    }
                }
            }
        }
    }
    out
}

fn rows_len(s: &SimScreen) -> usize {
    s.sections
        .iter()
        .map(|x| match x {
            Section::Rows { controls } => controls.len(),
            _ => 0,
        })
        .sum()
}

fn control_at(app: &mut SimApp, at: (usize, usize, usize)) -> Option<&mut Control> {
    let sec = app.screens.get_mut(at.0)?.sections.get_mut(at.1)?;
    section_controls_mut(sec).into_iter().nth(at.2)
}

fn control_ref(app: &SimApp, at: (usize, usize, usize)) -> Option<&Control> {
    let sec = app.screens.get(at.0)?.sections.get(at.1)?;
    section_controls(sec).get(at.2).copied()
}

fn unique_id(app: &SimApp, base: &str) -> String {
    let mut id = base.to_string();
    let mut n = 2;
    while app.screen(&id).is_some() {
        id = format!("{base}_{n}");
        n += 1;
    }
    id
}

/// Makes version 2 of `app`: renamed controls, moved entry points, added and removed
/// steps, detours and re-obfuscated resource-ids, as `settings` asks. Deterministic per
/// `(app, seed)`. The result is a valid app; its launch screen and the screens
/// reachable before stay reachable.
///
/// # Complexity
/// O(changes x (screens + controls)).
pub fn drift(
    app: &SimApp,
    seed: u64,
    settings: &DriftSettings,
) -> ExploreResult<(SimApp, DriftLog)> {
    let mut v2 = app.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(mix(seed ^ 0xD41F_7000));
    let mut changes = Vec::new();

    // Renames: any labelled control that navigates.
    for _ in 0..settings.renames {
        let mut cands = Vec::new();
        for (si, s) in v2.screens.iter().enumerate() {
            for (ki, sec) in s.sections.iter().enumerate() {
                for (ci, c) in section_controls(sec).iter().enumerate() {
                    if !c.text.is_empty() && c.on_tap.target().is_some() {
                        cands.push((si, ki, ci));
                    }
                }
            }
        }
        let Some(&at) = cands.choose(&mut rng) else {
            break;
        };
        let screen = v2.screens[at.0].id.clone();
        let Some(c) = control_at(&mut v2, at) else {
            continue;
        };
        let from = c.text.clone();
        let to = renamed(&from, &mut rng);
        c.text.clone_from(&to);
        changes.push(DriftChange::ControlRenamed {
            screen,
            control: c.id.clone(),
            from,
            to,
        });
    }

    // Moved entry points: to a sibling sub-page when there is one, else elsewhere.
    let reachable = app.reachable(&super::model::Realism::all());
    for _ in 0..settings.moves {
        let cands = open_controls(&v2);
        let Some(&at) = cands.choose(&mut rng) else {
            break;
        };
        let Some(ctrl) = control_at(&mut v2, at).map(|c| c.clone()) else {
            continue;
        };
        let target = ctrl.on_tap.target().unwrap_or("").to_string();
        let host_id = v2.screens[at.0].id.clone();
        let siblings: Vec<usize> = cands
            .iter()
            .filter(|&&(si, _, _)| si == at.0)
            .filter_map(|&o| {
                control_ref(&v2, o).and_then(|c| c.on_tap.target().map(str::to_string))
            })
            .filter(|t| *t != target)
            .filter_map(|t| v2.screen_index(&t))
            .filter(|&i| v2.screens[i].kind == ScreenKind::Full && rows_len(&v2.screens[i]) < 7)
            .collect();
        let dest = if let Some(&d) = siblings.choose(&mut rng) {
            d
        } else {
            let others: Vec<usize> = v2
                .screens
                .iter()
                .enumerate()
                .filter(|(i, s)| {
                    *i != at.0
                        && s.kind == ScreenKind::Full
                        && s.role == ScreenRole::Functional
                        && s.id != target
                        && s.sections.iter().any(|x| matches!(x, Section::Rows { .. }))
                        && rows_len(s) < 7
                        && reachable.contains(&s.id)
                })
                .map(|(i, _)| i)
                .collect();
            let Some(&d) = others.choose(&mut rng) else {
                continue;
            };
            d
        };
        if let Some(Section::Rows { controls }) = v2.screens[at.0].sections.get_mut(at.1) {
            if at.2 < controls.len() {
                controls.remove(at.2);
            }
        }
        let dest_id = v2.screens[dest].id.clone();
        if let Some(Section::Rows { controls }) = v2.screens[dest]
            .sections
            .iter_mut()
            .find(|x| matches!(x, Section::Rows { .. }))
        {
            controls.push(ctrl.clone());
        }
        changes.push(DriftChange::EntryMoved {
            control: ctrl.text.clone(),
            from_screen: host_id,
            to_screen: dest_id,
            target,
        });
    }

    // Added steps: an intermediate hub screen.
    for _ in 0..settings.added_steps {
        let cands = open_controls(&v2);
        let Some(&at) = cands.choose(&mut rng) else {
            break;
        };
        let Some(ctrl) = control_at(&mut v2, at).map(|c| c.clone()) else {
            continue;
        };
        let target = ctrl.on_tap.target().unwrap_or("").to_string();
        let host = &v2.screens[at.0];
        let id = unique_id(&v2, &format!("{}.step", host.id));
        let target_title = v2
            .screen(&target)
            .map_or_else(|| ctrl.text.clone(), |t| t.title.clone());
        let screen = SimScreen {
            id: id.clone(),
            activity: host.activity.clone(),
            title: ctrl.text.clone(),
            role: ScreenRole::Functional,
            kind: ScreenKind::Full,
            layout: format!("fragment_{}", id.replace('.', "_")),
            sections: vec![
                Section::Toolbar {
                    nav: Some(Control {
                        id: String::new(),
                        class: ControlClass::Icon,
                        text: String::new(),
                        desc: "Navigate up".into(),
                        on_tap: Effect::Back,
                    }),
                    actions: vec![],
                },
                Section::Text {
                    id: "intro".into(),
                    text: format!("Everything about {}", ctrl.text.to_lowercase()),
                    content: super::model::TextContent::Static,
                },
                Section::Rows {
                    controls: vec![Control {
                        id: format!("row_open_{}", rng.random_range(100..999)),
                        class: ControlClass::Row,
                        text: target_title,
                        desc: String::new(),
                        on_tap: Effect::Open {
                            screen: target.clone(),
                        },
                    }],
                },
            ],
            back: BackRule::Pop,
            slow: false,
            crashy: false,
            promo: None,
        };
        v2.screens.push(screen);
        if let Some(c) = control_at(&mut v2, at) {
            c.on_tap = Effect::Open { screen: id.clone() };
        }
        changes.push(DriftChange::StepAdded {
            screen: v2.screens[at.0].id.clone(),
            control: ctrl.text.clone(),
            inserted: id,
            target,
        });
    }

    // Removed steps: A -> M -> B becomes A -> B.
    for _ in 0..settings.removed_steps {
        // (control, skipped screen, new target, control text)
        let cands: Vec<(ControlAt, String, String, String)> = open_controls(&v2)
            .into_iter()
            .filter_map(|at| {
                let c = section_controls(v2.screens[at.0].sections.get(at.1)?)
                    .get(at.2)
                    .copied()?;
                let mid = c.on_tap.target()?.to_string();
                let m = v2.screen(&mid)?;
                let next: Vec<&Control> = m
                    .sections
                    .iter()
                    .filter(|x| matches!(x, Section::Rows { .. }))
                    .flat_map(section_controls)
                    .filter(|c| matches!(c.on_tap, Effect::Open { .. }))
                    .collect();
                let n = next.first()?;
                let b = n.on_tap.target()?.to_string();
                (b != v2.screens[at.0].id).then(|| (at, mid, b, c.text.clone()))
            })
            .collect();
        let Some((at, mid, b, text)) = cands.choose(&mut rng).cloned() else {
            break;
        };
        if let Some(c) = control_at(&mut v2, at) {
            c.on_tap = Effect::Open { screen: b.clone() };
        }
        // The skipped screen stays reachable from elsewhere only if something else
        // opens it; it remains in the model either way (dead code in a real app).
        changes.push(DriftChange::StepRemoved {
            screen: v2.screens[at.0].id.clone(),
            control: text,
            skipped: mid,
            target: b,
        });
    }

    // Detours: an interstitial dialog before the target.
    for _ in 0..settings.detours {
        let cands = open_controls(&v2);
        let Some(&at) = cands.choose(&mut rng) else {
            break;
        };
        let Some(ctrl) = control_at(&mut v2, at).map(|c| c.clone()) else {
            continue;
        };
        let target = ctrl.on_tap.target().unwrap_or("").to_string();
        let id = unique_id(&v2, &format!("{}.whats_new", v2.screens[at.0].id));
        let activity = v2.screens[at.0].activity.clone();
        v2.screens.push(SimScreen {
            id: id.clone(),
            activity,
            title: "What's new".into(),
            role: ScreenRole::Functional,
            kind: ScreenKind::Dialog,
            layout: "whats_new_dialog".into(),
            sections: vec![
                Section::Text {
                    id: "whats_new_text".into(),
                    text: format!("{} has a new look.", ctrl.text),
                    content: super::model::TextContent::Static,
                },
                Section::Rows {
                    controls: vec![
                        Control {
                            id: "btn_continue".into(),
                            class: ControlClass::Button,
                            text: "Continue".into(),
                            desc: String::new(),
                            on_tap: Effect::Switch {
                                screen: target.clone(),
                            },
                        },
                        Control {
                            id: "btn_not_now".into(),
                            class: ControlClass::Button,
                            text: "Not now".into(),
                            desc: String::new(),
                            on_tap: Effect::Back,
                        },
                    ],
                },
            ],
            back: BackRule::Pop,
            slow: false,
            crashy: false,
            promo: None,
        });
        if let Some(c) = control_at(&mut v2, at) {
            c.on_tap = Effect::Open { screen: id.clone() };
        }
        changes.push(DriftChange::DetourInserted {
            screen: v2.screens[at.0].id.clone(),
            control: ctrl.text,
            detour: id,
            target,
        });
    }

    if settings.reobfuscate {
        let mut salt = mix(seed ^ 0x0BF5);
        if salt == 0 || salt == app.id_salt {
            salt = salt.wrapping_add(1).max(1);
        }
        v2.id_salt = salt;
        let mut examples = Vec::new();
        'outer: for s in &v2.screens {
            for sec in &s.sections {
                for c in section_controls(sec) {
                    if !c.id.is_empty()
                        && !c.id.contains(":id/")
                        && !examples.iter().any(|(o, _): &(String, String)| *o == c.id)
                    {
                        examples.push((
                            super::model::obfuscated(&c.id, app.id_salt),
                            super::model::obfuscated(&c.id, salt),
                        ));
                        if examples.len() >= 20 {
                            break 'outer;
                        }
                    }
                }
            }
        }
        changes.push(DriftChange::IdsReobfuscated { salt, examples });
    }
    v2.validate("<drifted>")?;
    let log = DriftLog {
        format_version: DRIFT_LOG_FORMAT_VERSION,
        package: app.package.clone(),
        seed,
        changes,
    };
    Ok((v2, log))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::generate;
    use crate::sim::model::Realism;

    #[test]
    fn drift_is_deterministic_valid_and_logged() {
        let app = generate(21, 150).unwrap();
        let (a, la) = drift(&app, 3, &DriftSettings::default()).unwrap();
        let (b, lb) = drift(&app, 3, &DriftSettings::default()).unwrap();
        assert_eq!(a.to_json(), b.to_json());
        assert_eq!(la, lb);
        let (c, _) = drift(&app, 4, &DriftSettings::default()).unwrap();
        assert_ne!(a.to_json(), c.to_json());
        assert_ne!(a, app);
        let kinds: Vec<&str> = la
            .changes
            .iter()
            .map(|c| match c {
                DriftChange::ControlRenamed { .. } => "rename",
                DriftChange::EntryMoved { .. } => "move",
                DriftChange::StepAdded { .. } => "add",
                DriftChange::StepRemoved { .. } => "remove",
                DriftChange::DetourInserted { .. } => "detour",
                DriftChange::IdsReobfuscated { .. } => "ids",
            })
            .collect();
        for k in ["rename", "move", "add", "remove", "detour", "ids"] {
            assert!(kinds.contains(&k), "{k} missing from {kinds:?}");
        }
        let back = DriftLog::from_json(&la.to_json(), "<log>").unwrap();
        assert_eq!(back, la);
        assert!(
            DriftLog::from_json(
                "{\"format_version\": 7, \"package\": \"a.b\", \"seed\": 1, \"changes\": []}",
                "x.json"
            )
            .unwrap_err()
            .to_string()
            .contains("version 7")
        );
    }

    #[test]
    fn drift_changes_what_the_log_says() {
        let app = generate(8, 120).unwrap();
        let (v2, log) = drift(&app, 1, &DriftSettings::default()).unwrap();
        for c in &log.changes {
            match c {
                DriftChange::ControlRenamed { screen, to, .. } => {
                    let s = v2.screen(screen).unwrap();
                    assert!(
                        s.sections
                            .iter()
                            .flat_map(section_controls)
                            .any(|c| &c.text == to)
                    );
                }
                DriftChange::StepAdded {
                    inserted, target, ..
                } => {
                    let s = v2.screen(inserted).unwrap();
                    assert!(
                        s.sections
                            .iter()
                            .flat_map(section_controls)
                            .any(|c| c.on_tap.target() == Some(target))
                    );
                }
                DriftChange::DetourInserted { detour, .. } => assert!(v2.screen(detour).is_some()),
                DriftChange::IdsReobfuscated { salt, examples } => {
                    assert_eq!(v2.id_salt, *salt);
                    assert!(examples.iter().all(|(a, b)| a != b));
                }
                _ => {}
            }
        }
        // What was reachable stays reachable, except screens a removed step skipped.
        let skipped: Vec<&String> = log
            .changes
            .iter()
            .filter_map(|c| match c {
                DriftChange::StepRemoved { skipped, .. } => Some(skipped),
                _ => None,
            })
            .collect();
        let before = app.reachable(&Realism::all());
        let after = v2.reachable(&Realism::all());
        for id in before.difference(&after) {
            assert!(
                skipped.contains(&id) || skipped.iter().any(|s| id.starts_with(s.as_str())),
                "{id} lost"
            );
        }
        // Re-obfuscated ids show up in the rendered XML.
        let mut d1 = crate::SimDevice::new(app.clone(), 1).with_realism(Realism::none());
        let mut d2 = crate::SimDevice::new(v2, 1).with_realism(Realism::none());
        use crate::Device;
        d1.restart_app().unwrap();
        d2.restart_app().unwrap();
        let (x1, x2) = (d1.dump_xml(), d2.dump_xml());
        assert!(x1.contains(":id/bottom_navigation"));
        assert!(!x2.contains(":id/bottom_navigation"));
        assert!(x2.contains("android:id/content"), "system ids stay");
    }
}
