//! The explorers end to end on the simulator.

use std::path::Path;
use std::sync::Arc;

use sage_explore::{
    Checkpoint, Event, FaultConfig, Policy, SimApp, SimRunReport, SimRunSettings, explore_sim,
    files, generate, load_run,
};
use sage_graph::{Action, UiGraph};
use serde_json::json;

fn app(seed: u64) -> Arc<SimApp> {
    Arc::new(generate(seed, sage_explore::DEFAULT_SCREENS).unwrap())
}

fn run(
    app: &Arc<SimApp>,
    policy: Policy,
    steps: u64,
    faults: FaultConfig,
    out: Option<&Path>,
) -> SimRunReport {
    let mut s = SimRunSettings::new(policy, 3, steps);
    s.faults = faults;
    explore_sim(Arc::clone(app), &s, out, None, &json!(null), &mut |_| {})
        .unwrap()
        .1
}

/// Every output file of a run folder is complete and readable, and agrees with the
/// checkpoint (after a kill between two files of one save, the outputs, written
/// first, may be newer than the checkpoint: then they hold at least as much).
fn check_run_folder(dir: &Path) -> Checkpoint {
    check_run_folder_with(dir, true)
}

fn check_run_folder_with(dir: &Path, strict: bool) -> Checkpoint {
    let cp = load_run(dir).unwrap();
    let g = UiGraph::load(&dir.join(files::GRAPH)).unwrap();
    if strict {
        assert_eq!(g.screen_count(), cp.graph.screens.len());
    } else {
        assert!(g.screen_count() >= cp.graph.screens.len());
    }
    let events = std::fs::read_to_string(dir.join(files::EVENTS)).unwrap();
    for (i, line) in events.lines().enumerate() {
        let v: serde_json::Value = serde_json::from_str(line)
            .unwrap_or_else(|e| panic!("events.jsonl line {}: {e}", i + 1));
        assert_eq!(v["format_version"], 1);
    }
    if strict {
        assert_eq!(events.lines().count(), cp.session.events.len());
    } else {
        assert!(events.lines().count() >= cp.session.events.len());
    }
    let curve = std::fs::read_to_string(dir.join(files::CURVE)).unwrap();
    let mut lines = curve.lines();
    assert_eq!(
        lines.next(),
        Some("step,unique_screens,activities,transitions")
    );
    for l in lines {
        assert_eq!(l.split(',').count(), 4, "{l}");
        assert!(l.split(',').all(|x| x.parse::<u64>().is_ok()), "{l}");
    }
    cp
}

#[test]
fn sage_covers_more_than_dfs_greedy_and_every_edge_was_executed() {
    let a = app(11);
    let sage = run(&a, Policy::Sage, 400, FaultConfig::none(), None);
    let dfs = run(&a, Policy::DfsGreedy, 400, FaultConfig::none(), None);
    assert_eq!(sage.steps, 400);
    assert!(sage.all_edges_executed && dfs.all_edges_executed);
    assert!(
        sage.truth_screens_visited > dfs.truth_screens_visited,
        "sage {} vs dfs-greedy {}",
        sage.truth_screens_visited,
        dfs.truth_screens_visited
    );
    // At least 75% of the reachable truth screens (the target at 600 steps).
    assert!(
        sage.truth_screens_visited * 4 >= sage.truth_screens_total * 3,
        "{} of {}",
        sage.truth_screens_visited,
        sage.truth_screens_total
    );
}

#[test]
fn every_policy_runs_to_its_budget() {
    let a = app(5);
    for p in Policy::ALL {
        let r = run(&a, p, 150, FaultConfig::none(), None);
        assert!(r.steps == 150 || r.exhausted, "{p}: {} steps", r.steps);
        assert!(r.unique_screens > 5, "{p}: {}", r.unique_screens);
        assert!(
            p != Policy::Sage || r.unique_screens > 10,
            "{p}: {}",
            r.unique_screens
        );
        assert!(r.truth_screens_visited <= r.truth_screens_total);
    }
}

#[test]
fn same_inputs_same_bytes() {
    let a = app(2);
    let d1 = tempfile::tempdir().unwrap();
    let d2 = tempfile::tempdir().unwrap();
    for p in [Policy::Sage, Policy::Random, Policy::DfsGreedy] {
        run(&a, p, 120, FaultConfig::all(0.05), Some(d1.path()));
        run(&a, p, 120, FaultConfig::all(0.05), Some(d2.path()));
        for f in [files::GRAPH, files::CURVE, files::EVENTS] {
            let x = std::fs::read(d1.path().join(f)).unwrap();
            let y = std::fs::read(d2.path().join(f)).unwrap();
            assert!(x == y, "{p}: {f} differs between identical runs");
        }
    }
}

