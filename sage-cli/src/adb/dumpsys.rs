//! Parsers for what Android prints: the foreground activity from `dumpsys activity
//! activities` and `dumpsys window`, the screen size from `wm size`, and the result of
//! `am start`. They accept the layouts of Android 8 through 14 (captured samples are in
//! `sage-cli/tests/data/dumpsys/`, tested below).
//!
//! Where each field lives, by release (AOSP `dumpActivitiesLocked` /
//! `RootWindowContainer.dumpActivities` and `WindowManagerService.dumpWindowsNoHeader`):
//! - 8.x: `mResumedActivity: ActivityRecord{...}` under each stack, and
//!   `mFocusedActivity: ActivityRecord{...}` (8.0) at the end;
//! - 9-11: `mResumedActivity:` under the stack plus `ResumedActivity: ActivityRecord{...}`
//!   per display;
//! - 12-14: `topResumedActivity=ActivityRecord{...}` under the top task, `Resumed:` in
//!   the "Resumed activities in task display areas" list, and `ResumedActivity:`;
//! - `dumpsys window`: `mCurrentFocus=Window{hash u0 PKG/CLASS}` in every release,
//!   `mFocusedApp=AppWindowToken{... ActivityRecord{...}}` up to 10 and
//!   `mFocusedApp=ActivityRecord{...}` from 11.

/// A foreground activity: package and activity as the device printed them (the
/// activity may be short, `.Settings`, or fully qualified).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Foreground {
    /// Package name.
    pub package: String,
    /// Activity class, as printed.
    pub activity: String,
}

/// Extracts `PKG/ACT` from an `ActivityRecord{hash uN PKG/ACT tN}` or a
/// `Window{hash uN PKG/ACT}` text. `None` for system windows (`StatusBar`,
/// `InputMethod`, `PopupWindow:...`, ANR dialogs), which name no component.
fn component_in(text: &str) -> Option<Foreground> {
    let start = text
        .find("ActivityRecord{")
        .map(|i| i + "ActivityRecord{".len())
        .or_else(|| text.find("Window{").map(|i| i + "Window{".len()))?;
    let inner = &text[start..];
    let inner = &inner[..inner.find('}').unwrap_or(inner.len())];
    let mut tokens = inner.split_whitespace();
    let _hash = tokens.next()?;
    let user = tokens.next()?;
    if !(user.starts_with('u') && user[1..].bytes().all(|b| b.is_ascii_digit()) && user.len() > 1) {
        return None;
    }
    // The component is the next token; a title with spaces ("Application Not
    // Responding: com.x") has no '/' and is not a component.
    let comp = tokens.next()?;
    let (pkg, act) = comp.split_once('/')?;
    let valid_pkg = !pkg.is_empty()
        && pkg
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'.' || b == b'_');
    if !valid_pkg || act.is_empty() {
        return None;
    }
    Some(Foreground {
        package: pkg.to_string(),
        activity: act.to_string(),
    })
}

/// The value after `key` on the first line whose trimmed text starts with `key`.
fn first_value<'a>(text: &'a str, key: &str) -> Option<&'a str> {
    text.lines()
        .map(str::trim_start)
        .find_map(|l| l.strip_prefix(key))
}

/// The resumed (foreground) activity of display 0 from `dumpsys activity activities`.
pub fn parse_activities(text: &str) -> Option<Foreground> {
    // Most specific first: the top resumed activity (12+), then the per-stack resumed
    // activity (8-14), then the display summary (9+), the focus (8.0) last.
    for key in [
        "topResumedActivity=",
        "mResumedActivity:",
        "ResumedActivity:",
        "Resumed:",
        "mFocusedActivity:",
    ] {
        for line in text.lines().map(str::trim_start) {
            if let Some(v) = line.strip_prefix(key) {
                if let Some(fg) = component_in(v) {
                    return Some(fg);
                }
            }
        }
    }
    None
}

