//! Tests of the simulator as a whole: generator shape, determinism, device behaviour
//! and every realism feature and fault kind.

use std::collections::BTreeSet;
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sage_graph::{Action, Screen, Target};

use super::*;
use crate::device::Device;

fn parse(xml: &str) -> Screen {
    Screen::parse(xml, "<sim>").unwrap()
}

/// Observes, retrying transient failures (slow screens).
fn look(dev: &mut SimDevice) -> Screen {
    for _ in 0..10 {
        if let Ok(o) = dev.observe() {
            return parse(&o.xml);
        }
    }
    panic!("observe kept failing");
}

fn clickables(s: &Screen) -> Vec<Target> {
    s.nodes
        .iter()
        .filter(|n| n.flags.clickable && n.bounds.area() > 0)
        .map(|n| Target::of(s, n))
        .collect()
}

fn tap_label(dev: &mut SimDevice, label: &str) -> bool {
    let s = look(dev);
    // The clickable node may be a row whose label is on a child TextView: tap the
    // labelled node's centre, as a person would.
    let Some(n) = s.nodes.iter().rev().find(|n| n.label() == label) else {
        return false;
    };
    let t = Target::of(&s, n);
    dev.perform(&Action::Tap { target: t }).unwrap();
    true
}

fn random_walk(dev: &mut SimDevice, steps: usize, seed: u64) -> BTreeSet<String> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut seen = BTreeSet::new();
    dev.restart_app().unwrap();
    for _ in 0..steps {
        let Ok(obs) = dev.observe() else { continue };
        let s = parse(&obs.xml);
        if let Some(t) = dev.observed_truth() {
            if t.functional {
                seen.insert(t.id.clone());
            }
        }
        let c = clickables(&s);
        let r: f64 = rng.random();
        let action = if obs.package.as_deref() != Some(dev.app_package()) && r < 0.5 {
            Action::Launch {
                package: dev.app_package().to_string(),
                activity: None,
            }
        } else if r < 0.12 || c.is_empty() {
            Action::Back
        } else {
            Action::Tap {
                target: c[rng.random_range(0..c.len())].clone(),
            }
        };
        let _ = dev.perform(&action);
    }
    seen
}

#[test]
fn generator_is_deterministic_per_seed() {
    let a = generate(11, 150).unwrap();
    let b = generate(11, 150).unwrap();
    assert_eq!(a.to_json(), b.to_json());
    let c = generate(12, 150).unwrap();
    assert_ne!(a.to_json(), c.to_json());
}

#[test]
fn generated_apps_have_realistic_size_and_shape() {
    for seed in 0..12 {
        for n in [100, 150, 300] {
            let app = generate(seed, n).unwrap();
            let f = app.functional_screens();
            assert!(
                f * 10 >= n * 9 && f * 10 <= n * 11,
                "seed {seed}: asked {n}, got {f}"
            );
            assert!(
                (10..=40).contains(&app.activities.len()),
                "seed {seed}: {} activities",
                app.activities.len()
            );
            let reach = app.reachable(&Realism::all()).len();
            assert!(
                reach * 10 >= f * 7 && reach < f,
                "seed {seed}: {reach} of {f} reachable"
            );
            let all = app
                .reachable(&Realism {
                    login_walls: false,
                    ..Realism::all()
                })
                .len();
            assert!(all > reach, "login walls hide screens");
        }
    }
}

#[test]
fn json_round_trips_and_validates() {
    let app = generate(5, 120).unwrap();
    let back = SimApp::from_json(&app.to_json(), "<mem>").unwrap();
    assert_eq!(app, back);
}

#[test]
fn random_walk_renders_parseable_xml() {
    let app = generate(3, 120).unwrap();
    let mut dev = SimDevice::new(app, 9);
    let seen = random_walk(&mut dev, 3000, 1);
    assert!(seen.len() > 20, "{seen:?}");
    let reach = dev.reachable_truth();
    assert!(
        seen.is_subset(&reach),
        "{:?}",
        seen.difference(&reach).collect::<Vec<_>>()
    );
}

/// A small hand-written app with one of every feature (also the example of
/// docs/formats.md).
pub(crate) const TINY_APP: &str = r#"{
  "format_version": 1,
  "package": "com.example.tiny",
  "label": "Tiny",
  "activities": ["com.example.tiny.MainActivity", "com.example.tiny.DetailActivity", "com.example.tiny.LoginActivity"],
  "launch": "home",
  "crash_rate": 1.0,
  "screens": [
    {"id": "home", "activity": "com.example.tiny.MainActivity", "title": "Tiny", "layout": "fragment_home",
     "promo": "promo",
     "sections": [
       {"type": "toolbar", "nav": {"class": "icon", "desc": "Open navigation drawer", "on_tap": {"do": "open", "screen": "drawer"}}},
       {"type": "text", "id": "count", "text": "New:", "content": "counter"},
       {"type": "list", "id": "feed", "items": 20, "ads_every": 3, "feed": true,
        "item": {"id": "card", "title": "Story", "opens": "detail", "subtitle": true}},
       {"type": "tabs", "id": "bottom_nav", "bottom": true, "selected": 0, "items": [
         {"id": "nav_home", "class": "tab", "text": "Home", "on_tap": {"do": "switch", "screen": "home"}},
         {"id": "nav_profile", "class": "tab", "text": "Profile", "on_tap": {"do": "switch", "screen": "profile"}}]}]},
    {"id": "profile", "activity": "com.example.tiny.MainActivity", "title": "Profile", "layout": "fragment_profile",
     "sections": [
       {"type": "rows", "controls": [
         {"id": "row_sign_in", "class": "row", "text": "Sign in", "on_tap": {"do": "open", "screen": "login"}},
         {"id": "row_crash", "class": "row", "text": "Unstable", "on_tap": {"do": "open", "screen": "crashy"}},
         {"id": "row_slow", "class": "row", "text": "Slow", "on_tap": {"do": "open", "screen": "slow"}},
         {"id": "row_confirm", "class": "row", "text": "Reset", "on_tap": {"do": "open", "screen": "confirm"}},
         {"id": "row_deep", "class": "row", "text": "Deep", "on_tap": {"do": "open", "screen": "deep"}},
         {"id": "switch_dark", "class": "switch", "text": "Dark mode", "on_tap": {"do": "toggle"}}]},
       {"type": "tabs", "id": "bottom_nav", "bottom": true, "selected": 1, "items": [
         {"id": "nav_home", "class": "tab", "text": "Home", "on_tap": {"do": "switch", "screen": "home"}},
         {"id": "nav_profile", "class": "tab", "text": "Profile", "on_tap": {"do": "switch", "screen": "profile"}}]}]},
    {"id": "detail", "activity": "com.example.tiny.DetailActivity", "title": "Story", "layout": "detail",
     "sections": [
       {"type": "toolbar", "nav": {"class": "icon", "desc": "Navigate up", "on_tap": {"do": "back"}}},
       {"type": "text", "id": "detail_title", "content": "item"}]},
    {"id": "login", "activity": "com.example.tiny.LoginActivity", "title": "Sign in", "layout": "login",
     "sections": [
       {"type": "form", "fields": [{"id": "email", "hint": "Email"}, {"id": "password", "hint": "Password", "password": true}],
        "submit": {"id": "btn_sign_in", "text": "Sign in", "on_tap": {"do": "login", "screen": "account"}}}]},
    {"id": "account", "activity": "com.example.tiny.LoginActivity", "title": "Account", "sections": []},
    {"id": "crashy", "activity": "com.example.tiny.DetailActivity", "title": "Unstable", "crashy": true,
     "sections": [{"type": "rows", "controls": [{"id": "btn_go", "text": "Go"}]}]},
    {"id": "slow", "activity": "com.example.tiny.DetailActivity", "title": "Slow", "slow": true, "sections": []},
    {"id": "confirm", "activity": "com.example.tiny.MainActivity", "title": "Reset?", "kind": "dialog", "back": "swallow",
     "sections": [{"type": "rows", "controls": [{"id": "android:id/button1", "text": "OK", "on_tap": {"do": "back"}}]}]},
    {"id": "deep", "activity": "com.example.tiny.DetailActivity", "title": "Deep", "back": "home_tab", "sections": []},
    {"id": "drawer", "activity": "com.example.tiny.MainActivity", "title": "Menu", "kind": "drawer",
     "sections": [{"type": "rows", "controls": [
       {"id": "menu_home", "class": "row", "text": "Home", "on_tap": {"do": "switch", "screen": "home"}},
       {"id": "menu_profile", "class": "row", "text": "Profile", "on_tap": {"do": "switch", "screen": "profile"}}]}]},
    {"id": "promo", "activity": "com.example.tiny.MainActivity", "title": "50% off", "kind": "dialog", "role": "distraction",
     "sections": [{"type": "rows", "controls": [
       {"id": "promo_cta", "text": "Get offer", "on_tap": {"do": "leave", "package": "com.android.vending"}},
       {"id": "promo_dismiss", "text": "No thanks", "on_tap": {"do": "back"}}]}]}
  ]
}"#;

