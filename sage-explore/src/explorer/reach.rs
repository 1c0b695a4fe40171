//! Reach: how far a DroidBot run got, read from its output folder, so that a real run
//! can be held against the simulated baselines event for event (docs/explorer.md,
//! "How far real DroidBot runs get").
//!
//! A DroidBot folder names, for every input event (`events/event_*.json`, in file-name
//! order, which is time order), the state before and after it (`start_state`,
//! `stop_state`). What a state is comes from `utg.js` (its nodes: `state_str`,
//! `structure_str`, `package`, `activity`) and from `states/state_*.json`
//! (`state_str`, `state_str_content_free`, `foreground_activity`); either is enough.
//! There is no truth model behind a real run, so screens are counted the way DroidBot
//! itself tells them apart without texts: by its content-free state string (the
//! activity and the set of class + resource-id of the views, `device_state.py`
//! `__get_content_free_state_str`). That over-counts screens rather than under-counts
//! them (a dialog over a screen, a list scrolled to other view types are new
//! structures), so a run's structures bound its screens from above.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{ExploreError, ExploreResult};

/// The event counts `sage explore reach` reports by default.
pub const REACH_MARKS: [u64; 5] = [50, 100, 200, 300, 600];

/// What a DroidBot state is, for reach.
#[derive(Clone, Debug, PartialEq, Eq)]
struct StateInfo {
    package: String,
    /// Fully qualified.
    activity: String,
    structure: String,
}

/// The reach after the first `events` events of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ReachPoint {
    /// Events counted.
    pub events: u64,
    /// Distinct content-free state strings of the app's states met so far.
    pub structures: u64,
    /// Distinct activities of the app met so far.
    pub activities: u64,
}

/// How far one DroidBot run got.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DroidBotReach {
    /// The app's package: `utg.js`'s `app_package`, else the one given, else the
    /// package with the most states.
    pub package: String,
    /// Input events recorded (empty event files, which DroidBot leaves for events it
    /// could not log, are not counted).
    pub events: u64,
    /// Events whose start or stop state is in neither `utg.js` nor `states/`.
    pub unknown_states: u64,
    /// The run's length in seconds (`utg.js` `time_spent`), when known.
    pub seconds: Option<f64>,
    /// The app's activities (`utg.js` `app_num_total_activities`), when known.
    pub total_activities: Option<u64>,
    /// Distinct state strings of the app met.
    pub states: u64,
    /// Distinct content-free state strings of the app met (an upper bound of its
    /// screens).
    pub structures: u64,
    /// Distinct activities of the app met.
    pub activities: u64,
    /// The reach after each requested number of events the run has.
    pub curve: Vec<ReachPoint>,
    /// The events (1-based) that are a `kill_app`: DroidBot's first event of a run
    /// (`input_policy.py` `InputPolicy.start`); the policies of `input_policy.py` send
    /// none after it (the memory-guided policy of `input_policy2.py` does, to restart the
    /// app). More than one in a greedy or random run means the folder holds several
    /// runs, which the counts run on across.
    #[serde(default)]
    pub run_starts: Vec<u64>,
}

fn field<'a>(v: &'a serde_json::Value, k: &str) -> Option<&'a str> {
    v.get(k).and_then(serde_json::Value::as_str)
}

/// `com.app/.Main` or `com.app/com.app.Main` -> (`com.app`, `com.app.Main`).
fn split_component(component: &str) -> (String, String) {
    match component.split_once('/') {
        Some((pkg, act)) => (pkg.to_string(), qualify(pkg, act)),
        None => (String::new(), component.to_string()),
    }
}

fn qualify(package: &str, activity: &str) -> String {
    if activity.starts_with('.') {
        format!("{package}{activity}")
    } else {
        activity.to_string()
    }
}

