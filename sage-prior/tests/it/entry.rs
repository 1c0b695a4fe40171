//! The entry-screen rule end to end: priors start at the app's first functional screen
//! after launch overlays, whether the graph records its entry or not, and a graph that
//! gives no prior says what it lacks.

use std::fmt::Write as _;
use std::sync::Arc;

use sage_explore::{
    Policy, SimRunSettings, explore_sim_in_memory, find_entry, generate, mark_entry,
};
use sage_graph::{Action, OverlayKind, Screen, ScreenNode, Target, Transition, UiGraph};
use sage_prior::{BuildConfig, XmlDescriber, build_priors, entry_screen, why_no_priors};

fn explored(seed: u64, screens: usize, steps: u64) -> UiGraph {
    let app = Arc::new(generate(seed, screens).expect("generate"));
    let settings = SimRunSettings::new(Policy::Sage, 1, steps);
    let (ex, _) = explore_sim_in_memory(app, &settings).expect("explore");
    ex.session().graph.clone()
}

#[test]
fn the_promo_at_launch_of_issue_19_no_longer_hides_every_prior() {
    // `sage sim generate --seed 9000 --screens 60`, explored by SAGE for 600 steps with
    // seed 1: the launch screen is the promo the app shows on its first launch, and the
    // only recorded way out of it is the BACK that dismissed it.
    let mut g = explored(9000, 60, 600);
    let root = g.root.expect("root");
    let first = find_entry(&g).expect("an entry past the overlays");
    assert_ne!(first.screen, root, "the launch screen is an overlay here");
    assert!(!first.overlays.is_empty());
    assert_eq!(first.overlays[0].screen, root);
    assert!(
        first
            .overlays
            .iter()
            .all(|o| matches!(o.kind, OverlayKind::Promo | OverlayKind::Permission)),
        "{:?}",
        first.overlays
    );
    // Without a recorded entry (a format_version 1 file) the rule is applied on reading.
    let unrecorded = build_priors(&g, &XmlDescriber, &BuildConfig::default()).expect("priors");
    assert!(unrecorded.len() >= 10, "{} priors", unrecorded.len());
    for p in &unrecorded {
        assert_eq!(
            p.path.first(),
            Some(&first.screen),
            "{} starts at the entry",
            p.id
        );
        assert!(
            first.overlays.iter().all(|o| !p.path.contains(&o.screen)),
            "{} passes a launch overlay",
            p.id
        );
    }
    // Recorded, it survives the file round trip and gives the same priors.
    mark_entry(&mut g).expect("entry");
    let back = UiGraph::from_json(&g.to_json().expect("json"), std::path::Path::new("g.json"))
        .expect("reads back");
    assert_eq!(back.entry, g.entry);
    let recorded = build_priors(&back, &XmlDescriber, &BuildConfig::default()).expect("priors");
    assert_eq!(recorded, unrecorded);
}

#[test]
fn launch_screens_are_their_own_entry_when_functional() {
    // Over a few generated apps, the entry is either the launch screen or a screen past
    // overlays, never a promo or a screen of another app.
    for seed in [2, 5] {
        let g = explored(seed, 60, 300);
        let e = entry_screen(&g).expect("entry");
        assert!(
            sage_explore::overlay_kind_in(&g, e).is_none(),
            "app {seed}: {e}"
        );
        let root = g.root.expect("root");
        if sage_explore::overlay_kind_in(&g, root).is_none() {
            assert_eq!(e, root, "app {seed}");
        }
    }
}

fn screen(pkg: &str, labels: &[&str]) -> ScreenNode {
    let mut xml = format!(
        r#"<hierarchy rotation="0"><node class="android.widget.FrameLayout" package="{pkg}" resource-id="" bounds="[0,0][1080,1920]">"#
    );
    for (i, l) in labels.iter().enumerate() {
        let top = 100 + 200 * i;
        let _ = write!(
            xml,
            r#"<node class="android.widget.Button" text="{l}" resource-id="{pkg}:id/b{i}" clickable="true" package="{pkg}" bounds="[0,{top}][1080,{}]"/>"#,
            top + 150
        );
    }
    xml.push_str("</node></hierarchy>");
    ScreenNode::new(Screen::parse(&xml, "<test>").expect("xml"), None, None)
}