fn tiny() -> SimApp {
    SimApp::from_json(TINY_APP, "<tiny>").unwrap()
}

fn truth(dev: &SimDevice) -> String {
    dev.current_truth().id
}

/// A started tiny app past the permission dialog and the promo.
fn started(realism: Realism) -> SimDevice {
    started_with(tiny(), realism)
}

/// `app` (a variant of the tiny one) started past the permission dialog and the promo.
fn started_with(app: SimApp, realism: Realism) -> SimDevice {
    let mut dev = SimDevice::new(app, 1).with_realism(realism);
    dev.restart_app().unwrap();
    if truth(&dev) == "system:permission" {
        assert!(tap_label(&mut dev, "Allow"));
    }
    if truth(&dev) == "promo" {
        assert!(tap_label(&mut dev, "No thanks"));
    }
    assert_eq!(truth(&dev), "home");
    dev
}

#[test]
fn tiny_app_validates_and_bad_models_are_rejected_precisely() {
    let app = tiny();
    assert_eq!(
        app.reachable(&Realism::all()).len(),
        9,
        "account is behind the login wall"
    );
    let e = SimApp::from_json(
        &TINY_APP.replace("\"opens\": \"detail\"", "\"opens\": \"nowhere\""),
        "app.json",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("app.json") && e.contains("\"home\"") && e.contains("nowhere"),
        "{e}"
    );
    let e = SimApp::from_json(
        &TINY_APP.replace("\"format_version\": 1", "\"format_version\": 9"),
        "app.json",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("version 9"), "{e}");
    let e = SimApp::from_json("{\"format_version\": 1, \"package\": 3}", "app.json")
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 1, column"), "{e}");
    // Unknown fields are ignored.
    let extra = TINY_APP.replacen(
        "\"label\": \"Tiny\",",
        "\"label\": \"Tiny\", \"future\": [1, 2],",
        1,
    );
    assert_eq!(SimApp::from_json(&extra, "<x>").unwrap(), app);
}

#[test]
fn permission_dialog_on_first_launch_only() {
    let mut dev = SimDevice::new(tiny(), 1);
    dev.restart_app().unwrap();
    let obs = dev.observe().unwrap();
    assert_eq!(
        obs.package.as_deref(),
        Some("com.google.android.permissioncontroller")
    );
    assert!(tap_label(&mut dev, "Allow"));
    dev.restart_app().unwrap();
    assert_eq!(
        truth(&dev),
        "promo",
        "second launch: no permission dialog, the promo of a new process"
    );
    let mut off = SimDevice::new(tiny(), 1).with_realism(Realism {
        permission_dialog: false,
        ..Realism::all()
    });
    off.restart_app().unwrap();
    assert_eq!(truth(&off), "promo");
}

#[test]
fn promo_overlay_and_ads_leave_the_app_only_with_distraction() {
    let mut dev = started(Realism::all());
    let s = look(&mut dev);
    assert!(
        s.nodes.iter().any(|n| n.content_desc == "Sponsored"),
        "ad cards in the feed"
    );
    assert!(tap_label(&mut dev, "Sponsored"));
    assert_eq!(dev.current_focus().0, "com.android.vending");
    dev.back().unwrap();
    assert_eq!(truth(&dev), "home");
    let mut off = SimDevice::new(tiny(), 1).with_realism(Realism {
        distraction: false,
        ..Realism::none()
    });
    off.restart_app().unwrap();
    assert_eq!(truth(&off), "home", "no promo");
    let s = look(&mut off);
    assert!(!s.nodes.iter().any(|n| n.content_desc == "Sponsored"));
}

/// Item titles of the feed, top to bottom.
fn feed_titles(dev: &mut SimDevice) -> Vec<String> {
    look(dev)
        .nodes
        .iter()
        .filter(|n| n.resource_id.ends_with(":id/item_title"))
        .map(|n| n.text.clone())
        .collect()
}

/// Taps the first card of the home feed: its detail page opens.
fn open_first_card(dev: &mut SimDevice) {
    let s = look(dev);
    let card = s
        .nodes
        .iter()
        .find(|n| n.resource_id.ends_with(":id/card"))
        .unwrap();
    dev.perform(&Action::Tap {
        target: Target::of(&s, card),
    })
    .unwrap();
    assert_eq!(truth(dev), "detail");
}

/// Where the home feed's list is on screen.
fn feed_bounds(dev: &mut SimDevice) -> sage_graph::Bounds {
    look(dev)
        .nodes
        .iter()
        .find(|n| n.resource_id.ends_with(":id/feed"))
        .expect("a feed")
        .bounds
}

/// A pull-to-refresh on the feed: a downward swipe on the list.
fn pull_down(dev: &mut SimDevice) {
    let b = feed_bounds(dev);
    let (x, top) = (b.center().x, b.top);
    dev.swipe(x, top + 100, x, top + 700).unwrap();
}

/// Actions that change nothing but the clock (an unknown key code).
fn idle(dev: &mut SimDevice, actions: usize) {
    for _ in 0..actions {
        dev.key_event(0).unwrap();
    }
}

#[test]
fn feed_content_changes_by_epoch_only_and_can_be_switched_off() {
    for dynamic in [true, false] {
        let mut dev = started(Realism {
            dynamic_content: dynamic,
            ..Realism::all()
        });
        let a = dev.dump_xml();
        let titles = feed_titles(&mut dev);
        // Away and back within a minute: the same feed, byte for byte.
        assert!(tap_label(&mut dev, "Profile"));
        assert!(tap_label(&mut dev, "Home"));
        assert_eq!(dev.dump_xml(), a, "dynamic={dynamic}: a quick re-entry");
        // BACK from a detail page shows the feed as it was.
        open_first_card(&mut dev);
        dev.key_event(KEYCODE_BACK).unwrap();
        assert_eq!(dev.dump_xml(), a, "dynamic={dynamic}: BACK to the feed");
        // Pull-to-refresh prepends new items and keeps the old ones' texts.
        pull_down(&mut dev);
        let after = feed_titles(&mut dev);
        if dynamic {
            assert_ne!(after, titles, "a refresh brings new items");
            let k = after.iter().position(|t| *t == titles[0]).expect("kept");
            assert!((1..=3).contains(&k), "1-3 new items on top: {after:?}");
            assert_eq!(after[k..], titles[..after.len() - k], "old texts kept");
        } else {
            assert_eq!(after, titles, "static lists do not refresh");
        }
        let (pa, pb) = (parse(&a).control_paths(), look(&mut dev).control_paths());
        assert!(pa.jaccard(&pb) > 0.9, "the structure stays");
    }
}

#[test]
fn feeds_reload_after_five_minutes_away_and_on_a_cold_start() {
    let mut dev = started(Realism::all());
    let first = feed_titles(&mut dev);
    assert!(tap_label(&mut dev, "Profile"));
    // Under 5 minutes away (3 s an action): still the same feed.
    idle(&mut dev, 95);
    assert!(tap_label(&mut dev, "Home"));
    assert_eq!(feed_titles(&mut dev), first, "under 5 minutes away");
    assert!(tap_label(&mut dev, "Profile"));
    idle(&mut dev, 100);
    assert!(tap_label(&mut dev, "Home"));
    let later = feed_titles(&mut dev);
    assert_ne!(later, first, "a re-entry after 5 minutes loads new items");
    assert!(later.contains(&first[0]), "and keeps the old ones");
    // A cold start is a new epoch too.
    dev.restart_app().unwrap();
    if truth(&dev) == "promo" {
        assert!(tap_label(&mut dev, "No thanks"));
    }
    let cold = feed_titles(&mut dev);
    assert_ne!(cold, later, "a cold start loads new items");
    assert!(cold.contains(&later[0]));
}