/// The oracle is deterministic on every archetype: the same app and seed give
/// byte-identical run files and the same report; and it beats every archetype's
/// intro flow (onboarding, welcome screen) to reach the home screen.
#[test]
fn the_oracle_is_deterministic_on_every_archetype() {
    for (i, arch) in sage_explore::Archetype::ALL.into_iter().enumerate() {
        let a = Arc::new(sage_explore::generate_as(i as u64 + 1, 120, arch).unwrap());
        let d1 = tempfile::tempdir().unwrap();
        let d2 = tempfile::tempdir().unwrap();
        let r1 = run(
            &a,
            Policy::Oracle,
            150,
            FaultConfig::none(),
            Some(d1.path()),
        );
        let r2 = run(
            &a,
            Policy::Oracle,
            150,
            FaultConfig::none(),
            Some(d2.path()),
        );
        for f in [files::GRAPH, files::CURVE, files::EVENTS] {
            let x = std::fs::read(d1.path().join(f)).unwrap();
            let y = std::fs::read(d2.path().join(f)).unwrap();
            assert!(x == y, "{arch}: {f} differs between identical oracle runs");
        }
        assert_eq!(
            serde_json::to_string(&r1).unwrap(),
            serde_json::to_string(&r2).unwrap(),
            "{arch}"
        );
        assert!(
            r1.truth_screens_visited >= 40,
            "{arch}: the oracle visited {} truth screens in 150 steps",
            r1.truth_screens_visited
        );
    }
}

#[test]
fn run_folder_is_complete_and_steps_are_accounted() {
    let a = app(4);
    let d = tempfile::tempdir().unwrap();
    let r = run(&a, Policy::Sage, 200, FaultConfig::none(), Some(d.path()));
    let cp = check_run_folder(d.path());
    assert_eq!(cp.session.stats.steps, r.steps);
    // Every device action is a step: act and restart events add up to the step count.
    let actions = cp
        .session
        .events
        .iter()
        .filter(|e| matches!(e.event, Event::Act { .. } | Event::Restart { .. }))
        .count() as u64;
    assert_eq!(actions, r.steps);
    // The curve has one row per step, the last matching the graph.
    let last = cp.session.curve.last().unwrap();
    assert_eq!(last.step, r.steps);
    assert_eq!(last.unique_screens, r.unique_screens);
}

#[test]
fn unexpected_back_landings_become_edges() {
    // Generated apps have back quirks (BACK to the home tab, swallowing dialogs).
    let mut found = false;
    for seed in [1, 2, 3] {
        let a = app(seed);
        let d = tempfile::tempdir().unwrap();
        let r = run(&a, Policy::Sage, 400, FaultConfig::none(), Some(d.path()));
        if r.unexpected_backs == 0 {
            continue;
        }
        let cp = load_run(d.path()).unwrap();
        let back_edges = cp
            .graph
            .transitions
            .iter()
            .filter(|e| e.transition.action == Action::Back)
            .count();
        assert!(back_edges > 0);
        found = true;
    }
    assert!(found, "no run met an unexpected BACK");
}

/// Every step of every policy is classified once: the `steps_by_purpose` counts add up
/// to the steps, equal the tags of the `act`/`restart` events, and agree with what the
/// graph shows (a step that added a screen is `new_screen`, and there are as many as
/// screens found by steps).
#[test]
fn every_step_is_accounted_by_purpose() {
    use sage_explore::{StepPurpose, StepsByPurpose};
    let a = app(7);
    for (p, faults) in [
        (Policy::Sage, FaultConfig::none()),
        (Policy::Sage, FaultConfig::all(0.1)),
        (Policy::DfsGreedy, FaultConfig::none()),
        (Policy::Random, FaultConfig::all(0.1)),
        (Policy::Oracle, FaultConfig::none()),
    ] {
        let d = tempfile::tempdir().unwrap();
        let r = run(&a, p, 150, faults, Some(d.path()));
        let by = r.steps_by_purpose;
        assert_eq!(by.total(), r.steps, "{p}: {by:?}");
        let cp = load_run(d.path()).unwrap();
        let mut tagged = StepsByPurpose::default();
        for e in &cp.session.events {
            match &e.event {
                Event::Act { step_purpose, .. } | Event::Restart { step_purpose, .. } => {
                    tagged.add(step_purpose.unwrap_or_else(|| panic!("{p}: untagged step {e:?}")));
                }
                _ => {}
            }
        }
        assert_eq!(tagged, by, "{p}");
        let new_obs = cp
            .session
            .events
            .iter()
            .filter(|e| matches!(e.event, Event::Observe { new: true, .. }))
            .count() as u64;
        assert!(by.new_screen <= new_obs && by.new_screen > 0, "{p}: {by:?}");
        assert!(
            by.get(StepPurpose::NewScreen) * 2 > r.unique_screens,
            "{p}: {by:?}"
        );
        let line = std::fs::read_to_string(d.path().join(files::EVENTS)).unwrap();
        assert!(line.contains("\"step_purpose\":\"new_screen\""), "{p}");
    }
}

#[test]
fn faults_are_survived() {
    let a = app(6);
    let base = run(&a, Policy::Sage, 600, FaultConfig::none(), None);
    let f = run(&a, Policy::Sage, 600, FaultConfig::all(0.1), None);
    assert!(f.faults_injected > 0);
    assert!(f.faults_recovered > 0);
    assert!(f.all_edges_executed);
    // Issue 9: within 15% of the fault-free coverage with every fault at 10% (this app
    // reached 69% before the session stopped charging refused actions and waited for
    // reconnects without restarting; 89% after).
    assert!(
        f.truth_screens_visited as f64 >= 0.85 * base.truth_screens_visited as f64,
        "faults {} vs fault-free {}",
        f.truth_screens_visited,
        base.truth_screens_visited
    );
}