/// A splash screen: the app's logo and nothing to tap.
fn splash_screen(pkg: &str) -> ScreenNode {
    let xml = format!(
        r#"<hierarchy rotation="0"><node class="android.widget.FrameLayout" package="{pkg}" resource-id="" bounds="[0,0][1080,1920]"><node class="android.widget.ImageView" package="{pkg}" resource-id="{pkg}:id/logo" bounds="[340,760][740,1160]"/></node></hierarchy>"#
    );
    ScreenNode::new(Screen::parse(&xml, "<test>").expect("xml"), None, None)
}

fn edge(action: Action) -> Transition {
    Transition {
        action,
        region: None,
        seen: 1,
        executed: true,
        verified: true,
    }
}

fn tap(g: &UiGraph, on: sage_graph::ScreenId, i: usize) -> Action {
    let s = &g.screen(on).unwrap().screen;
    let n = s.nodes.iter().filter(|n| n.flags.clickable).nth(i).unwrap();
    Action::Tap {
        target: Target::of(s, n),
    }
}

#[test]
fn onboarding_pages_and_a_permission_dialog_come_before_the_entry() {
    let mut g = UiGraph::new("com.example");
    let perm = g.add_screen(screen(
        "com.android.permissioncontroller",
        &["Allow", "Don't allow"],
    ));
    let page1 = g.add_screen(screen("com.example", &["Skip", "Next"]));
    let page2 = g.add_screen(screen("com.example", &["Get started"]));
    let home = g.add_screen(screen(
        "com.example",
        &["Search", "Library", "Profile", "Settings"],
    ));
    let detail = g.add_screen(screen(
        "com.example",
        &["Play", "Share", "Download", "Rate", "Queue", "Lyrics"],
    ));
    let a = tap(&g, perm, 0);
    g.add_transition(perm, page1, edge(a));
    let a = tap(&g, page1, 1);
    g.add_transition(page1, page2, edge(a));
    let a = tap(&g, page2, 0);
    g.add_transition(page2, home, edge(a));
    let a = tap(&g, home, 0);
    g.add_transition(home, detail, edge(a));
    let e = find_entry(&g).expect("entry");
    assert_eq!(e.screen, home);
    let kinds: Vec<OverlayKind> = e.overlays.iter().map(|o| o.kind).collect();
    assert_eq!(
        kinds,
        [
            OverlayKind::Permission,
            OverlayKind::Onboarding,
            OverlayKind::Onboarding
        ]
    );
    let priors = build_priors(&g, &XmlDescriber, &BuildConfig::default()).expect("priors");
    assert_eq!(priors.len(), 1);
    assert_eq!(priors[0].path, vec![home, detail]);
}

#[test]
fn graphs_without_priors_say_what_they_lack() {
    // One screen.
    let mut g = UiGraph::new("com.example");
    g.add_screen(screen(
        "com.example",
        &["Search", "Library", "Profile", "Settings"],
    ));
    assert!(
        build_priors(&g, &XmlDescriber, &BuildConfig::default())
            .unwrap()
            .is_empty()
    );
    assert!(
        why_no_priors(&g).contains("one screen"),
        "{}",
        why_no_priors(&g)
    );

    // A splash screen whose way on was never recorded: no entry, and the error names it.
    let mut g = UiGraph::new("com.example");
    let splash = g.add_screen(splash_screen("com.example"));
    let err = build_priors(&g, &XmlDescriber, &BuildConfig::default()).unwrap_err();
    assert!(err.to_string().contains("launch overlay"), "{err}");
    assert!(
        err.to_string().contains(&format!("{splash} (splash)")),
        "{err}"
    );

    // A functional entry whose only transitions go back or home.
    let mut g = UiGraph::new("com.example");
    let home = g.add_screen(screen(
        "com.example",
        &["Search", "Library", "Profile", "Settings"],
    ));
    let other = g.add_screen(screen(
        "com.example",
        &["Play", "Share", "Download", "Rate", "Queue", "Lyrics"],
    ));
    g.add_transition(home, other, edge(Action::Back));
    let why = why_no_priors(&g);
    assert!(
        why.contains("no forward transition") && why.contains("back"),
        "{why}"
    );
}