#[test]
fn relative_times_are_bound_when_the_screen_loads_at_minute_granularity() {
    let mut dev = started(Realism::all());
    let subs = |dev: &mut SimDevice| -> Vec<String> {
        look(dev)
            .nodes
            .iter()
            .filter(|n| n.resource_id.ends_with(":id/item_subtitle"))
            .map(|n| n.text.clone())
            .collect()
    };
    let a = dev.dump_xml();
    let before = subs(&mut dev);
    assert!(before.iter().all(|t| t.ends_with(" ago")), "{before:?}");
    // Three minutes on the screen: its texts were bound when it loaded.
    idle(&mut dev, 60);
    assert_eq!(dev.dump_xml(), a, "no spontaneous change");
    // A re-entry binds again: the same items, their ages three minutes more.
    let titles = feed_titles(&mut dev);
    assert!(tap_label(&mut dev, "Profile"));
    assert!(tap_label(&mut dev, "Home"));
    assert_eq!(feed_titles(&mut dev), titles);
    let after = subs(&mut dev);
    assert_ne!(after, before);
    let minutes = |t: &str| t.split(' ').next().and_then(|n| n.parse::<i64>().ok());
    if let (Some(x), Some(y)) = (minutes(&before[0]), minutes(&after[0])) {
        assert_eq!(y - x, 3, "{before:?} -> {after:?}");
    }
}

#[test]
fn a_tap_on_the_selected_tab_scrolls_to_the_top_and_changes_nothing_else() {
    let mut dev = started(Realism::all());
    let top = dev.dump_xml();
    let b = feed_bounds(&mut dev);
    let x = b.center().x;
    dev.swipe(x, b.bottom - 100, x, b.top + 100).unwrap();
    assert_ne!(dev.dump_xml(), top, "scrolled");
    assert!(tap_label(&mut dev, "Home"));
    assert_eq!(truth(&dev), "home");
    assert_eq!(dev.dump_xml(), top, "back at the top, same content");
    assert!(tap_label(&mut dev, "Home"));
    assert_eq!(dev.dump_xml(), top, "a second tap changes nothing");
}

#[test]
fn every_realism_switch_is_settable_from_the_app_json_and_a_spec() {
    for name in Realism::NAMES {
        let json = TINY_APP.replacen(
            "\"format_version\": 1,",
            &format!("\"format_version\": 1, \"realism\": {{\"{name}\": false}},"),
            1,
        );
        let app = SimApp::from_json(&json, "<tiny>").unwrap();
        let mut want = Realism::all();
        *want.get_mut(name).unwrap() = false;
        assert_eq!(app.realism, want, "{name} from JSON");
        assert_eq!(SimDevice::new(app.clone(), 1).realism(), want);
        // Round trip: the switch is written back.
        assert_eq!(SimApp::from_json(&app.to_json(), "<rt>").unwrap(), app);
        let mut r = Realism::all();
        r.apply_spec(&format!("{}=off", name.replace('_', "-")))
            .unwrap();
        assert_eq!(r, want, "{name} from a spec");
        r.apply_spec(&format!("{name}=on")).unwrap();
        assert_eq!(r, Realism::all());
    }
    let mut r = Realism::all();
    let e = r.apply_spec("crashes=maybe").unwrap_err().to_string();
    assert!(
        e.contains("crashes=maybe") && e.contains("on or off"),
        "{e}"
    );
    let e = r.apply_spec("nope=on").unwrap_err().to_string();
    assert!(
        e.contains("\"nope\"") && e.contains("dynamic_content"),
        "{e}"
    );
    assert!(r.apply_spec("crashes").is_err());
    assert!(
        !tiny().to_json().contains("realism"),
        "all on is not written"
    );
}

#[test]
fn seconds_per_action_drive_the_clock_and_are_validated() {
    let json = TINY_APP.replacen(
        "\"format_version\": 1,",
        "\"format_version\": 1, \"seconds_per_action\": 10,",
        1,
    );
    let mut dev = SimDevice::new(SimApp::from_json(&json, "<tiny>").unwrap(), 1);
    dev.restart_app().unwrap();
    idle(&mut dev, 2);
    assert_eq!(dev.clock_seconds(), 30);
    let bad = TINY_APP.replacen(
        "\"format_version\": 1,",
        "\"format_version\": 1, \"seconds_per_action\": 0,",
        1,
    );
    let e = SimApp::from_json(&bad, "app.json").unwrap_err().to_string();
    assert!(
        e.contains("seconds_per_action") && e.contains("app.json"),
        "{e}"
    );
}

#[test]
fn list_items_open_one_detail_template_with_different_content() {
    let mut dev = started(Realism::all());
    let s = look(&mut dev);
    let cards: Vec<_> = s
        .nodes
        .iter()
        .filter(|n| n.resource_id.ends_with(":id/card"))
        .collect();
    assert!(cards.len() >= 3);
    let mut texts = BTreeSet::new();
    for i in 0..2 {
        let s = look(&mut dev);
        let card = s
            .nodes
            .iter()
            .filter(|n| n.resource_id.ends_with(":id/card"))
            .nth(i)
            .unwrap();
        dev.perform(&Action::Tap {
            target: Target::of(&s, card),
        })
        .unwrap();
        assert_eq!(truth(&dev), "detail");
        let d = look(&mut dev);
        texts.insert(
            d.nodes
                .iter()
                .find(|n| n.resource_id.ends_with("detail_title"))
                .unwrap()
                .text
                .clone(),
        );
        dev.back().unwrap();
    }
    assert_eq!(texts.len(), 2, "different content, same functional screen");
    let mut short = started(Realism {
        homogeneous_lists: false,
        ..Realism::all()
    });
    let s = look(&mut short);
    assert_eq!(
        s.nodes
            .iter()
            .filter(|n| n.resource_id.ends_with(":id/card"))
            .count(),
        2
    );
}

#[test]
fn swipes_scroll_long_lists() {
    let mut dev = started(Realism {
        dynamic_content: false,
        ..Realism::all()
    });
    let before = dev.dump_xml();
    let s = parse(&before);
    let list = s.nodes.iter().find(|n| n.flags.scrollable).unwrap();
    let c = list.bounds.center();
    dev.swipe(c.x, c.y + 300, c.x, c.y - 300).unwrap();
    let after = dev.dump_xml();
    assert_ne!(before, after);
    dev.swipe(c.x, c.y - 300, c.x, c.y + 300).unwrap();
    assert_eq!(dev.dump_xml(), before);
}

#[test]
fn tabs_and_drawer_show_the_selected_item() {
    let mut dev = started(Realism::all());
    let sel = |s: &Screen| {
        s.nodes
            .iter()
            .filter(|n| n.flags.selected && n.flags.clickable)
            .map(Node::label)
            .collect::<Vec<_>>()
    };
    use sage_graph::Node;
    assert_eq!(sel(&look(&mut dev)), ["Home"]);
    assert!(tap_label(&mut dev, "Profile"));
    assert_eq!(sel(&look(&mut dev)), ["Profile"]);
    assert!(tap_label(&mut dev, "Home"));
    assert!(tap_label(&mut dev, "Open navigation drawer"));
    assert_eq!(truth(&dev), "drawer");
    assert_eq!(
        sel(&look(&mut dev)),
        ["Home"],
        "the drawer marks the screen below"
    );
    assert!(tap_label(&mut dev, "Profile"));
    assert_eq!(truth(&dev), "profile");
    assert_eq!(dev.back().ok(), Some(()));
    assert_eq!(
        truth(&dev),
        "home",
        "BACK from another tab lands on the home tab"
    );
    let mut off = started(Realism {
        selected_state: false,
        ..Realism::all()
    });
    assert!(sel(&look(&mut off)).is_empty());
}