/// A tap followed by an "isn't responding" dialog was performed: once Wait dismissed the
/// dialog, the screen shown is its landing. The transition is recorded then, and the
/// control is not performed again (it was, twice, before: MAX_ATTEMPTS).
#[test]
fn a_tap_answered_by_an_anr_dialog_counts_once_with_its_landing() {
    let sim = app(4);
    let dir = tempfile::tempdir().unwrap();
    let anr = FaultConfig::none().with(sage_explore::FaultKind::Anr, 0.3);
    let report = run(&sim, Policy::Sage, 300, anr, Some(dir.path()));
    assert!(report.all_edges_executed);
    let cp = load_run(dir.path()).unwrap();
    let events: Vec<&Event> = cp.session.events.iter().map(|e| &e.event).collect();
    let mut episodes = 0;
    for (i, e) in events.iter().enumerate() {
        let Event::Act {
            from: Some(from),
            action,
            purpose,
            ..
        } = e
        else {
            continue;
        };
        if purpose != "explore" {
            continue;
        }
        // The explore tap's first dump shows the dialog, the next action is the Wait,
        // and its dump is in the app on another screen.
        let mut rest = events[i + 1..].iter();
        let Some(Event::Observe { package, .. }) =
            rest.find(|e| matches!(e, Event::Observe { .. }))
        else {
            continue;
        };
        if package != "android" {
            continue;
        }
        let Some(Event::Act { purpose, .. }) = rest.find(|e| matches!(e, Event::Act { .. })) else {
            continue;
        };
        if purpose != "recover" {
            continue;
        }
        let Some(Event::Observe {
            screen: Some(to), ..
        }) = rest.find(|e| matches!(e, Event::Observe { .. }))
        else {
            continue;
        };
        if to == from {
            continue;
        }
        episodes += 1;
        assert!(
            cp.graph.transitions.iter().any(|t| t.from == *from
                && t.to == *to
                && t.transition.action.signature() == action.signature()),
            "no edge {from:?} -> {to:?} after the dialog"
        );
        let again = events[i + 1..].iter().any(|e| {
            matches!(e, Event::Act { from: Some(f), action: b, purpose, .. }
                if f == from && purpose == "explore" && b == action)
        });
        assert!(
            !again,
            "{action:?} on {from:?} was explored again after its landing was seen"
        );
    }
    assert!(
        episodes >= 3,
        "only {episodes} taps were answered by a dialog"
    );
}

