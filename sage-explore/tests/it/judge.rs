//! The visual judges on the simulator's screenshots: every pair of observations that the
//! structural check cannot tell apart, judged against the truth.

use std::sync::Arc;

use sage_explore::{
    Budgets, Device, DeviceError, Explorer, HeuristicAnnotator, Observation, Policy, RunConfig,
    SimDevice, SimTruth, generate,
};
use sage_graph::{
    Action, AlwaysSame, ControlPathSet, DedupConfig, LayoutJudge, PerceptualHashJudge, Point,
    Screen, ScreenDeduper, Screenshot, Target, VisualJudge,
};

/// One in-app observation with a screenshot.
struct Seen {
    truth: String,
    activity: String,
    package: String,
    paths: ControlPathSet,
    dialog: Option<u64>,
    title: Option<u64>,
    shot: Screenshot,
}

/// The simulator, recording every observation and its truth.
struct Recorder {
    inner: SimDevice,
    seen: Vec<Seen>,
}

impl Device for Recorder {
    fn app_package(&self) -> &str {
        self.inner.app_package()
    }
    fn screen_size(&self) -> (u32, u32) {
        self.inner.screen_size()
    }
    fn observe(&mut self) -> Result<Observation, DeviceError> {
        let o = self.inner.observe()?;
        let truth = self.inner.observed_truth().map(|t| t.id.clone());
        if let (Some(truth), Some(png), Ok(screen)) = (
            truth,
            o.screenshot.as_deref(),
            Screen::parse(&o.xml, "<simulator>"),
        ) {
            self.seen.push(Seen {
                truth,
                activity: o.activity.clone().unwrap_or_default(),
                package: screen.package().to_string(),
                paths: screen.control_paths(),
                dialog: screen.dialog_text_key(),
                title: screen.title_key(),
                shot: Screenshot::Bytes(png.into()),
            });
        }
        Ok(o)
    }
    fn perform(&mut self, action: &Action) -> Result<(), DeviceError> {
        self.inner.perform(action)
    }
    fn restart_app(&mut self) -> Result<(), DeviceError> {
        self.inner.restart_app()
    }
}

/// The pairs of observations (later, earlier) that the structural check cannot tell
/// apart: same package and activity, `S_xml >= tau_xml`.
fn structural_pairs(seen: &[Seen]) -> impl Iterator<Item = (&Seen, &Seen)> {
    let tau = DedupConfig::default().tau_xml;
    seen.iter().enumerate().flat_map(move |(i, a)| {
        seen[..i].iter().filter_map(move |b| {
            (a.package == b.package && a.activity == b.activity && a.paths.jaccard(&b.paths) >= tau)
                .then_some((a, b))
        })
    })
}

/// The recording simulator after a SAGE run of `steps` steps on the generated app `seed`.
fn explored(seed: u64, steps: u64) -> Recorder {
    let app = Arc::new(generate(seed, sage_explore::DEFAULT_SCREENS).unwrap());
    let package = app.package.clone();
    let mut dev = Recorder {
        inner: SimDevice::shared(app, seed).with_screenshots(true),
        seen: Vec::new(),
    };
    let size = dev.screen_size();
    let mut explorer = Explorer::new(
        Policy::Sage,
        seed,
        &package,
        RunConfig::with_budget(steps),
        Budgets::default(),
        Box::new(HeuristicAnnotator),
        ScreenDeduper::new(DedupConfig::default(), Box::new(AlwaysSame)),
        size,
    )
    .unwrap();
    while explorer.step(&mut dev).unwrap() {}
    dev
}

/// Every in-app observation (with its truth) of a SAGE run of `steps` steps on the
/// generated app `seed`.
fn recorded(seed: u64, steps: u64) -> Vec<Seen> {
    explored(seed, steps).seen
}

/// [`recorded`], then a cold start and `pulls` pull-to-refresh swipes (downward, at the
/// top of the screen it lands on, a feed), observing after each: every pull prepends new
/// items, so the rows under the first ones shift.
fn recorded_with_refreshes(seed: u64, steps: u64, pulls: usize) -> Vec<Seen> {
    let mut dev = explored(seed, steps);
    let (w, h) = dev.screen_size();
    dev.restart_app().unwrap();
    let (x, h) = ((w / 2) as i32, h as i32);
    for _ in 0..pulls {
        dev.observe().unwrap();
        dev.perform(&Action::Swipe {
            from: Point { x, y: h / 4 },
            to: Point { x, y: h * 3 / 4 },
            target: None,
        })
        .unwrap();
    }
    dev.observe().unwrap();
    dev.seen
}