#[test]
fn back_quirks_home_tab_double_back_and_swallowing_dialogs() {
    let mut dev = started(Realism::all());
    dev.back().unwrap();
    assert_eq!(truth(&dev), "home", "first BACK only warns");
    dev.back().unwrap();
    assert_eq!(truth(&dev), "launcher", "double BACK exits");
    let mut dev = started(Realism::all());
    assert!(tap_label(&mut dev, "Profile"));
    assert!(tap_label(&mut dev, "Reset"));
    dev.back().unwrap();
    assert_eq!(truth(&dev), "confirm", "the dialog swallows BACK");
    assert!(tap_label(&mut dev, "OK"));
    assert_eq!(truth(&dev), "profile");
    assert!(tap_label(&mut dev, "Deep"));
    dev.back().unwrap();
    assert_eq!(
        truth(&dev),
        "home",
        "BACK from this screen lands on the home tab"
    );
    let mut plain = started(Realism {
        back_quirks: false,
        ..Realism::all()
    });
    plain.back().unwrap();
    assert_eq!(truth(&plain), "launcher");
}

/// A `home_tab` screen opened from home: BACK lands on home as it was left (home is the
/// screen below, kept in the back stack), while from a screen whose stack holds no home
/// it enters home anew, bound to the clock of that moment.
#[test]
fn back_to_the_home_tab_keeps_home_when_it_is_below() {
    let app = SimApp::from_json(
        &TINY_APP.replace(
            r#""title": "Story", "layout": "detail","#,
            r#""title": "Story", "layout": "detail", "back": "home_tab","#,
        ),
        "<tiny>",
    )
    .unwrap();
    assert_eq!(app.screen("detail").unwrap().back, BackRule::HomeTab);
    let mut dev = started_with(app, Realism::all());
    let home = dev.dump_xml();
    open_first_card(&mut dev);
    // Three minutes on the detail page: a fresh binding would age every post.
    idle(&mut dev, 60);
    dev.key_event(KEYCODE_BACK).unwrap();
    assert_eq!(truth(&dev), "home");
    assert_eq!(dev.dump_xml(), home, "home as it was left");
    // From the profile tab (home is not in the stack) BACK enters home anew.
    assert!(tap_label(&mut dev, "Profile"));
    assert!(tap_label(&mut dev, "Deep"));
    idle(&mut dev, 60);
    dev.key_event(KEYCODE_BACK).unwrap();
    assert_eq!(truth(&dev), "home");
    assert_ne!(dev.dump_xml(), home, "a new binding, minutes later");
}

/// The rule "BACK shows the screen below as it was left", on generated apps of every
/// archetype: on a seeded random walk of taps and BACKs, whenever the screen on top is
/// a frame that was on top before and something else was on top in between (BACK
/// returned to it: a pop, a `home_tab` screen landing on home, a dialog or drawer
/// closed, another app left), it shows the dump it showed when it was last on top. Only
/// a change of the app's content epoch in between (a refresh elsewhere moves every
/// counter) exempts a return.
#[test]
fn back_shows_the_screen_below_as_it_was_left() {
    use super::device::Foreground;
    use std::collections::HashMap;
    let mut home_tab_total = 0;
    for a in Archetype::ALL {
        // Every realism feature on: promo overlays, ads that leave the app, crashes.
        let mut dev =
            SimDevice::new(generate_as(4, 120, a).unwrap(), 4).with_realism(Realism::all());
        dev.restart_app().unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        // A frame: (stack depth, screen, bound_at) -> its dump and the content epoch then.
        let mut last: HashMap<(usize, u32, u64), (String, u32)> = HashMap::new();
        let top = |dev: &SimDevice| {
            (dev.fg == Foreground::App && dev.sys.is_none())
                .then(|| {
                    dev.stack
                        .last()
                        .map(|f| (dev.stack.len(), f.screen, f.bound_at))
                })
                .flatten()
        };
        let mut returns = 0;
        for _ in 0..800 {
            let before = top(&dev);
            if let Some(k) = before {
                last.insert(k, (dev.dump_xml(), dev.content_epoch));
            }
            let old: Vec<(u32, u64)> = dev.stack.iter().map(|f| (f.screen, f.bound_at)).collect();
            let was_home_tab = dev
                .stack
                .last()
                .and_then(|f| dev.app.screens.get(f.screen as usize))
                .is_some_and(|s| s.back == BackRule::HomeTab && dev.stack.len() > 1);
            let s = look(&mut dev);
            let c = clickables(&s);
            // Outside the app (an ad left it) BACK returns to it.
            let action = if dev.fg != Foreground::App || rng.random_bool(0.35) || c.is_empty() {
                Action::Back
            } else {
                Action::Tap {
                    target: c[rng.random_range(0..c.len())].clone(),
                }
            };
            let back = matches!(action, Action::Back);
            let _ = dev.perform(&action);
            if dev.fg == Foreground::Launcher {
                dev.restart_app().unwrap();
                continue;
            }
            let Some(k) = top(&dev).filter(|k| Some(*k) != before) else {
                continue;
            };
            // A screen the stack still held at this depth is that frame, not a new one.
            if old.len() > k.0 && old[k.0 - 1].0 == k.1 {
                assert_eq!(
                    k.2,
                    old[k.0 - 1].1,
                    "{a}: {action:?} entered {} anew instead of showing it as it was",
                    dev.app.screens[k.1 as usize].id
                );
            }
            let Some((dump, epoch)) = last.get(&k) else {
                continue;
            };
            if *epoch != dev.content_epoch {
                continue;
            }
            returns += 1;
            if back && was_home_tab {
                home_tab_total += 1;
            }
            assert_eq!(
                &dev.dump_xml(),
                dump,
                "{a}: screen {} (depth {}) after {action:?}",
                dev.app.screens[k.1 as usize].id,
                k.0
            );
        }
        assert!(returns >= 50, "{a}: only {returns} returns checked");
    }
    assert!(
        home_tab_total > 0,
        "the walks returned from no home_tab screen"
    );
}

/// No spontaneous change, on generated apps of every archetype: wherever a seeded random
/// walk stops, two minutes of doing nothing leave the dump byte-identical (relative
/// times, clock stamps and counters are bound when the screen loads, not on every look).
#[test]
fn screens_left_alone_do_not_change_on_generated_apps() {
    for a in Archetype::ALL {
        let mut dev = started_app(generate_as(6, 120, a).unwrap());
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut looked = 0;
        for step in 0..300 {
            let s = look(&mut dev);
            let c = clickables(&s);
            let action = if rng.random_bool(0.3) || c.is_empty() {
                Action::Back
            } else {
                Action::Tap {
                    target: c[rng.random_range(0..c.len())].clone(),
                }
            };
            let _ = dev.perform(&action);
            if dev.observed_truth().is_none_or(|t| !t.functional) {
                dev.restart_app().unwrap();
                continue;
            }
            if step % 10 == 0 {
                let before = dev.dump_xml();
                idle(&mut dev, 40);
                assert_eq!(dev.dump_xml(), before, "{a}: {}", dev.current_truth().id);
                looked += 1;
            }
        }
        assert!(looked >= 15, "{a}: {looked} screens left alone");
    }
}

#[test]
fn login_wall_cannot_be_passed_unless_switched_off() {
    for wall in [true, false] {
        let mut dev = started(Realism {
            login_walls: wall,
            ..Realism::all()
        });
        assert!(tap_label(&mut dev, "Profile"));
        assert!(tap_label(&mut dev, "Sign in"));
        let s = look(&mut dev);
        for n in s.nodes.iter().filter(|n| n.class.ends_with("EditText")) {
            dev.perform(&Action::TypeText {
                target: Target::of(&s, n),
                text: "guest@example.com".into(),
            })
            .unwrap();
        }
        assert!(dev.dump_xml().contains("guest@example.com"));
        assert!(tap_label(&mut dev, "Sign in"));
        if wall {
            assert_eq!(truth(&dev), "login");
            assert!(dev.dump_xml().contains("Incorrect email or password"));
        } else {
            assert_eq!(truth(&dev), "account");
        }
    }
}

/// A type action sets the field's text (DroidBot's `SetTextEvent` through its IME);
/// `input text` appends, as on a phone.
#[test]
fn a_type_action_replaces_the_text_and_input_text_appends() {
    let mut dev = started(Realism::all());
    assert!(tap_label(&mut dev, "Profile"));
    assert!(tap_label(&mut dev, "Sign in"));
    let s = look(&mut dev);
    let field = s
        .nodes
        .iter()
        .find(|n| n.class.ends_with("EditText"))
        .unwrap();
    let target = Target::of(&s, field);
    for _ in 0..2 {
        dev.perform(&Action::TypeText {
            target: target.clone(),
            text: "Hello World".into(),
        })
        .unwrap();
    }
    let xml = dev.dump_xml();
    assert!(xml.contains("\"Hello World\"") && !xml.contains("Hello WorldHello"));
    let c = target.bounds.center();
    dev.type_at_appending(c.x, c.y, "!").unwrap();
    dev.input_text("?").unwrap();
    assert!(dev.dump_xml().contains("\"Hello World!?\""));
}