#[test]
fn resume_continues_to_the_new_total() {
    let a = app(8);
    let d = tempfile::tempdir().unwrap();
    let mut s = SimRunSettings::new(Policy::Sage, 3, 150);
    s.checkpoint_every = Some(25);
    let (_, first) = explore_sim(
        Arc::clone(&a),
        &s,
        Some(d.path()),
        None,
        &json!({"x": 1}),
        &mut |_| {},
    )
    .unwrap();
    let cp = check_run_folder(d.path());
    assert_eq!(cp.extra["cli"]["x"], 1);
    let mut more = sage_explore::recorded_settings(&cp).unwrap();
    assert_eq!(more, s);
    more.steps = 300;
    let (_, second) = explore_sim(
        Arc::clone(&a),
        &more,
        Some(d.path()),
        Some(&cp),
        &json!({}),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(second.steps, 300);
    assert!(second.unique_screens >= first.unique_screens);
    assert!(second.truth_screens_visited >= first.truth_screens_visited);
    assert!(
        first.droidbot_structures > 1 && second.droidbot_structures >= first.droidbot_structures,
        "the content-free state strings are counted on from the checkpoint: {} then {}",
        first.droidbot_structures,
        second.droidbot_structures
    );
    let cp2 = check_run_folder(d.path());
    // Nothing checkpointed was lost: the old screens are the first screens of the new graph.
    for (i, n) in cp.graph.screens.iter().enumerate() {
        assert_eq!(cp2.graph.screens[i].paths, n.paths);
    }
    assert!(cp2.session.events.len() > cp.session.events.len());
    assert_eq!(
        cp2.session.events[..cp.session.events.len()],
        cp.session.events[..]
    );
}

/// Child side of the kill test: explore (resuming when the folder has a checkpoint)
/// until killed.
fn kill_test_child(dir: &Path) {
    let a = app(9);
    let cp = load_run(dir).ok();
    let settings = if let Some(cp) = &cp {
        sage_explore::recorded_settings(cp).unwrap()
    } else {
        let mut s = SimRunSettings::new(Policy::Sage, 5, 1_000_000);
        s.checkpoint_every = Some(7);
        s.faults = FaultConfig::all(0.05);
        s
    };

    explore_sim(
        a,
        &settings,
        Some(dir),
        cp.as_ref(),
        &json!(null),
        &mut |_| {},
    )
    .unwrap();
}

#[test]
fn resume_after_kill_minus_nine_at_random_moments() {
    use rand::{Rng, SeedableRng};
    const CHILD: &str = "SAGE_EXPLORE_KILL_TEST_DIR";
    if let Ok(dir) = std::env::var(CHILD) {
        kill_test_child(Path::new(&dir));
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let exe = std::env::current_exe().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
    let mut last: Option<Checkpoint> = None;
    let mut kills = 0;
    for _ in 0..8 {
        let mut child = std::process::Command::new(&exe)
            .args([
                "--exact",
                "explore::resume_after_kill_minus_nine_at_random_moments",
                "--nocapture",
                "--test-threads=1",
            ])
            .env(CHILD, d.path())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(rng.random_range(30..700)));
        // Child::kill is SIGKILL on Unix: no destructor, no flush, no cleanup.
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap();
            kills += 1;
        }
        child.wait().unwrap();
        if !d.path().join(files::CHECKPOINT).exists() {
            continue;
        }
        let cp = check_run_folder_with(d.path(), false);
        if let Some(prev) = &last {
            // Nothing checkpointed is lost: steps, events and screens only grow, and
            // the old ones are still there unchanged.
            assert!(cp.session.stats.steps >= prev.session.stats.steps);
            assert_eq!(
                cp.session.events[..prev.session.events.len()],
                prev.session.events[..]
            );
            assert!(cp.graph.screens.len() >= prev.graph.screens.len());
            for (i, n) in prev.graph.screens.iter().enumerate() {
                assert_eq!(cp.graph.screens[i].paths, n.paths);
            }
            assert!(
                cp.graph
                    .transitions
                    .iter()
                    .all(|e| e.transition.executed && e.transition.verified)
            );
        }
        last = Some(cp);
    }
    assert!(kills >= 4, "only {kills} children were killed mid-run");
    let cp = last.expect("no checkpoint was ever written");
    assert!(cp.session.stats.steps > 0);
    // And the run still finishes from the last checkpoint.
    let mut s = sage_explore::recorded_settings(&cp).unwrap();
    s.steps = cp.session.stats.steps + 60;
    let (_, r) = explore_sim(
        app(9),
        &s,
        Some(d.path()),
        Some(&cp),
        &json!(null),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(r.steps, s.steps);
    check_run_folder(d.path());
}

/// A simulated device that refuses its next `offline` calls as unreachable, as adb does
/// for a device that dropped off the bus.
struct Unreachable {
    inner: sage_explore::SimDevice,
    offline: u32,
}

impl Unreachable {
    fn refuse(&mut self) -> Result<(), sage_explore::DeviceError> {
        if self.offline == 0 {
            return Ok(());
        }
        self.offline -= 1;
        Err(sage_explore::DeviceError::Offline("device offline".into()))
    }
}

impl sage_explore::Device for Unreachable {
    fn app_package(&self) -> &str {
        self.inner.app_package()
    }
    fn screen_size(&self) -> (u32, u32) {
        self.inner.screen_size()
    }
    fn observe(&mut self) -> Result<sage_explore::Observation, sage_explore::DeviceError> {
        self.refuse()?;
        self.inner.observe()
    }
    fn perform(&mut self, action: &Action) -> Result<(), sage_explore::DeviceError> {
        self.refuse()?;
        self.inner.perform(action)
    }
    fn restart_app(&mut self) -> Result<(), sage_explore::DeviceError> {
        self.refuse()?;
        self.inner.restart_app()
    }
}

#[test]
fn requests_an_unreachable_device_never_got_cost_no_step() {
    use sage_explore::{Device, OFFLINE_WAITS, RunConfig, Session};
    let a = app(2);
    let mut dev = Unreachable {
        inner: sage_explore::SimDevice::shared(Arc::clone(&a), 1),
        offline: 0,
    };
    let dedup = sage_graph::ScreenDeduper::new(
        sage_graph::DedupConfig::default(),
        Box::new(sage_graph::AlwaysSame),
    );
    let mut rc = RunConfig::with_budget(100);
    // Long outages are the subject here, not the give-up bound.
    rc.max_failures_in_row = 10_000;
    let mut s = Session::new(dev.app_package(), rc, dedup);
    // A start refused three times, then waited for through three more refused dumps:
    // one step, and the app is up.
    dev.offline = 6;
    let l = s.restart(&mut dev, "start").unwrap().unwrap();
    assert_eq!(s.steps(), 1);
    assert!(!matches!(l.here, sage_explore::Here::Unknown));
    // A BACK refused twice, then done: one step.
    dev.offline = 2;
    s.act(&mut dev, &Action::Back, None, "back")
        .unwrap()
        .unwrap();
    assert_eq!(s.steps(), 2);
    // Refused for longer than the session waits: the refusals past OFFLINE_WAITS are
    // ordinary failed attempts, each a step, and the call still returns.
    dev.offline = 10 * OFFLINE_WAITS;
    s.act(&mut dev, &Action::Back, None, "back")
        .unwrap()
        .unwrap();
    assert!(s.steps() > 2, "steps {}", s.steps());
    assert!(s.steps() <= 2 + 1 + u64::from(RunConfig::with_budget(1).action_retries));
}

/// The greedy baselines move on a generated app with every realism feature on: its
/// feeds keep their items between epochs, so DroidBot's states repeat and its
/// navigation works; the simulator's churn between two observations of one screen
/// stays small (relative times at minute granularity, epochs on the user's actions).
#[test]
fn droidbot_baselines_are_not_stuck_and_churn_is_small() {
    let a = app(4);
    for p in [Policy::DfsGreedy, Policy::BfsGreedy] {
        let r = run(&a, p, 300, FaultConfig::none(), None);
        // Stuck was 1 truth screen (every observation a new DroidBot state); since
        // the touch-slop rule `bfs-greedy` visits 14 here.
        assert!(
            r.truth_screens_visited >= 10,
            "{p}: {} truth screens",
            r.truth_screens_visited
        );
        assert!(r.churn.same_screen > 20, "{p}: {:?}", r.churn);
        // DroidBot's real runs measure 0-14.3% with this rule (docs/simulator.md).
        assert!(r.churn.churn() < 0.2, "{p}: {:?}", r.churn);
        assert!(
            r.restarts >= 1,
            "{p}: DroidBot stops the app when it runs out"
        );
    }
}

/// The real DroidBot runs of `../shared/fixtures/droidbot`, or `None` with a notice when
/// the fixtures are absent (a fresh clone).
fn droidbot_fixtures() -> Option<std::path::PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/droidbot");
    if root.is_dir() {
        Some(root)
    } else {
        eprintln!("skipped: {} is absent", root.display());
        None
    }
}