fn read(path: &Path) -> ExploreResult<String> {
    std::fs::read_to_string(path).map_err(|source| ExploreError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn bad(path: &Path, message: String) -> ExploreError {
    ExploreError::App {
        origin: path.display().to_string(),
        message,
    }
}

/// The `*.json` files of `dir`, sorted by name (DroidBot's names sort in time order).
pub(super) fn json_files(dir: &Path) -> ExploreResult<Vec<PathBuf>> {
    let rd = std::fs::read_dir(dir).map_err(|source| ExploreError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut v: Vec<_> = rd
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    v.sort();
    Ok(v)
}

fn parse(path: &Path, text: &str) -> ExploreResult<serde_json::Value> {
    serde_json::from_str(text).map_err(|e| {
        bad(
            path,
            format!(
                "line {}, column {}: invalid JSON: {e}",
                e.line(),
                e.column()
            ),
        )
    })
}

/// `utg.js`: `var utg = { ... }` (a JavaScript assignment of one JSON object).
fn read_utg(path: &Path) -> ExploreResult<serde_json::Value> {
    let text = read(path)?;
    let start = text.find('{').ok_or_else(|| {
        bad(
            path,
            "no JSON object (`var utg = {...}`) in the file".into(),
        )
    })?;
    let mut values = serde_json::Deserializer::from_str(&text[start..]).into_iter();
    match values.next() {
        Some(Ok(v)) => Ok(v),
        Some(Err(e)) => Err(bad(
            path,
            format!("invalid JSON after `var utg =`: {e} (counted from the first `{{`)"),
        )),
        None => Err(bad(path, "no JSON object after `var utg =`".into())),
    }
}

/// The reach of a DroidBot output folder after each of `marks` events (marks past the
/// run's end are left out) and at its end. `package` names the app when the folder has
/// no `utg.js`.
///
/// # Errors
/// [`ExploreError::Io`] or [`ExploreError::App`] naming the file that cannot be read
/// (and the record and field that are wrong); a folder with neither `utg.js` nor
/// `states/`, or without `events/`.
pub fn droidbot_run_reach(
    dir: &Path,
    marks: &[u64],
    package: Option<&str>,
) -> ExploreResult<DroidBotReach> {
    if !dir.is_dir() {
        return Err(bad(
            dir,
            "not a folder (a DroidBot output folder holds events/ and utg.js or states/)".into(),
        ));
    }
    if !dir.join("events").is_dir() {
        return Err(bad(
            dir,
            "no events/ folder (DroidBot writes one event_*.json per input event there)".into(),
        ));
    }
    let mut states: HashMap<String, StateInfo> = HashMap::new();
    let mut reach = DroidBotReach::default();
    let utg_path = dir.join("utg.js");
    let mut utg_package = None;
    if utg_path.is_file() {
        let utg = read_utg(&utg_path)?;
        utg_package = field(&utg, "app_package").map(str::to_string);
        reach.seconds = utg.get("time_spent").and_then(serde_json::Value::as_f64);
        reach.total_activities = utg
            .get("app_num_total_activities")
            .and_then(serde_json::Value::as_u64);
        let nodes = utg
            .get("nodes")
            .and_then(serde_json::Value::as_array)
            .ok_or_else(|| bad(&utg_path, "field `nodes`: missing or not a list".into()))?;
        for (i, n) in nodes.iter().enumerate() {
            let get = |k: &str| {
                field(n, k).ok_or_else(|| {
                    bad(
                        &utg_path,
                        format!("nodes[{i}]: field `{k}`: missing or not a string"),
                    )
                })
            };
            let pkg = get("package")?;
            states.insert(
                get("state_str")?.to_string(),
                StateInfo {
                    package: pkg.to_string(),
                    activity: qualify(pkg, get("activity")?),
                    structure: get("structure_str")?.to_string(),
                },
            );
        }
    }
    let states_dir = dir.join("states");
    if states_dir.is_dir() {
        for p in json_files(&states_dir)? {
            let v = parse(&p, &read(&p)?)?;
            let get = |k: &str| {
                field(&v, k).ok_or_else(|| bad(&p, format!("field `{k}`: missing or not a string")))
            };
            let state = get("state_str")?.to_string();
            if states.contains_key(&state) {
                continue;
            }
            let (pkg, activity) = split_component(get("foreground_activity")?);
            states.insert(
                state,
                StateInfo {
                    package: pkg,
                    activity,
                    structure: get("state_str_content_free")?.to_string(),
                },
            );
        }
    } else if !utg_path.is_file() {
        return Err(bad(
            dir,
            "neither utg.js nor states/: nothing says what the run's states are".into(),
        ));
    }
    reach.package = match (utg_package, package) {
        (Some(p), _) => p,
        (None, Some(p)) => p.to_string(),
        (None, None) => {
            let mut per: BTreeMap<&str, u64> = BTreeMap::new();
            for s in states.values() {
                *per.entry(s.package.as_str()).or_default() += 1;
            }
            per.iter()
                .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0)))
                .map(|(p, _)| (*p).to_string())
                .unwrap_or_default()
        }
    };
    let mut marks: Vec<u64> = marks.to_vec();
    marks.sort_unstable();
    marks.dedup();
    let mut seen_states = BTreeSet::new();
    let mut structures = BTreeSet::new();
    let mut activities = BTreeSet::new();
    let mut next = marks.iter().peekable();
    for p in json_files(&dir.join("events"))? {
        let text = read(&p)?;
        if text.trim().is_empty() {
            continue;
        }
        let v = parse(&p, &text)?;
        reach.events += 1;
        if v.get("event")
            .and_then(|e| field(e, "event_type"))
            .is_some_and(|t| t == "kill_app")
        {
            reach.run_starts.push(reach.events);
        }
        let mut known = true;
        for k in ["start_state", "stop_state"] {
            match field(&v, k).and_then(|s| states.get(s).map(|i| (s, i))) {
                Some((s, info)) if info.package == reach.package => {
                    seen_states.insert(s.to_string());
                    structures.insert(info.structure.clone());
                    activities.insert(info.activity.clone());
                }
                Some(_) => {}
                None => known = false,
            }
        }
        if !known {
            reach.unknown_states += 1;
        }
        while next.peek().is_some_and(|m| **m == reach.events) {
            next.next();
            reach.curve.push(ReachPoint {
                events: reach.events,
                structures: structures.len() as u64,
                activities: activities.len() as u64,
            });
        }
    }
    reach.states = seen_states.len() as u64;
    reach.structures = structures.len() as u64;
    reach.activities = activities.len() as u64;
    Ok(reach)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, rel: &str, text: &str) {
        let p = dir.join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }

    fn event(from: &str, to: &str) -> String {
        format!(
            r#"{{"event": {{"event_type": "touch"}}, "start_state": "{from}", "stop_state": "{to}"}}"#
        )
    }

    /// A run of five events over states a (list), b (the list with a counter changed:
    /// another state, the same structure), c (a form of another activity) and l (the
    /// launcher, another package).
    fn run(dir: &Path) {
        write(
            dir,
            "utg.js",
            r#"var utg =
{"app_package": "com.app", "time_spent": 12.5, "app_num_total_activities": 9, "nodes": [
 {"state_str": "a", "structure_str": "S1", "package": "com.app", "activity": ".Main"},
 {"state_str": "b", "structure_str": "S1", "package": "com.app", "activity": ".Main"},
 {"state_str": "l", "structure_str": "L", "package": "com.launcher", "activity": ".Home"}
]}"#,
        );
        write(
            dir,
            "states/state_2020-01-01_000003.json",
            r#"{"state_str": "c", "state_str_content_free": "S2", "foreground_activity": "com.app/com.app.Form", "views": []}"#,
        );
        for (i, (from, to)) in [("l", "a"), ("a", "b"), ("b", "a"), ("a", "c"), ("c", "z")]
            .iter()
            .enumerate()
        {
            let mut e = event(from, to);
            if i == 3 {
                e = e.replace("touch", "kill_app");
            }
            write(dir, &format!("events/event_2020-01-01_00000{i}.json"), &e);
        }
        write(dir, "events/event_2020-01-01_000009.json", "");
    }

    #[test]
    fn reach_counts_structures_activities_and_states_of_the_app_over_events() {
        let dir = tempfile::tempdir().unwrap();
        run(dir.path());
        let r = droidbot_run_reach(dir.path(), &[2, 4, 600, 1], None).unwrap();
        assert_eq!(r.package, "com.app");
        assert_eq!(r.events, 5, "the empty event file is not an event");
        assert_eq!(r.unknown_states, 1, "state z is nowhere");
        assert_eq!((r.states, r.structures, r.activities), (3, 2, 2));
        assert_eq!(r.seconds, Some(12.5));
        assert_eq!(r.total_activities, Some(9));
        assert_eq!(
            r.run_starts,
            vec![4],
            "a second run starts with its kill_app"
        );
        let p = |events, structures, activities| ReachPoint {
            events,
            structures,
            activities,
        };
        assert_eq!(
            r.curve,
            vec![p(1, 1, 1), p(2, 1, 1), p(4, 2, 2)],
            "a counter change is a new state, not a new structure; 600 is past the end"
        );
    }

    #[test]
    fn without_utg_the_states_folder_names_the_states_and_the_package_is_the_most_common() {
        let dir = tempfile::tempdir().unwrap();
        for (s, cf, act) in [
            ("a", "S1", "com.app/.Main"),
            ("b", "S2", "com.app/com.app.Main"),
            ("l", "L", "com.launcher/.Home"),
        ] {
            write(
                dir.path(),
                &format!("states/state_{s}.json"),
                &format!(
                    r#"{{"state_str": "{s}", "state_str_content_free": "{cf}", "foreground_activity": "{act}"}}"#
                ),
            );
        }
        write(dir.path(), "events/event_1.json", &event("l", "a"));
        write(dir.path(), "events/event_2.json", &event("a", "b"));
        let r = droidbot_run_reach(dir.path(), &REACH_MARKS, None).unwrap();
        assert_eq!(r.package, "com.app");
        assert_eq!(
            (r.structures, r.activities),
            (2, 1),
            ".Main and com.app.Main are one activity"
        );
        assert!(r.curve.is_empty(), "no mark within two events");
        let r = droidbot_run_reach(dir.path(), &[], Some("com.launcher")).unwrap();
        assert_eq!((r.package.as_str(), r.structures), ("com.launcher", 1));
    }

    #[test]
    fn bad_folders_and_records_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let e = droidbot_run_reach(&dir.path().join("absent"), &[], None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("absent: not a folder"), "{e}");
        let e = droidbot_run_reach(dir.path(), &[], None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no events/ folder"), "{e}");
        write(dir.path(), "events/event_1.json", &event("a", "b"));
        let e = droidbot_run_reach(dir.path(), &[], None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("neither utg.js nor states/"), "{e}");
        write(
            dir.path(),
            "utg.js",
            r#"var utg = {"nodes": [{"state_str": "a", "package": "p", "activity": ".A"}]}"#,
        );
        let e = droidbot_run_reach(dir.path(), &[], None)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("utg.js") && e.contains("nodes[0]: field `structure_str`"),
            "{e}"
        );
        write(dir.path(), "utg.js", "var utg = {\"nodes\": [");
        let e = droidbot_run_reach(dir.path(), &[], None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("utg.js") && e.contains("invalid JSON"), "{e}");
        write(dir.path(), "utg.js", r#"var utg = {"nodes": []}"#);
        write(dir.path(), "events/event_2.json", "{\"start_state\": ");
        let e = droidbot_run_reach(dir.path(), &[], None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("event_2.json") && e.contains("line 1"), "{e}");
    }

    /// The real runs of the fixtures (subsets: chosen states and events).
    #[test]
    fn real_droidbot_runs_of_the_fixtures() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/fixtures/droidbot");
        if !root.is_dir() {
            eprintln!("skipped: {} is absent", root.display());
            return;
        }
        let h = droidbot_run_reach(&root.join("habitica"), &REACH_MARKS, None).unwrap();
        assert_eq!(h.package, "com.habitrpg.android.habitica");
        // 99 logged events (one file is empty), two activities: the task list and the
        // task form; many states of the list (its streak counters change) are saved.
        assert_eq!(h.events, 99);
        assert_eq!(h.activities, 2, "{h:?}");
        assert!(h.states > h.structures, "{h:?}");
        let w = droidbot_run_reach(
            &root.join("wikipedia/Wikipedia/droidbot"),
            &REACH_MARKS,
            None,
        )
        .unwrap();
        assert_eq!(w.package, "org.wikipedia.dev");
        assert!(w.events > 0 && w.structures > 0, "{w:?}");
        assert!(
            w.unknown_states > 0,
            "a subset of the states is saved: {w:?}"
        );
    }
}