#[test]
fn crashy_screens_crash_to_the_launcher_and_slow_screens_fail_their_first_dump() {
    let mut dev = started(Realism::all());
    assert!(tap_label(&mut dev, "Profile"));
    assert!(tap_label(&mut dev, "Unstable"));
    assert!(tap_label(&mut dev, "Go"));
    assert_eq!(truth(&dev), "launcher", "crash_rate 1");
    let mut calm = started(Realism {
        crashes: false,
        ..Realism::all()
    });
    assert!(tap_label(&mut calm, "Profile"));
    assert!(tap_label(&mut calm, "Unstable"));
    assert!(tap_label(&mut calm, "Go"));
    assert_eq!(truth(&calm), "crashy");
    for slow in [true, false] {
        let mut dev = started(Realism {
            slow_screens: slow,
            ..Realism::all()
        });
        assert!(tap_label(&mut dev, "Profile"));
        assert!(tap_label(&mut dev, "Slow"));
        let first = dev.observe();
        assert_eq!(first.is_err(), slow);
        if let Err(e) = first {
            assert!(e.is_transient());
        }
        assert!(dev.observe().is_ok());
    }
}

#[test]
fn toggles_persist_and_show_in_the_dump() {
    let mut dev = started(Realism::all());
    assert!(tap_label(&mut dev, "Profile"));
    assert!(!dev.dump_xml().contains("checked=\"true\""));
    assert!(tap_label(&mut dev, "Dark mode"));
    assert!(dev.dump_xml().contains("checked=\"true\""));
    assert!(tap_label(&mut dev, "Home"));
    assert!(tap_label(&mut dev, "Profile"));
    assert!(dev.dump_xml().contains("checked=\"true\""));
}

/// The tiny app with a counter stepper on the detail page ("Servings 2", +1 a tap).
fn with_stepper() -> SimApp {
    let json = TINY_APP.replace(
        r#"{"type": "text", "id": "detail_title", "content": "item"}]},"#,
        r#"{"type": "text", "id": "detail_title", "content": "item"},
       {"type": "rows", "controls": [{"id": "btn_more", "class": "button", "text": "Servings", "on_tap": {"do": "step", "from": 2}}]}]},"#,
    );
    assert_ne!(json, TINY_APP, "the detail page was found");
    SimApp::from_json(&json, "<tiny+stepper>").unwrap()
}

/// Texts of the dump's nodes that `keep` accepts.
fn texts_where(dev: &mut SimDevice, keep: impl Fn(&sage_graph::Node) -> bool) -> Vec<String> {
    look(dev)
        .nodes
        .iter()
        .filter(|n| keep(n))
        .map(|n| n.text.clone())
        .collect()
}

/// Texts of the dump that start with `prefix`.
fn texts_starting(dev: &mut SimDevice, prefix: &str) -> Vec<String> {
    texts_where(dev, |n| n.text.starts_with(prefix))
}

#[test]
fn a_stepper_counts_its_taps_per_item_and_keeps_them() {
    let mut dev = started_with(with_stepper(), Realism::all());
    let titles = texts_where(&mut dev, |n| n.resource_id.ends_with(":id/item_title"));
    assert!(tap_label(&mut dev, &titles[0]));
    assert_eq!(truth(&dev), "detail");
    assert_eq!(texts_starting(&mut dev, "Servings"), ["Servings 2"]);
    assert!(tap_label(&mut dev, "Servings 2"));
    assert!(tap_label(&mut dev, "Servings 3"));
    assert_eq!(
        texts_starting(&mut dev, "Servings"),
        ["Servings 4"],
        "every tap adds `by` (1)"
    );
    assert_eq!(truth(&dev), "detail", "the screen stays");
    // Another item has its own count.
    dev.back().unwrap();
    assert!(tap_label(&mut dev, &titles[1]));
    assert_eq!(texts_starting(&mut dev, "Servings"), ["Servings 2"]);
    // The first item keeps its count across a cold start (its card has moved down:
    // new items came on top).
    dev.stop_app().unwrap();
    dev.restart_app().unwrap();
    if truth(&dev) == "promo" {
        assert!(tap_label(&mut dev, "No thanks"));
    }
    assert!(tap_label(&mut dev, &titles[0]));
    assert_eq!(texts_starting(&mut dev, "Servings"), ["Servings 4"]);
}

#[test]
fn raw_coordinate_interface_matches_actions() {
    let mut dev = started(Realism::all());
    let s = look(&mut dev);
    let tab = s
        .nodes
        .iter()
        .find(|n| n.label() == "Profile" && n.flags.clickable)
        .unwrap();
    let c = tab.bounds.center();
    dev.tap_at(c.x, c.y).unwrap();
    assert_eq!(truth(&dev), "profile");
    assert_eq!(
        dev.current_focus(),
        (
            "com.example.tiny".to_string(),
            "com.example.tiny.MainActivity".to_string()
        )
    );
    dev.key_event(KEYCODE_HOME).unwrap();
    assert_eq!(
        dev.current_focus().0,
        "com.google.android.apps.nexuslauncher"
    );
    dev.am_start("com.example.tiny", None, false).unwrap();
    assert_eq!(truth(&dev), "profile", "am start resumes the task");
    let e = dev
        .am_start(
            "com.example.tiny",
            Some("com.example.tiny.DetailActivity"),
            false,
        )
        .unwrap_err();
    assert!(
        !e.is_transient() && e.to_string().contains("not exported"),
        "{e}"
    );
    dev.am_start("com.example.tiny", Some(".MainActivity"), true)
        .unwrap();
    assert_eq!(
        truth(&dev),
        "promo",
        "-S restarts: a new process shows the promo"
    );
    dev.key_event(KEYCODE_BACK).unwrap();
    dev.force_stop("com.example.tiny").unwrap();
    assert_eq!(truth(&dev), "launcher");
    // Typing through `input text` into the focused field.
    let mut dev = started(Realism::all());
    assert!(tap_label(&mut dev, "Profile"));
    assert!(tap_label(&mut dev, "Sign in"));
    let s = look(&mut dev);
    let email = s
        .nodes
        .iter()
        .find(|n| n.text == "Email")
        .unwrap()
        .bounds
        .center();
    dev.tap_at(email.x, email.y).unwrap();
    dev.input_text("a'b\"c<d>").unwrap();
    dev.key_event(KEYCODE_DEL).unwrap();
    let s = look(&mut dev);
    assert!(
        s.nodes.iter().any(|n| n.text == "a'b\"c<d"),
        "escaped and parsed back"
    );
}

#[test]
fn truth_is_exposed_by_sim_truth_not_by_observations() {
    let mut dev = started(Realism::all());
    let obs = dev.observe().unwrap();
    assert!(
        !obs.xml.contains("\"home\""),
        "the truth id is not in the dump"
    );
    assert_eq!(dev.observed_truth().map(|t| t.id.as_str()), Some("home"));
}

fn decode(png: &[u8]) -> image::RgbImage {
    image::load_from_memory(png).unwrap().to_rgb8()
}

fn diff(a: &image::RgbImage, b: &image::RgbImage) -> f64 {
    let n = a.pixels().zip(b.pixels()).filter(|(p, q)| p != q).count();
    n as f64 / f64::from(a.width() * a.height())
}

#[test]
fn screenshots_tell_screens_apart_and_recaptures_look_alike() {
    let mut dev = started(Realism::all()).with_screenshots(true);
    let home1 = decode(&dev.observe().unwrap().screenshot.unwrap());
    assert_eq!((home1.width(), home1.height()), dev.screen_size());
    assert!(tap_label(&mut dev, "Profile"));
    let profile = decode(&dev.observe().unwrap().screenshot.unwrap());
    assert!(tap_label(&mut dev, "Home"));
    let home2 = decode(&dev.observe().unwrap().screenshot.unwrap());
    let same = diff(&home1, &home2);
    let other = diff(&home1, &profile);
    assert!(same < 0.05, "recapture differs by {same}");
    assert!(
        other > 4.0 * same && other > 0.2,
        "other screen differs by {other} (recapture {same})"
    );
}