/// The packages of the foreground task's activities in `dumpsys activity activities`,
/// read as DroidBot's `Device.get_current_activity_stack` reads them: the top activity
/// is the first `Hist #N: ActivityRecord{... PKG/ACT tT}` record, and the foreground task
/// is the records of its task `T`. `None` when no record is listed.
pub fn top_task_packages(text: &str) -> Option<Vec<String>> {
    let records = text
        .lines()
        .map(str::trim_start)
        .filter(|l| l.starts_with("* Hist") || l.starts_with("Hist"))
        .filter_map(|l| {
            let fg = component_in(l)?;
            let inner = &l[l.find("ActivityRecord{")?..];
            let inner = &inner[..inner.find('}')?];
            let task = inner
                .split_whitespace()
                .rev()
                .find(|t| {
                    t.starts_with('t') && t.len() > 1 && t[1..].bytes().all(|b| b.is_ascii_digit())
                })?
                .to_string();
            Some((task, fg.package))
        })
        .collect::<Vec<_>>();
    let (top, _) = records.first()?;
    Some(
        records
            .iter()
            .filter(|(t, _)| t == top)
            .map(|(_, p)| p.clone())
            .collect(),
    )
}

/// The focused application from `dumpsys window` (`mCurrentFocus`, else `mFocusedApp`).
/// The current focus is the window that receives input, which names the right package
/// for dialogs that other apps show (permission prompts); when it is a system window
/// (the keyboard, the status bar) the focused app token is used.
pub fn parse_window(text: &str) -> Option<Foreground> {
    first_value(text, "mCurrentFocus=")
        .and_then(component_in)
        .or_else(|| first_value(text, "mFocusedApp=").and_then(component_in))
}

/// The screen size from `wm size` (`Physical size: 1080x2400`, and `Override size:`
/// when set, which wins).
pub fn parse_wm_size(text: &str) -> Option<(u32, u32)> {
    let parse = |v: &str| {
        let (w, h) = v.trim().split_once('x')?;
        Some((w.trim().parse().ok()?, h.trim().parse().ok()?))
    };
    first_value(text, "Override size:")
        .and_then(parse)
        .or_else(|| first_value(text, "Physical size:").and_then(parse))
}

/// What `am start` reported.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StartResult {
    /// The activity was started.
    Started,
    /// The old task was only brought to the front: the app was not restarted.
    BroughtToFront,
    /// `am start` failed; the device's message.
    Failed(String),
}