/// The layout judge keeps every recapture of one truth screen together (feeds whose
/// items changed, detail pages of different items) and tells apart structurally alike
/// screens of another layout that the perceptual hash merges. It takes pages of one list
/// template for one screen (a scrolled list, `LayoutBands::scrolled`); the dedup's text
/// rules ahead of it (`DedupConfig::dialog_text`, `title_text`) keep those apart when
/// their dialog texts or app-bar titles differ, so the dedup as a whole must tell most
/// pairs of two truth screens apart, and every pair it merges was merged by the judge.
#[test]
fn layout_judge_merges_recaptures_and_splits_other_layouts() {
    let seen = recorded(1, 400);
    let (layout, hash) = (LayoutJudge::default(), PerceptualHashJudge::default());
    let (mut one, mut two, mut split, mut apart, mut only_layout_splits) = (0, 0, 0, 0, 0);
    let mut dynamic_pairs = 0;
    for (a, b) in structural_pairs(&seen) {
        let l = layout.same(Some(&b.shot), Some(&a.shot)).unwrap();
        let by_text =
            a.dialog != b.dialog || matches!((a.title, b.title), (Some(x), Some(y)) if x != y);
        if a.truth == b.truth {
            one += 1;
            assert!(l, "{} recaptured: layouts judged different", a.truth);
            assert!(!by_text, "{} recaptured: text keys differ", a.truth);
            if a.shot != b.shot {
                dynamic_pairs += 1;
            }
        } else {
            two += 1;
            if !l {
                split += 1;
                if hash.same(Some(&b.shot), Some(&a.shot)).unwrap() {
                    only_layout_splits += 1;
                }
            }
            apart += usize::from(!l || by_text);
        }
    }
    assert!(
        dynamic_pairs > 100,
        "{dynamic_pairs} recaptures whose pixels changed (of {one})"
    );
    assert!(split > 0, "the judge told no pair of two screens apart");
    assert!(
        two > 0 && apart * 2 > two,
        "the dedup told {apart} of {two} apart ({split} by the judge)"
    );
    assert!(
        only_layout_splits > 0,
        "no pair that the perceptual hash merges is told apart ({split} of {two})"
    );
}

/// The dialog rule (`DedupConfig::dialog_text`): every recapture of one truth dialog has
/// one text key, whatever its counters say, and confirmation dialogs of different
/// settings, which structure and the layout judge both take for one screen, have
/// different keys.
#[test]
fn dialog_text_keeps_recaptures_together_and_splits_what_layout_merges() {
    let seen = recorded(10, 400);
    let layout = LayoutJudge::default();
    let (mut dialog_recaptures, mut split_by_text) = (0, 0);
    for (a, b) in structural_pairs(&seen) {
        if a.truth == b.truth {
            assert_eq!(
                a.dialog, b.dialog,
                "{} recaptured: text keys differ",
                a.truth
            );
            dialog_recaptures += usize::from(a.dialog.is_some());
        } else if a.dialog.is_some()
            && a.dialog != b.dialog
            && layout.same(Some(&b.shot), Some(&a.shot)).unwrap()
        {
            split_by_text += 1;
        }
    }
    assert!(
        dialog_recaptures >= 5,
        "{dialog_recaptures} dialog recaptures"
    );
    assert!(
        split_by_text > 10,
        "{split_by_text} pairs of different dialogs that only the text tells apart"
    );
}