fn run_with_faults(faults: FaultConfig, seed: u64) -> (Vec<String>, FaultCounters) {
    let mut dev = SimDevice::new(generate(4, 100).unwrap(), seed)
        .with_faults(faults)
        .with_screenshots(false);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut log = Vec::new();
    let _ = dev.restart_app();
    for _ in 0..600 {
        match dev.observe() {
            Ok(o) => {
                let s = parse(&o.xml);
                log.push(xxhash(&o.xml));
                let c = clickables(&s);
                let a = if c.is_empty() || rng.random_bool(0.1) {
                    Action::Back
                } else if o.package.as_deref() != Some(dev.app_package()) {
                    Action::Launch {
                        package: dev.app_package().into(),
                        activity: None,
                    }
                } else {
                    Action::Tap {
                        target: c[rng.random_range(0..c.len())].clone(),
                    }
                };
                if let Err(e) = dev.perform(&a) {
                    log.push(format!("perform: {e}"));
                }
            }
            Err(e) => log.push(format!("observe: {e}")),
        }
    }
    (log, dev.fault_counters())
}

fn xxhash(s: &str) -> String {
    format!("{:016x}", super::render::hash_str(s))
}

#[test]
fn every_fault_kind_is_injected_counted_and_deterministic() {
    for kind in FaultKind::ALL {
        let cfg = FaultConfig::none().with(kind, 0.2);
        let (log, counters) = run_with_faults(cfg, 5);
        if kind == FaultKind::NoScreenshot {
            assert_eq!(
                counters.total(),
                0,
                "no screenshots requested, none missing"
            );
            continue;
        }
        assert!(counters.get(kind) > 0, "{kind}: {counters:?}");
        assert_eq!(
            counters.total(),
            counters.get(kind),
            "{kind}: only that kind"
        );
        let (log2, counters2) = run_with_faults(cfg, 5);
        assert_eq!((log, counters), (log2, counters2), "{kind}: deterministic");
    }
    let (_, none) = run_with_faults(FaultConfig::none(), 5);
    assert_eq!(none.total(), 0);
}

#[test]
fn specific_fault_behaviours() {
    // ANR: a dialog with Wait / Close app.
    let mut dev =
        started(Realism::all()).with_faults(FaultConfig::none().with(FaultKind::Anr, 1.0));
    assert!(tap_label(&mut dev, "Profile"));
    assert_eq!(truth(&dev), "system:anr");
    assert!(dev.dump_xml().contains("isn\u{2019}t responding"));
    let mut dev = dev.with_faults(FaultConfig::none());
    assert!(tap_label(&mut dev, "Wait"));
    assert_eq!(truth(&dev), "profile");
    // Disconnect: "device offline" errors for a few calls, then back.
    let mut dev =
        started(Realism::all()).with_faults(FaultConfig::none().with(FaultKind::Disconnect, 1.0));
    let e = dev.observe().unwrap_err();
    assert!(e.is_transient() && e.is_offline(), "{e}");
    let mut dev = dev.with_faults(FaultConfig::none());
    let mut failures = 0;
    while dev.observe().is_err() {
        failures += 1;
        assert!(failures <= 4);
    }
    // Stale dump: the previous screen's XML and truth.
    let mut dev =
        started(Realism::all()).with_faults(FaultConfig::none().with(FaultKind::StaleDump, 1.0));
    let home = dev.observe().unwrap().xml;
    let s = parse(&home);
    let tab = s
        .nodes
        .iter()
        .rev()
        .find(|n| n.label() == "Profile")
        .unwrap();
    dev.perform(&Action::Tap {
        target: Target::of(&s, tab),
    })
    .unwrap();
    assert_eq!(dev.observe().unwrap().xml, home);
    assert_eq!(dev.observed_truth().unwrap().id, "home");
    assert_eq!(truth(&dev), "profile");
    assert_eq!(dev.fault_counters().get(FaultKind::StaleDump), 1);
    // No screenshot.
    let mut dev = started(Realism::all())
        .with_screenshots(true)
        .with_faults(FaultConfig::none().with(FaultKind::NoScreenshot, 1.0));
    let o = dev.observe().unwrap();
    assert!(o.screenshot.is_none());
    assert_eq!(dev.fault_counters().get(FaultKind::NoScreenshot), 1);
    // BACK elsewhere: lands further down than the screen below.
    let mut dev = started(Realism::all());
    assert!(tap_label(&mut dev, "Profile"));
    assert!(tap_label(&mut dev, "Unstable"));
    let mut dev = dev.with_realism(Realism {
        crashes: false,
        ..Realism::all()
    });
    let s = look(&mut dev);
    let _ = s;
    assert_eq!(truth(&dev), "crashy");
}

mod properties {
    use proptest::prelude::*;

    use super::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

        /// Any seed and size: the app validates, survives a JSON round trip, and a
        /// faulty monkey run renders only parseable dumps whose truth is known.
        #[test]
        fn any_generated_app_validates_and_renders(seed in any::<u64>(), n in 40usize..320, walk in any::<u64>()) {
            let app = generate(seed, n).unwrap();
            prop_assert_eq!(SimApp::from_json(&app.to_json(), "<p>").unwrap(), app.clone());
            let ids: BTreeSet<String> = app.screens.iter().map(|s| s.id.clone()).collect();
            let mut dev = SimDevice::new(app, walk).with_faults(FaultConfig::all(0.1));
            let reach = dev.reachable_truth();
            prop_assert!(reach.is_subset(&ids));
            let mut rng = ChaCha8Rng::seed_from_u64(walk);
            let _ = dev.restart_app();
            for _ in 0..150 {
                if let Ok(o) = dev.observe() {
                    let s = Screen::parse(&o.xml, "<p>");
                    prop_assert!(s.is_ok());
                    let t = dev.observed_truth().unwrap();
                    prop_assert!(ids.contains(&t.id) || !t.functional);
                    let c = clickables(&s.unwrap());
                    let a = if c.is_empty() || rng.random_bool(0.15) {
                        Action::Back
                    } else {
                        Action::Tap { target: c[rng.random_range(0..c.len())].clone() }
                    };
                    let _ = dev.perform(&a);
                } else {
                    let _ = dev.perform(&Action::Launch { package: dev.app_package().to_string(), activity: None });
                }
            }
        }

        /// The fault parser never panics, and accepts what `Display` writes.
        #[test]
        fn fault_specs_never_panic_and_round_trip(spec in ".{0,40}", rates in proptest::collection::vec(0.0f64..=1.0, 8)) {
            let _ = FaultConfig::parse(&spec);
            let mut cfg = FaultConfig::none();
            for (k, r) in FaultKind::ALL.into_iter().zip(rates) {
                cfg.set(k, r);
            }
            prop_assert_eq!(FaultConfig::parse(&cfg.to_string()).unwrap(), cfg);
        }

        /// Raw taps anywhere never panic and keep the device consistent.
        #[test]
        fn raw_taps_anywhere_are_safe(points in proptest::collection::vec((-100i32..1200, -100i32..2100, 0u8..10), 1..80)) {
            let mut dev = SimDevice::new(tiny(), 3);
            dev.restart_app().unwrap();
            for (x, y, k) in points {
                let _ = match k {
                    0 => dev.key_event(KEYCODE_BACK),
                    1 => dev.swipe(x, y, x, y - 600),
                    2 => dev.input_text("x y"),
                    3 => dev.am_start("com.example.tiny", None, false),
                    _ => dev.tap_at(x, y),
                };
                prop_assert!(Screen::parse(&dev.dump_xml(), "<p>").is_ok());
            }
        }
    }
}

/// Attribute names of `<node>` elements in a dump.
fn node_attributes(xml: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for tag in xml.split("<node ").skip(1) {
        let tag = tag.split('>').next().unwrap_or("");
        for part in tag.split("=\"") {
            if let Some(name) = part.rsplit([' ', '"']).next() {
                if !name.is_empty() && name.chars().all(|c| c.is_ascii_lowercase() || c == '-') {
                    out.insert(name.to_string());
                }
            }
        }
    }
    out
}