/// Reads the output of `am start`.
pub fn parse_am_start(text: &str) -> StartResult {
    // `Error type 3` comes before the line that explains it (`Error: ...`).
    let lines: Vec<&str> = text.lines().map(str::trim).collect();
    let explained = lines
        .iter()
        .find(|l| l.starts_with("Error:") || l.starts_with("Exception"));
    let any = lines
        .iter()
        .find(|l| l.starts_with("Error") || l.contains("Security exception"));
    if let Some(line) = explained.or(any) {
        return StartResult::Failed((*line).to_string());
    }
    if text.contains("current task has been brought to the front")
        || text.contains("intent has been delivered to currently running top-most instance")
    {
        return StartResult::BroughtToFront;
    }
    StartResult::Started
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(name: &str) -> String {
        let p = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/dumpsys/");
        std::fs::read_to_string(format!("{p}{name}")).unwrap_or_else(|e| panic!("{name}: {e}"))
    }

    #[allow(clippy::unnecessary_wraps)] // compared with parser results
    fn fg(p: &str, a: &str) -> Option<Foreground> {
        Some(Foreground {
            package: p.into(),
            activity: a.into(),
        })
    }

    #[test]
    fn activities_android_8_to_14() {
        let cases = [
            (
                "activities_android8.txt",
                "com.android.settings",
                ".SubSettings",
            ),
            (
                "activities_android9.txt",
                "com.android.deskclock",
                ".DeskClock",
            ),
            (
                "activities_android10.txt",
                "org.wikipedia",
                ".main.MainActivity",
            ),
            (
                "activities_android11.txt",
                "com.google.android.dialer",
                ".extensions.GoogleDialtactsActivity",
            ),
            (
                "activities_android12.txt",
                "com.android.settings",
                ".Settings$NetworkDashboardActivity",
            ),
            (
                "activities_android13.txt",
                "com.example.notes",
                ".ui.EditorActivity",
            ),
            (
                "activities_android14.txt",
                "com.google.android.apps.messaging",
                ".ui.ConversationListActivity",
            ),
        ];
        for (file, p, a) in cases {
            assert_eq!(parse_activities(&data(file)), fg(p, a), "{file}");
        }
    }

    #[test]
    fn the_foreground_task_is_the_top_records_task() {
        // Android 8: two activities of one task, the launcher's task below.
        assert_eq!(
            top_task_packages(&data("activities_android8.txt")),
            Some(vec!["com.android.settings".to_string(); 2])
        );
        // Android 14: the launcher's and Chrome's tasks are listed after the top one
        // and are not part of it.
        assert_eq!(
            top_task_packages(&data("activities_android14.txt")),
            Some(vec!["com.google.android.apps.messaging".to_string()])
        );
        // A store page over the app in a task of its own: the app is not in front.
        let two = "  * Task{a #18 type=standard A=10001:com.android.vending sz=1}\n    \
                   * Hist  #0: ActivityRecord{1 u0 com.android.vending/.AssetBrowserActivity t18}\n  \
                   * Task{b #17 type=standard A=10123:com.x sz=2}\n    \
                   * Hist  #1: ActivityRecord{2 u0 com.x/.DetailActivity t17}\n    \
                   * Hist  #0: ActivityRecord{3 u0 com.x/.MainActivity t17}\n";
        assert_eq!(
            top_task_packages(two),
            Some(vec!["com.android.vending".to_string()])
        );
        assert_eq!(top_task_packages("no records here"), None);
    }

    #[test]
    fn window_android_8_to_14() {
        let cases = [
            (
                "window_android8.txt",
                "com.android.settings",
                "com.android.settings.SubSettings",
            ),
            (
                "window_android10.txt",
                "org.wikipedia",
                "org.wikipedia.main.MainActivity",
            ),
            // The keyboard has focus: fall back to the focused app token.
            (
                "window_android12_ime.txt",
                "com.android.settings",
                ".Settings$NetworkDashboardActivity",
            ),
            (
                "window_android14.txt",
                "com.google.android.apps.messaging",
                "com.google.android.apps.messaging.ui.ConversationListActivity",
            ),
        ];
        for (file, p, a) in cases {
            assert_eq!(parse_window(&data(file)), fg(p, a), "{file}");
        }
        let anr = data("window_android13_anr.txt");
        // The ANR dialog names no component; the app token still does.
        assert_eq!(
            parse_window(&anr),
            fg("com.example.notes", ".ui.EditorActivity")
        );
    }

    #[test]
    fn no_foreground_in_system_windows() {
        assert_eq!(parse_activities(""), None);
        assert_eq!(
            parse_window("  mCurrentFocus=Window{1f u0 StatusBar}\n  mFocusedApp=null\n"),
            None
        );
        assert_eq!(parse_window("mCurrentFocus=null"), None);
        assert_eq!(component_in("Window{1f u0 PopupWindow:4a1b2c3}"), None);
        assert_eq!(component_in("ActivityRecord{1f u0 /x t1}"), None);
        assert_eq!(component_in("ActivityRecord{"), None);
    }

    #[test]
    fn wm_size_and_override() {
        assert_eq!(parse_wm_size(&data("wm_size.txt")), Some((1080, 2400)));
        assert_eq!(
            parse_wm_size(&data("wm_size_override.txt")),
            Some((720, 1600))
        );
        assert_eq!(parse_wm_size("Physical size: garbage"), None);
    }

    #[test]
    fn am_start_outcomes() {
        assert_eq!(
            parse_am_start(&data("am_start_ok.txt")),
            StartResult::Started
        );
        assert_eq!(
            parse_am_start(&data("am_start_brought_to_front.txt")),
            StartResult::BroughtToFront
        );
        assert!(
            matches!(parse_am_start(&data("am_start_error.txt")), StartResult::Failed(m) if m.contains("does not exist"))
        );
    }
}