/// Churn of DroidBot's real runs in ../shared/fixtures/droidbot (skipped when absent),
/// measured with the rule the simulator's runs are measured with.
#[test]
fn churn_of_real_droidbot_runs() {
    let Some(root) = droidbot_fixtures() else {
        return;
    };
    for sub in ["habitica", "wikipedia/Wikipedia/droidbot", "qqmusic/output"] {
        let c = sage_explore::droidbot_run_churn(&root.join(sub)).unwrap();
        println!("{sub}: {c:?} churn {:.3}", c.churn());
        assert!(c.pairs >= 5, "{sub}: {c:?}");
        assert!(c.same_screen <= c.pairs && c.caused + c.spontaneous == c.changed);
    }
}

/// The baselines' state and view strings are DroidBot's own on real runs: for every
/// state DroidBot stored in ../shared/fixtures/droidbot (skipped when absent), the
/// state string computed from its views and foreground activity is the `state_str`
/// DroidBot wrote beside them, and each view's `view_str` is the one DroidBot wrote.
/// States whose `state_str` is not the md5 of DroidBot's own stored signatures come
/// from a modified DroidBot (the QQ Music runs) and are only counted.
#[test]
fn state_strings_are_those_droidbot_stored_on_real_runs() {
    let Some(root) = droidbot_fixtures() else {
        return;
    };
    let mut files = Vec::new();
    let mut stack = vec![root.clone()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.parent().is_some_and(|q| q.ends_with("states"))
                && p.extension().is_some_and(|x| x == "json")
            {
                files.push(p);
            }
        }
    }
    files.sort();
    let (mut states, mut views, mut modified) = (0usize, 0usize, 0usize);
    for f in &files {
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(f).unwrap()).unwrap();
        let (Some(want), Some(list)) = (v["state_str"].as_str(), v["views"].as_array()) else {
            continue;
        };
        let origin = f.display().to_string();
        let screen = sage_graph::screen_from_views(list, &origin).unwrap();
        let activity = v["foreground_activity"].as_str();
        // Stock DroidBot: `state_str` = md5(activity + "{" + sorted signatures + "}").
        let stored: std::collections::BTreeSet<&str> = list
            .iter()
            .filter_map(|w| w["signature"].as_str())
            .collect();
        let raw = format!(
            "{}{{{}}}",
            activity.unwrap_or("None"),
            stored.into_iter().collect::<Vec<_>>().join(",")
        );
        if sage_explore::droidbot_md5(&raw) != want {
            modified += 1;
            continue;
        }
        assert_eq!(
            sage_explore::droidbot_state_key(activity, &screen),
            want,
            "{origin}"
        );
        states += 1;
        // The screen keeps DroidBot's pre-order, so node i is the view of temp_id i.
        for (i, view) in list.iter().enumerate() {
            if let Some(want) = view["view_str"].as_str() {
                assert_eq!(
                    sage_explore::droidbot_view_str(activity, &screen, i),
                    want,
                    "{origin}: view {i}"
                );
                views += 1;
            }
        }
    }
    println!(
        "{states} states and {views} views of {} files; {modified} from a modified DroidBot",
        files.len()
    );
    assert!(states >= 20, "{states} states");
}