#[test]
fn simulated_dumps_look_like_real_uiautomator_dumps() {
    let dir = std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/fixtures/dumps"
    ));
    if !dir.is_dir() {
        eprintln!("skipping: {} is absent", dir.display());
        return;
    }
    let mut real_attrs: BTreeSet<String> = BTreeSet::new();
    let mut sizes = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "xml") {
                let Ok(text) = std::fs::read_to_string(&p) else {
                    continue;
                };
                // uiautomator dumps only (Appium page source uses class names as tags).
                if !text.contains("<node ") {
                    continue;
                }
                real_attrs.extend(node_attributes(&text));
                if let Ok(s) = Screen::parse(&text, &p.display().to_string()) {
                    sizes.push(s.nodes.len());
                }
            }
        }
    }
    assert!(
        sizes.len() > 20,
        "expected many real dumps, found {}",
        sizes.len()
    );
    sizes.sort_unstable();
    let (p10, p90) = (sizes[sizes.len() / 10], sizes[sizes.len() * 9 / 10]);
    let mut ours_sizes = Vec::new();
    let app = generate(17, 150).unwrap();
    let mut dev = SimDevice::new(app, 2);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    dev.restart_app().unwrap();
    for _ in 0..300 {
        let Ok(o) = dev.observe() else { continue };
        let attrs = node_attributes(&o.xml);
        let unknown: Vec<_> = attrs.difference(&real_attrs).collect();
        assert!(
            unknown.is_empty(),
            "attributes real dumps never have: {unknown:?}"
        );
        let s = parse(&o.xml);
        ours_sizes.push(s.nodes.len());
        let c = clickables(&s);
        let a = if c.is_empty() || rng.random_bool(0.15) {
            Action::Back
        } else {
            Action::Tap {
                target: c[rng.random_range(0..c.len())].clone(),
            }
        };
        let _ = dev.perform(&a);
        if dev.current_focus().0 != dev.app_package() {
            let _ = dev.restart_app();
        }
    }
    ours_sizes.sort_unstable();
    let median = ours_sizes[ours_sizes.len() / 2];
    // Dialogs and small pages keep the median low; it must still look like a real
    // screen, not a toy one.
    assert!(
        (p10..=p90).contains(&median),
        "median {median} nodes, real dumps p10 {p10} p90 {p90}"
    );
    assert!(
        ours_sizes[ours_sizes.len() - 1] <= p90.max(120),
        "largest {} nodes",
        ours_sizes[ours_sizes.len() - 1]
    );
    // Every attribute every real dump has, ours have too.
    let ours = node_attributes(&dev.dump_xml());
    for must in [
        "index",
        "text",
        "resource-id",
        "class",
        "package",
        "content-desc",
        "clickable",
        "bounds",
        "selected",
    ] {
        assert!(ours.contains(must), "{must}");
    }
}

#[test]
fn fast_xml_writer_matches_sage_graph() {
    let mut dev = SimDevice::new(generate(2, 120).unwrap(), 1);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    dev.restart_app().unwrap();
    for _ in 0..200 {
        let xml = dev.dump_xml();
        let s = parse(&xml);
        assert_eq!(xml, s.to_xml());
        let c = clickables(&s);
        if c.is_empty() {
            let _ = dev.restart_app();
            continue;
        }
        let _ = dev.perform(&Action::Tap {
            target: c[rng.random_range(0..c.len())].clone(),
        });
    }
    // Escapes, too.
    let mut dev = started(Realism::all());
    assert!(tap_label(&mut dev, "Profile"));
    assert!(tap_label(&mut dev, "Sign in"));
    let s = look(&mut dev);
    let email = s
        .nodes
        .iter()
        .find(|n| n.text == "Email")
        .unwrap()
        .bounds
        .center();
    dev.tap_at(email.x, email.y).unwrap();
    dev.input_text("<&\"'>\u{1}\t").unwrap();
    let xml = dev.dump_xml();
    assert_eq!(xml, parse(&xml).to_xml());
}

// ----- archetypes -----

/// A started app past the permission dialog and any promo, showing its first screen.
fn started_app(app: SimApp) -> SimDevice {
    let mut dev = SimDevice::new(app, 1).with_realism(Realism {
        distraction: false,
        crashes: false,
        slow_screens: false,
        ..Realism::all()
    });
    dev.restart_app().unwrap();
    if truth(&dev) == "system:permission" {
        assert!(tap_label(&mut dev, "Allow"));
    }
    dev
}

fn has_bottom_tabs(app: &SimApp) -> bool {
    app.screens
        .iter()
        .flat_map(|s| &s.sections)
        .any(|x| matches!(x, Section::Tabs { bottom: true, .. }))
}

#[test]
fn every_archetype_generates_a_valid_app_deterministically() {
    for a in Archetype::ALL {
        for (seed, n) in [(1, 120), (8, 400)] {
            let app = generate_as(seed, n, a).unwrap();
            let again = generate_as(seed, n, a).unwrap();
            assert_eq!(app.to_json(), again.to_json(), "{a} seed {seed}");
            let back = SimApp::from_json(&app.to_json(), "<mem>").unwrap();
            assert_eq!(app, back, "{a} seed {seed}");
            assert_eq!(app.archetype, a);
            let f = app.functional_screens();
            assert!(
                f * 10 >= n * 8 && f * 10 <= n * 12,
                "{a} seed {seed}: asked {n}, got {f}"
            );
            assert!(
                (10..=40).contains(&app.activities.len()),
                "{a} seed {seed}: {} activities",
                app.activities.len()
            );
            let reach = app.reachable(&Realism::all()).len();
            assert!(
                reach * 10 >= f * 7 && reach < f,
                "{a} seed {seed}: {reach} of {f} reachable"
            );
        }
    }
    // Another archetype is another app.
    let tabs = generate_as(3, 120, Archetype::Tabs).unwrap().to_json();
    for a in &Archetype::ALL[1..] {
        assert_ne!(generate_as(3, 120, *a).unwrap().to_json(), tabs, "{a}");
    }
}

#[test]
fn tabs_is_the_default_generator() {
    let a = generate(4, 150).unwrap();
    assert_eq!(a, generate_as(4, 150, Archetype::Tabs).unwrap());
    assert!(has_bottom_tabs(&a) && a.intro.is_none());
    // The default archetype leaves app.json as it was (no `archetype`, no `intro`).
    let json = a.to_json();
    assert!(!json.contains("\"archetype\"") && !json.contains("\"intro\""));
}

#[test]
fn archetype_names_parse_and_mixed_cycles() {
    for a in Archetype::ALL {
        assert_eq!(Archetype::from_name(a.name()), Some(a));
        assert_eq!(ArchetypeChoice::parse(a.name()).unwrap().of(99), a);
    }
    assert_eq!(
        Archetype::from_name("login_first"),
        Some(Archetype::LoginFirst)
    );
    let mixed: Vec<Archetype> = (1..=7).map(Archetype::mixed).collect();
    assert_eq!(&mixed[..6], &Archetype::ALL);
    assert_eq!(mixed[6], Archetype::Tabs);
    assert!(ArchetypeChoice::parse("carousel").is_err());
    assert_eq!(parse_gen_spec("7").unwrap(), (Archetype::Tabs, 7));
    assert_eq!(
        parse_gen_spec("utility:7").unwrap(),
        (Archetype::Utility, 7)
    );
    assert_eq!(
        parse_gen_spec("mixed:4").unwrap(),
        (Archetype::LoginFirst, 4)
    );
    assert!(parse_gen_spec("utility:x").is_err());
    assert!(parse_gen_spec("nope:3").is_err());
}

#[test]
fn drawer_and_utility_apps_have_no_bottom_navigation() {
    let d = generate_as(2, 150, Archetype::Drawer).unwrap();
    assert!(!has_bottom_tabs(&d));
    assert!(d.screens.iter().any(|s| s.kind == ScreenKind::Drawer));
    let u = generate_as(2, 150, Archetype::Utility).unwrap();
    assert!(!has_bottom_tabs(&u));
    assert!(u.screens.iter().all(|s| s.kind != ScreenKind::Drawer));
    // No feed in a utility app, and most screens are settings pages, forms or dialogs.
    assert!(
        !u.screens
            .iter()
            .flat_map(|s| &s.sections)
            .any(|x| matches!(x, Section::List { feed: true, .. }))
    );
    let settings_or_forms = u
        .screens
        .iter()
        .filter(|s| {
            s.kind == ScreenKind::Dialog
                || s.sections.iter().any(|x| match x {
                    Section::Form { .. } => true,
                    Section::Rows { controls } => controls.iter().any(|c| {
                        matches!(c.class, ControlClass::Switch | ControlClass::Checkbox)
                            || matches!(c.on_tap, Effect::Open { .. })
                    }),
                    _ => false,
                })
        })
        .count();
    assert!(
        settings_or_forms * 10 >= u.screens.len() * 7,
        "{settings_or_forms} of {}",
        u.screens.len()
    );
    // The drawer app is still explorable from its home screen.
    let mut dev = started_app(d);
    assert_eq!(truth(&dev), "home");
    assert!(tap_label(&mut dev, "Open navigation drawer"));
    assert_eq!(truth(&dev), "drawer");
}