/// A screen whose buttons have the given resource ids and labels.
fn screen_ids(pkg: &str, buttons: &[(&str, &str)]) -> ScreenNode {
    let mut xml = format!(
        r#"<hierarchy rotation="0"><node class="android.widget.FrameLayout" package="{pkg}" resource-id="" bounds="[0,0][1080,1920]">"#
    );
    for (i, (id, l)) in buttons.iter().enumerate() {
        let top = 100 + 200 * i;
        let _ = write!(
            xml,
            r#"<node class="android.widget.Button" text="{l}" resource-id="{pkg}:id/{id}" clickable="true" package="{pkg}" bounds="[0,{top}][1080,{}]"/>"#,
            top + 150
        );
    }
    xml.push_str("</node></hierarchy>");
    ScreenNode::new(Screen::parse(&xml, "<test>").expect("xml"), None, None)
}

/// Home, Explore (a tab), an item of Explore, Camera; with `overlays`, the Explore tab
/// shows a promo on its first visit (dismissed by BACK) and Camera a permission dialog
/// (answered `Allow`), as the exploration met them.
fn app_with_mid_path_overlays(overlays: bool) -> UiGraph {
    let mut g = UiGraph::new("com.example");
    let home = g.add_screen(screen_ids(
        "com.example",
        &[
            ("tab_explore", "Explore"),
            ("camera", "Camera"),
            ("b2", "Help"),
        ],
    ));
    let explore = g.add_screen(screen_ids(
        "com.example",
        &[("item", "Trending"), ("b1", "Filters"), ("b2", "Sort")],
    ));
    let item = g.add_screen(screen_ids(
        "com.example",
        &[("play", "Play"), ("share", "Share"), ("b2", "Save")],
    ));
    let camera = g.add_screen(screen_ids(
        "com.example",
        &[("shutter", "Shutter"), ("flip", "Flip"), ("b2", "Flash")],
    ));
    let to_explore = tap(&g, home, 0);
    let to_camera = tap(&g, home, 1);
    if overlays {
        let promo = g.add_screen(screen_ids(
            "com.example",
            &[("promo_cta", "Get offer"), ("promo_dismiss", "No thanks")],
        ));
        let perm = g.add_screen(screen(
            "com.android.permissioncontroller",
            &["Allow", "Don't allow"],
        ));
        g.add_transition(home, promo, edge(to_explore));
        g.add_transition(promo, explore, edge(Action::Back));
        g.add_transition(home, perm, edge(to_camera));
        let allow = tap(&g, perm, 0);
        g.add_transition(perm, camera, edge(allow));
    } else {
        g.add_transition(home, explore, edge(to_explore));
        g.add_transition(home, camera, edge(to_camera));
    }
    let a = tap(&g, explore, 0);
    g.add_transition(explore, item, edge(a));
    g
}