/// The oracle reads the simulator's model: it reaches at least as many truth screens
/// as any policy, runs to its budget on the simulator, and refuses other devices.
#[test]
fn the_oracle_is_the_limit_and_runs_on_the_simulator_only() {
    let a = app(4);
    let oracle = run(&a, Policy::Oracle, 300, FaultConfig::none(), None);
    assert!(oracle.steps == 300 || oracle.exhausted);
    for p in [Policy::Sage, Policy::DfsGreedy, Policy::Random] {
        let r = run(&a, p, 300, FaultConfig::none(), None);
        assert!(
            oracle.truth_screens_visited >= r.truth_screens_visited,
            "oracle {} < {p} {}",
            oracle.truth_screens_visited,
            r.truth_screens_visited
        );
    }
    let mut ex = sage_explore::Explorer::new(
        Policy::Oracle,
        1,
        &a.package,
        sage_explore::RunConfig::with_budget(10),
        sage_explore::Budgets::default(),
        Box::new(sage_explore::HeuristicAnnotator),
        sage_graph::ScreenDeduper::xml_only(sage_graph::DEFAULT_TAU_XML),
        (1080, 1920),
    )
    .unwrap();
    let mut dev = sage_explore::SimDevice::shared(Arc::clone(&a), 1);
    let e = ex.step(&mut dev).unwrap_err().to_string();
    assert!(e.contains("simulator only"), "{e}");
}

/// A device that is gone (every call refused as unreachable) or whose dumps never
/// succeed (actions work, every dump fails as uiautomator's idle-state error does).
struct Broken {
    inner: sage_explore::SimDevice,
    never_dumps: bool,
    calls: u64,
}

impl sage_explore::Device for Broken {
    fn app_package(&self) -> &str {
        self.inner.app_package()
    }
    fn screen_size(&self) -> (u32, u32) {
        self.inner.screen_size()
    }
    fn observe(&mut self) -> Result<sage_explore::Observation, sage_explore::DeviceError> {
        self.calls += 1;
        Err(if self.never_dumps {
            sage_explore::DeviceError::Transient("ERROR: could not get idle state.".into())
        } else {
            sage_explore::DeviceError::Offline("device 'emu' not found".into())
        })
    }
    fn perform(&mut self, _: &Action) -> Result<(), sage_explore::DeviceError> {
        self.calls += 1;
        if self.never_dumps {
            Ok(())
        } else {
            Err(sage_explore::DeviceError::Offline(
                "device 'emu' not found".into(),
            ))
        }
    }
    fn restart_app(&mut self) -> Result<(), sage_explore::DeviceError> {
        self.perform(&Action::Back)
    }
}

// Issue 20, cases 10 and 11: a run whose device is gone, or whose dumps never succeed,
// ends with a fatal error after a bounded number of device calls, not after spinning
// through its whole budget and reporting a normal run.
#[test]
fn a_device_that_is_gone_or_never_dumps_ends_the_run_with_a_fatal_error() {
    use sage_explore::{Device, RunConfig, Session};
    for never_dumps in [false, true] {
        let mut dev = Broken {
            inner: sage_explore::SimDevice::shared(app(2), 1),
            never_dumps,
            calls: 0,
        };
        let dedup = sage_graph::ScreenDeduper::xml_only(0.9);
        let mut s = Session::new(dev.app_package(), RunConfig::with_budget(3000), dedup);
        let mut err = None;
        for _ in 0..10_000 {
            let r = s
                .restart(&mut dev, "start")
                .and_then(|_| s.act(&mut dev, &Action::Back, None, "back"));
            if let Err(e) = r {
                err = Some(e);
                break;
            }
        }
        let e = err.expect("the run never gave up");
        let msg = e.to_string();
        assert!(msg.contains("in a row failed"), "{msg}");
        assert!(
            dev.calls <= 2 * u64::from(sage_explore::MAX_FAILURES_IN_ROW),
            "{} calls",
            dev.calls
        );
        assert!(s.steps() < 100, "{} steps spent", s.steps());
    }
}