/// On `sim:gen:13`, after a SAGE run, a cold start and six pull-to-refreshes of the home
/// feed: each refresh prepends new items and shifts the rows below, and every recapture
/// of one truth screen (the refreshed feed among them) must still be judged one screen,
/// while no pair of two truth screens may be merged by the band comparison (a moved
/// card). The simulator's feeds no longer reorder on a visit, so the band comparison
/// itself is covered by sage-graph's unit tests on moved cards.
#[test]
fn layout_judge_keeps_a_refreshed_feed_together() {
    let seen = recorded_with_refreshes(13, 300, 6);
    let layout = LayoutJudge::default();
    let mut refreshed = 0;
    for (a, b) in structural_pairs(&seen) {
        let grid_far = layout.distance(&b.shot, &a.shot).unwrap() > layout.max_distance();
        let reordered = layout.reordered(&b.shot, &a.shot).unwrap();
        if a.truth == b.truth {
            assert!(
                layout.same(Some(&b.shot), Some(&a.shot)).unwrap(),
                "{} recaptured: judged different",
                a.truth
            );
            refreshed += usize::from(a.shot != b.shot);
        } else {
            assert!(
                !(grid_far && reordered && layout.same(Some(&b.shot), Some(&a.shot)).unwrap()),
                "{} and {} merged by a reordering",
                a.truth,
                b.truth
            );
        }
    }
    assert!(
        refreshed > 0,
        "no recapture of one screen differed: the refreshes changed nothing"
    );
}

/// A cold start of `sim:gen:13` and `pages` page scrolls of its home feed (upward swipes
/// through the middle of the list), observing after each: every page shows other cards,
/// ad cards among them at other places and in another number.
fn recorded_with_page_scrolls(seed: u64, pages: usize) -> Vec<Seen> {
    let app = Arc::new(generate(seed, sage_explore::DEFAULT_SCREENS).unwrap());
    let mut dev = Recorder {
        inner: SimDevice::shared(app, seed).with_screenshots(true),
        seen: Vec::new(),
    };
    let (w, h) = dev.screen_size();
    dev.restart_app().unwrap();
    // The first start asks for a permission: allow it.
    for _ in 0..3 {
        let o = dev.observe().unwrap();
        let screen = Screen::parse(&o.xml, "<simulator>").unwrap();
        let Some(node) = screen
            .nodes
            .iter()
            .find(|n| n.flags.clickable && n.text == "Allow")
        else {
            break;
        };
        dev.perform(&Action::Tap {
            target: Target::of(&screen, node),
        })
        .unwrap();
    }
    dev.seen.clear();
    let (x, h) = ((w / 2) as i32, h as i32);
    for _ in 0..pages {
        dev.observe().unwrap();
        dev.perform(&Action::Swipe {
            from: Point { x, y: h * 3 / 4 },
            to: Point { x, y: h / 4 },
            target: None,
        })
        .unwrap();
    }
    dev.observe().unwrap();
    dev.seen
}

/// Page-scrolling the home feed of `sim:gen:13` six times: every page of the feed (other
/// cards, ad cards at other places) is one screen for the structure, the layout judge
/// and the title.
#[test]
fn a_page_scrolled_feed_with_ad_cards_stays_one_screen() {
    let seen = recorded_with_page_scrolls(13, 6);
    let layout = LayoutJudge::default();
    let first = &seen[0];
    assert!(
        seen.iter().all(|s| s.truth == first.truth),
        "the scrolls left the feed"
    );
    let distinct = seen
        .iter()
        .enumerate()
        .filter(|(i, s)| seen[..*i].iter().all(|t| t.shot != s.shot))
        .count();
    assert!(
        distinct >= 4,
        "{distinct} distinct pages of the feed: {:?}",
        seen.iter().map(|s| &s.truth).collect::<Vec<_>>()
    );
    for (i, a) in seen.iter().enumerate() {
        for b in &seen[..i] {
            let s = a.paths.jaccard(&b.paths);
            assert!(
                s >= DedupConfig::default().tau_xml,
                "page {i}: S_xml {s:.3} with an earlier page"
            );
            assert_eq!(a.title, b.title, "page {i}: another title");
            assert!(
                layout.same(Some(&b.shot), Some(&a.shot)).unwrap(),
                "page {i} of {}: judged different (layout distance {}, bands reordered {}, scrolled {})",
                a.truth,
                layout.distance(&b.shot, &a.shot).unwrap(),
                layout.reordered(&b.shot, &a.shot).unwrap(),
                layout.scrolled(&b.shot, &a.shot).unwrap()
            );
        }
    }
}