#[test]
fn overlays_met_after_a_forward_step_are_passed_through() {
    let plain = build_priors(
        &app_with_mid_path_overlays(false),
        &XmlDescriber,
        &BuildConfig::default(),
    )
    .expect("priors");
    let g = app_with_mid_path_overlays(true);
    let through = build_priors(&g, &XmlDescriber, &BuildConfig::default()).expect("priors");
    // The same priors whether or not the exploration met the overlays: goals, texts and
    // screens; only the edges (and the record of the overlays) differ.
    let view = |ps: &[sage_prior::Prior]| -> Vec<(String, String, Vec<u32>)> {
        ps.iter()
            .map(|p| {
                (
                    p.goal.clone(),
                    p.text.clone(),
                    p.path.iter().map(|s| s.0).collect(),
                )
            })
            .collect()
    };
    assert!(plain.len() >= 3, "{plain:#?}");
    assert_eq!(view(&through), view(&plain));
    assert!(
        plain
            .iter()
            .all(|p| p.steps.iter().all(|s| s.overlays.is_empty()))
    );
    // The first step of the prior to the item passes the promo, dismissed by BACK; the
    // camera's passes the permission dialog, answered by its `Allow`.
    let to_item = through
        .iter()
        .find(|p| p.path.len() == 3)
        .expect("a prior to the item");
    let first = &to_item.steps[0];
    assert_eq!(first.overlays.len(), 1, "{first:?}");
    assert_eq!(first.overlays[0].kind, OverlayKind::Promo);
    assert_eq!(first.overlays[0].action, Action::Back);
    assert_eq!(first.overlays[0].to, first.to);
    assert_eq!(first.edge_target(), first.overlays[0].screen);
    let camera = through
        .iter()
        .find(|p| {
            p.steps[0]
                .overlays
                .iter()
                .any(|o| o.kind == OverlayKind::Permission)
        })
        .expect("a prior through the permission dialog");
    assert_eq!(camera.path.len(), 2);
    assert_eq!(
        camera.steps[0].overlays[0]
            .action
            .target()
            .map(Target::label)
            .as_deref(),
        Some("Allow")
    );
    // No prior visits an overlay screen.
    for p in &through {
        for s in &p.path {
            assert!(
                sage_explore::mid_path_overlay_kind(&g, *s).is_none(),
                "{}",
                p.id
            );
        }
    }
}

#[test]
fn an_overlay_with_no_recorded_dismissal_is_no_way_on() {
    // The promo's dismissal was never recorded: the step into it leads nowhere, and the
    // message says so.
    let mut g = UiGraph::new("com.example");
    let home = g.add_screen(screen_ids("com.example", &[("tab_explore", "Explore")]));
    let promo = g.add_screen(screen_ids(
        "com.example",
        &[("promo_cta", "Get offer"), ("promo_dismiss", "No thanks")],
    ));
    let a = tap(&g, home, 0);
    g.add_transition(home, promo, edge(a));
    assert!(
        build_priors(&g, &XmlDescriber, &BuildConfig::default())
            .expect("priors")
            .is_empty()
    );
    let why = why_no_priors(&g);
    assert!(
        why.contains("promo overlay with no recorded dismissal"),
        "{why}"
    );
}

#[test]
fn the_promos_on_first_tab_visits_of_sweep_app_14_are_passed_through() {
    // App 14 of `sage demo sweep --apps 50` (136 screens, 100 SAGE steps, seed 14): both
    // tabs the home screen leads to show a promo on their first visit, so every recorded
    // forward step out of the entry screen landed on a promo, dismissed by BACK.
    let g = explored(14, 136, 100);
    let entry = entry_screen(&g).expect("entry");
    let into_promo = g
        .outgoing(entry)
        .iter()
        .filter(|(to, t)| {
            sage_explore::mid_path_overlay_kind(&g, *to) == Some(OverlayKind::Promo)
                && !matches!(t.action, Action::Back | Action::Home)
        })
        .count();
    assert!(
        into_promo >= 1,
        "the case: a step from the entry into a promo"
    );
    let priors = build_priors(&g, &XmlDescriber, &BuildConfig::default()).expect("priors");
    assert!(
        priors.len() >= 5,
        "{} priors: {}",
        priors.len(),
        why_no_priors(&g)
    );
    let through: Vec<_> = priors
        .iter()
        .filter(|p| p.steps.iter().any(|s| !s.overlays.is_empty()))
        .collect();
    assert!(!through.is_empty());
    for p in &priors {
        assert!(
            p.path
                .iter()
                .all(|s| sage_explore::mid_path_overlay_kind(&g, *s).is_none()),
            "{} visits an overlay",
            p.id
        );
        for s in &p.steps {
            if let Some(last) = s.overlays.last() {
                assert_eq!(last.to, s.to, "{}", p.id);
            }
        }
    }
}