// Issue 20: a simulated run that stops on a fatal error (here its device stops dumping
// after 100 good steps) saves what it found, with a checkpoint, and can be resumed.
#[test]
fn a_simulated_run_stopped_by_a_fatal_error_saves_a_checkpoint_to_resume_from() {
    let a = app(8);
    let d = tempfile::tempdir().unwrap();
    let s = SimRunSettings::new(Policy::Sage, 3, 100);
    explore_sim(
        Arc::clone(&a),
        &s,
        Some(d.path()),
        None,
        &json!({}),
        &mut |_| {},
    )
    .unwrap();
    let good = check_run_folder(d.path());
    let mut broken = sage_explore::recorded_settings(&good).unwrap();
    broken.steps = 3000;
    broken.faults = FaultConfig::parse("dump-fail=1").unwrap();
    let Err(err) = explore_sim(
        Arc::clone(&a),
        &broken,
        Some(d.path()),
        Some(&good),
        &json!({}),
        &mut |_| {},
    ) else {
        panic!("a device that never dumps ends the run with an error");
    };
    assert!(
        matches!(&err, sage_explore::ExploreError::Stopped { dir, .. } if dir == d.path()),
        "{err}"
    );
    let msg = err.to_string();
    assert!(
        msg.contains("in a row failed") && msg.contains("--resume"),
        "{msg}"
    );
    let saved = check_run_folder(d.path());
    assert!(
        saved.session.events.len() > good.session.events.len(),
        "the checkpoint was not saved when the run stopped"
    );
    assert!(saved.session.stats.steps >= good.session.stats.steps);
    assert!(saved.session.stats.steps < 3000);
    assert_eq!(saved.graph.screens.len(), good.graph.screens.len());
    // The device is fixed: the run goes on from the checkpoint saved at the stop.
    let mut fixed = sage_explore::recorded_settings(&saved).unwrap();
    fixed.faults = FaultConfig::none();
    fixed.steps = 300;
    let (_, r) = explore_sim(
        Arc::clone(&a),
        &fixed,
        Some(d.path()),
        Some(&saved),
        &json!({}),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(r.steps, 300);
    assert!(r.unique_screens as usize > good.graph.screens.len());
    check_run_folder(d.path());
}

/// The greedy baselines log DroidBot's state before every step they choose: `new` on the
/// first meeting of a state only, a state's untried events never grow back, and SAGE
/// logs none.
#[test]
fn greedy_runs_log_droidbot_states() {
    let a = app(11);
    for policy in [Policy::DfsGreedy, Policy::BfsGreedy, Policy::Sage] {
        let mut s = SimRunSettings::new(policy, 3, 200);
        s.faults = FaultConfig::none();
        let (ex, report) =
            explore_sim(Arc::clone(&a), &s, None, None, &json!(null), &mut |_| {}).unwrap();
        let mut seen = std::collections::HashMap::new();
        let mut logged = 0u64;
        for rec in &ex.session().state.events {
            let Event::Droidbot {
                state,
                new,
                untried,
            } = &rec.event
            else {
                continue;
            };
            logged += 1;
            match seen.insert(state.clone(), *untried) {
                None => assert!(*new, "{policy:?}: first meeting of {state} not new"),
                Some(before) => {
                    assert!(!*new, "{policy:?}: {state} new twice");
                    assert!(
                        *untried <= before,
                        "{policy:?}: {state} {before} -> {untried}"
                    );
                }
            }
        }
        if policy == Policy::Sage {
            assert_eq!(logged, 0);
        } else {
            assert!(
                logged * 10 >= report.steps * 9,
                "{policy:?}: {logged} of {}",
                report.steps
            );
            assert!(seen.len() >= 5, "{policy:?}: {} states", seen.len());
        }
    }
}

/// The simulated apps hold DroidBot back no more than real apps do: counted as DroidBot
/// tells screens apart without texts (content-free state strings), the greedy baselines
/// meet after 50 steps at least what DroidBot's real runs of the fixtures met after 50
/// events (docs/explorer.md, "How far real DroidBot runs get").
#[test]
fn simulated_greedy_runs_reach_what_real_droidbot_runs_reach() {
    let Some(root) = droidbot_fixtures() else {
        return;
    };
    let real: Vec<u64> = ["habitica", "wikipedia/Wikipedia/droidbot"]
        .iter()
        .map(|d| {
            let r = sage_explore::droidbot_run_reach(&root.join(d), &[50], None).unwrap();
            assert_eq!(r.curve.len(), 1, "{d} has 50 events");
            r.curve[0].structures
        })
        .collect();
    let most = *real.iter().max().unwrap();
    assert!(most >= 2, "{real:?}");
    for n in 1..=6 {
        let a =
            Arc::new(sage_explore::generate_as(n, 400, sage_explore::Archetype::mixed(n)).unwrap());
        for policy in [Policy::DfsGreedy, Policy::BfsGreedy] {
            let r = run(&a, policy, 50, FaultConfig::none(), None);
            assert!(
                r.droidbot_structures >= most,
                "app {n}, {policy:?}: {} content-free strings after 50 steps, the real runs {real:?}",
                r.droidbot_structures
            );
        }
    }
}

/// DroidBot's activity depth: a store page an ad opens runs in a task of its own, the
/// app is not in the foreground task (depth -1), and the greedy baselines send the
/// start intent at once (`generate_event_based_on_utg`), never an event on the store.
#[test]
fn greedy_baselines_restart_from_another_apps_task() {
    let a = Arc::new(sage_explore::generate_as(1, 400, sage_explore::Archetype::Tabs).unwrap());
    let dir = tempfile::tempdir().unwrap();
    let mut outside_seen = 0;
    for policy in [Policy::DfsGreedy, Policy::BfsGreedy] {
        let out = dir.path().join(format!("{policy:?}"));
        run(&a, policy, 300, FaultConfig::none(), Some(&out));
        let events = run_events(&out);
        for (i, e) in events.iter().enumerate() {
            if e["kind"] != "observe" || e["package"] != "com.android.vending" {
                continue;
            }
            outside_seen += 1;
            let next = events[i + 1..]
                .iter()
                .find(|n| n["kind"] == "act" || n["kind"] == "restart" || n["kind"] == "stop_app");
            let Some(next) = next else { continue };
            assert_eq!(
                next["action"]["kind"], "launch",
                "{policy:?}: after the store page at step {}: {next}",
                e["step"]
            );
        }
    }
    assert!(
        outside_seen > 0,
        "no run opened the store: the test checks nothing"
    );
}

/// A device that checks every tap against the observation just before it.
struct TapsOnWhatIsShown {
    inner: sage_explore::SimDevice,
    last: Option<sage_graph::Screen>,
    taps: usize,
    stale: Vec<String>,
}

impl sage_explore::Device for TapsOnWhatIsShown {
    fn app_package(&self) -> &str {
        sage_explore::Device::app_package(&self.inner)
    }
    fn screen_size(&self) -> (u32, u32) {
        sage_explore::Device::screen_size(&self.inner)
    }
    fn observe(&mut self) -> Result<sage_explore::Observation, sage_explore::DeviceError> {
        let o = sage_explore::Device::observe(&mut self.inner)?;
        self.last = sage_graph::Screen::parse(&o.xml, "<sim>").ok();
        Ok(o)
    }
    fn perform(&mut self, a: &sage_graph::Action) -> Result<(), sage_explore::DeviceError> {
        if let (sage_graph::Action::Tap { target }, Some(screen)) = (a, &self.last) {
            self.taps += 1;
            let shown = screen.nodes.iter().any(|n| {
                n.bounds == target.bounds && n.text == target.text && n.class == target.class
            });
            if !shown {
                self.stale.push(format!(
                    "{:?} {:?} {:?}",
                    target.class, target.text, target.bounds
                ));
            }
        }
        sage_explore::Device::perform(&mut self.inner, a)
    }
    fn restart_app(&mut self) -> Result<(), sage_explore::DeviceError> {
        sage_explore::Device::restart_app(&mut self.inner)
    }
}

/// DroidBot takes a step's events from the current observation
/// (`current_state.get_possible_input()`): a touch goes to a view that is on the screen
/// as it is now. One state string can cover two layouts (two switches, one on: which
/// one is on is not in the set of signatures), and touching where a view of the state's
/// first observation had been would touch the other switch.
#[test]
fn greedy_baselines_touch_views_of_the_current_observation() {
    for (n, archetype) in [
        (3, sage_explore::Archetype::Onboarding),
        (5, sage_explore::Archetype::Utility),
    ] {
        let app = Arc::new(sage_explore::generate_as(n, 400, archetype).unwrap());
        for policy in [Policy::DfsGreedy, Policy::BfsGreedy] {
            let mut dev = TapsOnWhatIsShown {
                inner: sage_explore::SimDevice::shared(Arc::clone(&app), 1),
                last: None,
                taps: 0,
                stale: Vec::new(),
            };
            let size = sage_explore::Device::screen_size(&dev);
            let mut explorer = sage_explore::Explorer::new(
                policy,
                1,
                &app.package,
                sage_explore::RunConfig::with_budget(600),
                sage_explore::Budgets::default(),
                Box::new(sage_explore::HeuristicAnnotator),
                sage_graph::ScreenDeduper::new(
                    sage_graph::DedupConfig::default(),
                    Box::new(sage_graph::AlwaysSame),
                ),
                size,
            )
            .unwrap();
            while explorer.step(&mut dev).unwrap() {}
            assert!(dev.taps > 200, "app {n} {policy:?}: {} taps", dev.taps);
            // Navigation replays an edge's event as the graph recorded it (DroidBot's
            // `get_navigation_steps` does too), which could be stale; on these runs none
            // is, and the events of a state's first observation gave 1 and 6 here.
            assert!(
                dev.stale.is_empty(),
                "app {n} {policy:?}: {} of {} taps on views not shown: {:?}",
                dev.stale.len(),
                dev.taps,
                &dev.stale[..dev.stale.len().min(5)]
            );
        }
    }
}

/// `InputPolicy.start`: a DroidBot run's first event is `KillAppEvent` (the stop intent,
/// then HOME), one event of the budget; the next event finds the app gone and starts it.
#[test]
fn greedy_baselines_start_with_droidbots_kill_app_event() {
    let a =
        Arc::new(sage_explore::generate_as(4, 120, sage_explore::Archetype::LoginFirst).unwrap());
    let dir = tempfile::tempdir().unwrap();
    for policy in [Policy::DfsGreedy, Policy::BfsGreedy] {
        let out = dir.path().join(format!("{policy:?}"));
        run(&a, policy, 5, FaultConfig::none(), Some(&out));
        let events = run_events(&out);
        let first: Vec<&serde_json::Value> = events.iter().filter(|e| e["step"] == 1).collect();
        assert_eq!(first[0]["kind"], "restart", "{first:?}");
        assert_eq!(first[0]["reason"], "stop: KillAppEvent", "{first:?}");
        let seen = first.iter().find(|e| e["kind"] == "observe").unwrap();
        assert!(
            seen["package"].as_str().unwrap().contains("launcher"),
            "after the stop and HOME the launcher is shown: {seen}"
        );
        let second = events
            .iter()
            .find(|e| e["step"] == 2 && e["kind"] == "act")
            .unwrap();
        assert_eq!(second["action"]["kind"], "launch", "{second}");
    }
}

/// The events of a run folder, one JSON value per line of `events.jsonl`.
fn run_events(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join(files::EVENTS))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}
