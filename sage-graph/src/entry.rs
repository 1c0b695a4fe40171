//! The entry screen of a graph, and the launch overlays in front of it.
//!
//! Apps open with promos, permission dialogs, onboarding pages, "what's new" sheets and
//! splash screens. The screen an exploration met first (`UiGraph::root`) is whatever the
//! launch happened to show; the *entry screen* is the app's first functional screen once
//! those launch overlays are dismissed. Priors, online tasks and retrieval start there.
//!
//! This module holds the record only ([`LaunchEntry`], stored in `graph.json` from
//! format_version 2). The rule that finds the entry lives with the region annotator in
//! `sage-explore` (`sage_explore::find_entry`), which the explorer applies before it
//! writes a graph and which readers apply to graphs recorded without an entry.

use serde::{Deserialize, Serialize};

use crate::action::Action;
use crate::graph::ScreenId;

/// What kind of launch overlay a screen is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum OverlayKind {
    /// A promo or ad interstitial of the app (most of its controls are distractions).
    Promo,
    /// A system permission dialog (`com.android.permissioncontroller` and kin).
    Permission,
    /// Another system surface or app in front of the app at launch (the launcher, an ANR
    /// dialog, a store page).
    System,
    /// An onboarding page (`Skip`, `Next`, `Get started`).
    Onboarding,
    /// A "what's new" sheet (`What's new`, `Got it`).
    WhatsNew,
    /// A splash screen: no control to touch; it goes away by itself or by BACK.
    Splash,
}

impl OverlayKind {
    /// The name used in files and messages (`promo`, `permission`, ...).
    pub fn as_str(self) -> &'static str {
        match self {
            OverlayKind::Promo => "promo",
            OverlayKind::Permission => "permission",
            OverlayKind::System => "system",
            OverlayKind::Onboarding => "onboarding",
            OverlayKind::WhatsNew => "whats_new",
            OverlayKind::Splash => "splash",
        }
    }
}

impl std::fmt::Display for OverlayKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One launch overlay on the way from the launch screen to the entry screen, and the
/// recorded transition that dismissed it.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct LaunchOverlay {
    /// The overlay screen.
    pub screen: ScreenId,
    /// What kind of overlay it is.
    pub kind: OverlayKind,
    /// The transition that dismissed it (its position in `UiGraph::transitions`).
    pub transition: u32,
    /// The action of that transition (a copy, so that a reader needs no lookup).
    pub action: Action,
    /// Where the dismissal landed: the next overlay or the entry screen.
    pub to: ScreenId,
}

/// The entry screen of a graph and the launch overlays dismissed to reach it, in the
/// order they are met after launch (empty when the launch screen is functional).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LaunchEntry {
    /// The app's first functional screen after launch overlays are dismissed.
    pub screen: ScreenId,
    /// The overlays in front of it, first met first.
    #[serde(default)]
    pub overlays: Vec<LaunchOverlay>,
}