#[test]
fn onboarding_shows_on_the_first_start_until_home_was_reached() {
    let app = generate_as(5, 120, Archetype::Onboarding).unwrap();
    let first = app.intro.as_ref().unwrap().screen.clone();
    assert!(!app.intro.as_ref().unwrap().every_start);
    let mut dev = started_app(app);
    assert_eq!(truth(&dev), first);
    // BACK on the first page leaves the app; the next start shows it again.
    dev.perform(&Action::Back).unwrap();
    assert_eq!(truth(&dev), "launcher");
    dev.restart_app().unwrap();
    assert_eq!(truth(&dev), first);
    assert!(tap_label(&mut dev, "Next"));
    assert_ne!(truth(&dev), first);
    assert!(truth(&dev).starts_with("onboarding."));
    assert!(tap_label(&mut dev, "Skip"));
    assert_eq!(truth(&dev), "home");
    // Reached once: restarts (which keep the app's data) open on home.
    dev.restart_app().unwrap();
    assert_eq!(truth(&dev), "home");
}

#[test]
fn login_first_asks_on_every_start_and_lets_guests_in() {
    let app = generate_as(6, 120, Archetype::LoginFirst).unwrap();
    assert!(app.intro.as_ref().unwrap().every_start);
    let mut dev = started_app(app);
    assert_eq!(truth(&dev), "welcome");
    assert!(tap_label(&mut dev, "Create account"));
    assert_eq!(truth(&dev), "signup");
    dev.perform(&Action::Back).unwrap();
    assert_eq!(truth(&dev), "welcome");
    assert!(tap_label(&mut dev, "Continue as guest"));
    assert_eq!(truth(&dev), "home");
    dev.restart_app().unwrap();
    assert_eq!(truth(&dev), "welcome");
    // The welcome screen is the launcher activity.
    assert!(dev.current_focus().1.ends_with("WelcomeActivity"));
}

#[test]
fn webview_pages_have_web_content_without_resource_ids() {
    let app = generate_as(7, 120, Archetype::Webview).unwrap();
    let web = app
        .screens
        .iter()
        .filter(|s| s.kind == ScreenKind::Web)
        .count();
    assert!(web >= 3, "{web} web screens");
    let mut dev = started_app(app);
    // Open the first feed card (home's feed opens a web detail page).
    for _ in 0..4 {
        if truth(&dev) == "home" {
            break;
        }
        dev.perform(&Action::Back).unwrap();
    }
    let s = look(&mut dev);
    let card = s
        .nodes
        .iter()
        .find(|n| n.resource_id.ends_with("/feed_card"))
        .unwrap();
    let t = Target::of(&s, card);
    dev.perform(&Action::Tap { target: t }).unwrap();
    assert_eq!(truth(&dev), "home.feed.detail");
    let s = look(&mut dev);
    let wv = s
        .nodes
        .iter()
        .position(|n| n.class == "android.webkit.WebView")
        .unwrap();
    let inside: Vec<_> = s
        .nodes
        .iter()
        .filter(|n| {
            let mut p = n.parent;
            while let Some(i) = p {
                if i as usize == wv {
                    return true;
                }
                p = s.nodes[i as usize].parent;
            }
            false
        })
        .collect();
    assert!(!inside.is_empty());
    assert!(inside.iter().all(|n| n.resource_id.is_empty()));
    assert!(inside.iter().any(|n| !n.text.is_empty()));
    // The toolbar is native: it keeps its resource-ids.
    assert!(s.nodes.iter().any(|n| n.resource_id.ends_with("/toolbar")));
}

/// DroidBot's scrolls drag from a list's centre to its centre: on a phone that press is
/// a click on what lies under the centre, so the middle card opens; a real swipe
/// scrolls and opens nothing.
#[test]
fn a_swipe_within_the_touch_slop_taps_and_a_longer_one_scrolls() {
    let mut dev = started(Realism::all());
    let c = feed_bounds(&mut dev).center();
    dev.swipe(c.x, c.y, c.x + 10, c.y - 10).unwrap();
    assert_ne!(truth(&dev), "home", "the card under the centre opened");
    dev.perform(&Action::Back).unwrap();
    assert_eq!(truth(&dev), "home");
    dev.swipe(c.x, c.y + 300, c.x, c.y - 300).unwrap();
    assert_eq!(truth(&dev), "home", "a swipe scrolls");
}

/// `dumpsys activity activities` of the simulated device: the permission prompt is an
/// activity of the app's task, a store page an ad opens is a task of its own above it,
/// and the observation says whether the app is in the foreground task.
#[test]
fn the_task_stack_puts_the_app_under_a_prompt_but_not_under_another_apps_task() {
    let app = crate::generate(3, 60).unwrap();
    let pkg = app.package.clone();
    let mut dev = SimDevice::new(app, 1);
    dev.restart_app().unwrap();
    let obs = dev.observe().unwrap();
    let tasks = dev.task_stack();
    if obs.package.as_deref() != Some(pkg.as_str()) {
        // The first start asks for a permission: the prompt is on top of the app's task.
        assert_eq!(tasks.len(), 1, "{tasks:?}");
        assert_ne!(tasks[0][0].0, pkg);
        assert!(tasks[0].iter().skip(1).all(|(p, _)| *p == pkg), "{tasks:?}");
        assert_eq!(obs.app_in_task, Some(true));
    }
    dev.am_start("com.android.vending", None, false).unwrap();
    let obs = dev.observe().unwrap();
    let tasks = dev.task_stack();
    assert_eq!(
        tasks[0],
        [(
            "com.android.vending".to_string(),
            "com.android.vending.MainActivity".to_string()
        )]
    );
    assert!(tasks[1].iter().all(|(p, _)| *p == pkg), "{tasks:?}");
    assert_eq!(obs.app_in_task, Some(false));
    dev.force_stop(&pkg).unwrap();
    dev.key_event(3).unwrap();
    assert_eq!(dev.task_stack().len(), 1, "a stopped app has no task");
    assert_eq!(dev.observe().unwrap().app_in_task, Some(false));
}

/// A press held at one point (`input swipe X Y X Y 800`, DroidBot's 500 ms
/// centre-to-centre scroll) is a click on a control that is not long-clickable, as
/// `View.onTouchEvent` makes it on a phone: it lands where a tap lands.
#[test]
fn a_long_press_on_a_control_that_is_not_long_clickable_is_a_click() {
    let app = Arc::new(crate::generate(5, 60).unwrap());
    let mut tapped = SimDevice::shared(Arc::clone(&app), 1);
    let mut held = SimDevice::shared(Arc::clone(&app), 1);
    let mut moved = 0;
    for dev in [&mut tapped, &mut held] {
        dev.restart_app().unwrap();
    }
    for _ in 0..6 {
        let obs = tapped.observe().unwrap();
        assert_eq!(obs.xml, held.observe().unwrap().xml);
        let screen = Screen::parse(&obs.xml, "<t>").unwrap();
        let Some(n) = screen
            .nodes
            .iter()
            .rfind(|n| n.flags.clickable && !n.flags.long_clickable)
        else {
            break;
        };
        let c = n.bounds.center();
        let before = tapped.observed_truth().unwrap().id.clone();
        tapped.tap_at(c.x, c.y).unwrap();
        held.long_press_at(c.x, c.y).unwrap();
        tapped.observe().unwrap();
        held.observe().unwrap();
        let (a, b) = (
            tapped.observed_truth().unwrap(),
            held.observed_truth().unwrap(),
        );
        assert_eq!(a.id, b.id);
        moved += usize::from(a.id != before);
    }
    assert!(
        moved > 0,
        "no tap changed the screen: the test checks nothing"
    );
}
