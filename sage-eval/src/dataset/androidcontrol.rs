//! Importer of AndroidControl episodes in the record form of the `smolagents/android-control`
//! conversion (one JSON object per episode: `episode_id`, `goal`, `screenshots_b64`,
//! `actions`, `step_instructions`), into the same step samples as [`super::import_aitz`].
//!
//! That form carries no accessibility tree: each screen is the screenshot alone (a
//! uiautomator root of the screenshot's size), and a tap's target is the point itself.
//! The screenshots are base64 images; they are decoded into a folder the caller gives, so
//! that the export copies (or resizes) them like any other screenshot.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use base64::Engine as _;
use sage_graph::{Action, Bounds, ControlPathId, Point, Screen, Target};
use serde::Deserialize;

use super::import::{ImportedEpisode, ImportedStep};
use super::target::StepAction;
use super::{DatasetResult, err, slug};

/// Largest decoded screenshot accepted (bytes).
const MAX_SCREENSHOT_BYTES: usize = 64 << 20;

/// One episode record (only the fields we use; others, such as `step_instructions`, are
/// ignored).
#[derive(Debug, Deserialize)]
struct AcRecord {
    episode_id: serde_json::Value,
    goal: String,
    screenshots_b64: Vec<String>,
    actions: Vec<RawAction>,
}

/// One action: `action_type` and the arguments it uses.
#[derive(Debug, Deserialize)]
struct RawAction {
    action_type: String,
    #[serde(default)]
    app_name: Option<String>,
    #[serde(default)]
    direction: Option<String>,
    #[serde(default)]
    text: Option<String>,
    #[serde(default)]
    x: Option<f64>,
    #[serde(default)]
    y: Option<f64>,
}

/// Imports the AndroidControl episodes of one file: a JSON object (one episode), a JSON
/// array of episodes, or JSON lines (one episode per line). Screenshots are decoded into
/// `image_dir` (created when missing) as `<episode>_<i>.<png|jpg|webp>`.
///
/// Actions (AndroidControl's action space): `click` and `long_press` at (`x`, `y`) in
/// screenshot pixels; `scroll` with `direction` the way the content moves (`down`
/// reveals what is below: the finger swipes up, as the fixture record's step instruction
/// "Swipe up to view schedules" for `scroll down` says), a swipe through the middle half
/// of the screen; `input_text` (`text`); `open_app` (`app_name`); `navigate_back`;
/// `navigate_home`; `wait`. An episode has one screenshot per action, plus the final
/// screen: with that last screenshot, its sample is the STOP (success: the episodes are
/// completed demonstrations); without it there is no STOP sample.
///
/// Every error names the file, the record (1-based position in the array or line; 1 for a
/// single object) and the field.
pub fn import_androidcontrol(path: &Path, image_dir: &Path) -> DatasetResult<Vec<ImportedEpisode>> {
    let text = sage_graph::safe_io::read_text_capped(path, 1 << 32, "AndroidControl episodes")
        .map_err(|e| err::io(path, sage_graph::safe_io::into_io_error(e)))?;
    let values: Vec<(usize, serde_json::Value)> = if path.extension().is_some_and(|e| e == "jsonl")
    {
        let mut out = Vec::new();
        for (i, line) in text.lines().enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let v =
                serde_json::from_str(line).map_err(|e| err::record(path, i + 1, e.to_string()))?;
            out.push((i + 1, v));
        }
        out
    } else {
        match serde_json::from_str(&text).map_err(|e| err::record(path, 0, e.to_string()))? {
            serde_json::Value::Array(items) => items
                .into_iter()
                .enumerate()
                .map(|(i, v)| (i + 1, v))
                .collect(),
            v => vec![(1, v)],
        }
    };
    if values.is_empty() {
        return Err(err::record(path, 0, "the file holds no episode"));
    }
    let mut episodes = Vec::with_capacity(values.len());
    for (n, v) in values {
        let ep: AcRecord =
            serde_json::from_value(v).map_err(|e| err::record(path, n, e.to_string()))?;
        episodes.push(episode(&ep, image_dir).map_err(|e| match e {
            Bad::Field(m) => err::record(path, n, m),
            Bad::Other(e) => e,
        })?);
    }
    Ok(episodes)
}

enum Bad {
    Field(String),
    Other(crate::error::EvalError),
}

fn episode(ep: &AcRecord, image_dir: &Path) -> Result<ImportedEpisode, Bad> {
    let id = match &ep.episode_id {
        serde_json::Value::String(s) => s.clone(),
        serde_json::Value::Number(n) => n.to_string(),
        other => {
            return Err(Bad::Field(format!(
                "field `episode_id`: {other} is neither a number nor a string"
            )));
        }
    };
    let (shots, actions) = (ep.screenshots_b64.len(), ep.actions.len());
    if actions == 0 {
        return Err(Bad::Field(
            "field `actions`: the episode has no action".into(),
        ));
    }
    if shots != actions && shots != actions + 1 {
        return Err(Bad::Field(format!(
            "field `screenshots_b64`: {shots} screenshots for {actions} actions \
             (one per action, plus optionally the final screen)"
        )));
    }
    std::fs::create_dir_all(image_dir).map_err(|e| Bad::Other(err::io(image_dir, e)))?;
    let stem = slug(&id);
    let mut steps = Vec::with_capacity(shots);
    for (i, b64) in ep.screenshots_b64.iter().enumerate() {
        let field = format!("screenshots_b64[{i}]");
        let (image, w, h) =
            decode_screenshot(b64, image_dir, &format!("{stem}_{i}")).map_err(|m| match m {
                Bad::Field(m) => Bad::Field(format!("field `{field}`: {m}")),
                other @ Bad::Other(_) => other,
            })?;
        let screen = Screen::parse(
            &format!(
                "<hierarchy rotation=\"0\"><node class=\"android.widget.FrameLayout\" \
                 package=\"\" bounds=\"[0,0][{w},{h}]\"/></hierarchy>"
            ),
            "<androidcontrol>",
        )
        .map_err(|e| Bad::Field(format!("field `{field}`: {e}")))?;
        let action = match ep.actions.get(i) {
            Some(a) => step_action(a, w, h)
                .map_err(|m| Bad::Field(format!("field `actions[{i}]`: {m}")))?,
            None => StepAction::Stop { success: true },
        };
        steps.push(ImportedStep {
            screen,
            image: Some(image),
            action,
        });
    }
    let app = ep
        .actions
        .iter()
        .find(|a| a.action_type == "open_app")
        .and_then(|a| a.app_name.as_deref())
        .map_or_else(|| "androidcontrol".to_string(), str::to_string);
    Ok(ImportedEpisode {
        task: format!("androidcontrol/{id}"),
        app,
        goal: ep.goal.clone(),
        steps,
    })
}

/// Decodes one screenshot into `dir/<name>.<ext>`; returns its path and size.
fn decode_screenshot(b64: &str, dir: &Path, name: &str) -> Result<(PathBuf, u32, u32), Bad> {
    let data = b64
        .trim()
        .split_once(";base64,")
        .map_or(b64.trim(), |(_, d)| d);
    if data.len() / 4 * 3 > MAX_SCREENSHOT_BYTES {
        return Err(Bad::Field(format!(
            "{} bytes of base64, more than the {} MiB a screenshot may have",
            data.len(),
            MAX_SCREENSHOT_BYTES >> 20
        )));
    }
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(data)
        .map_err(|e| {
            let head: String = data.chars().take(40).collect();
            Bad::Field(format!("not base64 ({e}); it starts {head:?}"))
        })?;
    let reader = image::ImageReader::new(std::io::Cursor::new(&bytes[..]))
        .with_guessed_format()
        .map_err(|e| Bad::Field(format!("not an image: {e}")))?;
    let ext = match reader.format() {
        Some(image::ImageFormat::Png) => "png",
        Some(image::ImageFormat::Jpeg) => "jpg",
        Some(image::ImageFormat::WebP) => "webp",
        _ => return Err(Bad::Field("not a PNG, JPEG or WebP image".into())),
    };
    let (w, h) = reader
        .into_dimensions()
        .map_err(|e| Bad::Field(format!("not a readable image: {e}")))?;
    if w == 0 || h == 0 {
        return Err(Bad::Field(format!("the image is {w}x{h}")));
    }
    let path = dir.join(format!("{name}.{ext}"));
    let mut f = std::fs::File::create(&path).map_err(|e| Bad::Other(err::io(&path, e)))?;
    f.write_all(&bytes)
        .map_err(|e| Bad::Other(err::io(&path, e)))?;
    Ok((path, w, h))
}

/// One AndroidControl action as a step action, on a `w` x `h` screenshot.
fn step_action(act: &RawAction, width: u32, height: u32) -> Result<StepAction, String> {
    let point = || -> Result<Point, String> {
        let (Some(x), Some(y)) = (act.x, act.y) else {
            return Err(format!("`{}` needs `x` and `y`", act.action_type));
        };
        if !(x.is_finite() && y.is_finite())
            || x < 0.0
            || y < 0.0
            || x > f64::from(width)
            || y > f64::from(height)
        {
            return Err(format!(
                "`{}` at ({x}, {y}) lies outside the {width}x{height} screenshot",
                act.action_type
            ));
        }
        // In bounds: the cast cannot overflow.
        Ok(Point {
            x: (x.round() as i32).min(width as i32 - 1),
            y: (y.round() as i32).min(height as i32 - 1),
        })
    };
    let text = |field: &str, v: &Option<String>| -> Result<String, String> {
        v.clone()
            .filter(|s| !s.trim().is_empty())
            .ok_or_else(|| format!("`{}` needs `{field}`", act.action_type))
    };
    Ok(match act.action_type.as_str() {
        "click" => StepAction::Act(Action::Tap {
            target: point_target(point()?),
        }),
        "long_press" => StepAction::Act(Action::LongPress {
            target: point_target(point()?),
        }),
        "scroll" => {
            let (w, h) = (width as i32, height as i32);
            let (mid_x, mid_y) = (w / 2, h / 2);
            let (from, to) = match text("direction", &act.direction)?.as_str() {
                "down" => ((mid_x, h * 3 / 4), (mid_x, h / 4)),
                "up" => ((mid_x, h / 4), (mid_x, h * 3 / 4)),
                "right" => ((w * 3 / 4, mid_y), (w / 4, mid_y)),
                "left" => ((w / 4, mid_y), (w * 3 / 4, mid_y)),
                other => {
                    return Err(format!(
                        "`scroll` direction {other:?} is not up, down, left or right"
                    ));
                }
            };
            StepAction::Act(Action::Swipe {
                from: Point {
                    x: from.0,
                    y: from.1,
                },
                to: Point { x: to.0, y: to.1 },
                target: None,
            })
        }
        "input_text" => StepAction::Type(text("text", &act.text)?),
        "open_app" => StepAction::Act(Action::Launch {
            package: text("app_name", &act.app_name)?,
            activity: None,
        }),
        "navigate_back" => StepAction::Act(Action::Back),
        "navigate_home" => StepAction::Act(Action::Home),
        "wait" => StepAction::Wait,
        other => return Err(format!("unknown `action_type` {other:?}")),
    })
}

/// A one-pixel target at `p` (the record names no element).
fn point_target(p: Point) -> Target {
    Target {
        path: ControlPathId(0),
        class: String::new(),
        resource_id: String::new(),
        text: String::new(),
        content_desc: String::new(),
        bounds: Bounds::new(p.x, p.y, p.x + 1, p.y + 1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png_b64(w: u32, h: u32) -> String {
        let img = image::RgbImage::new(w, h);
        let mut png = std::io::Cursor::new(Vec::new());
        img.write_to(&mut png, image::ImageFormat::Png).unwrap();
        base64::engine::general_purpose::STANDARD.encode(png.get_ref())
    }

    #[test]
    fn inline_record_becomes_steps_with_a_stop() {
        let dir = tempfile::tempdir().unwrap();
        let shot = png_b64(108, 240);
        let record = serde_json::json!({
            "episode_id": 7,
            "goal": "Open the cruise app and scroll",
            "screenshots_b64": [shot, shot, format!("data:image/png;base64,{shot}"), shot, shot],
            "actions": [
                {"action_type": "open_app", "app_name": "CruiseDeals"},
                {"action_type": "click", "x": 31.0, "y": 70.6},
                {"action_type": "scroll", "direction": "down"},
                {"action_type": "input_text", "text": "New York"}
            ],
            "step_instructions": ["a", "b", "c", "d"]
        });
        let file = dir.path().join("ep.json");
        std::fs::write(&file, record.to_string()).unwrap();
        let eps = import_androidcontrol(&file, &dir.path().join("img")).unwrap();
        assert_eq!(eps.len(), 1);
        let ep = &eps[0];
        assert_eq!(ep.task, "androidcontrol/7");
        assert_eq!(ep.app, "CruiseDeals");
        assert_eq!(ep.steps.len(), 5);
        assert!(
            matches!(&ep.steps[0].action, StepAction::Act(Action::Launch { package, .. }) if package == "CruiseDeals")
        );
        match &ep.steps[1].action {
            StepAction::Act(Action::Tap { target }) => {
                assert_eq!((target.bounds.left, target.bounds.top), (31, 71));
            }
            other => panic!("{other:?}"),
        }
        // scroll down: the finger moves up.
        match &ep.steps[2].action {
            StepAction::Act(Action::Swipe { from, to, .. }) => assert!(to.y < from.y),
            other => panic!("{other:?}"),
        }
        assert_eq!(ep.steps[3].action, StepAction::Type("New York".into()));
        assert_eq!(ep.steps[4].action, StepAction::Stop { success: true });
        let img = ep.steps[4].image.as_ref().unwrap();
        assert_eq!(image::image_dimensions(img).unwrap(), (108, 240));
        assert_eq!(
            ep.steps[0].screen.nodes[0].bounds,
            Bounds::new(0, 0, 108, 240)
        );
    }

    #[test]
    fn bad_inputs_name_file_record_and_field() {
        let dir = tempfile::tempdir().unwrap();
        let shot = png_b64(10, 20);
        let cases = [
            (
                serde_json::json!({"episode_id": 1, "goal": "g", "screenshots_b64": [shot],
                    "actions": [{"action_type": "click", "x": 50.0, "y": 1.0}]}),
                "field `actions[0]`: `click` at (50, 1) lies outside the 10x20 screenshot",
            ),
            (
                serde_json::json!({"episode_id": 1, "goal": "g", "screenshots_b64": ["<omitted>"],
                    "actions": [{"action_type": "navigate_back"}]}),
                "field `screenshots_b64[0]`: not base64",
            ),
            (
                serde_json::json!({"episode_id": 1, "goal": "g", "screenshots_b64": [shot],
                    "actions": [{"action_type": "fly"}]}),
                "field `actions[0]`: unknown `action_type` \"fly\"",
            ),
            (
                serde_json::json!({"episode_id": 1, "goal": "g", "screenshots_b64": [shot],
                    "actions": [{"action_type": "wait"}, {"action_type": "wait"}, {"action_type": "wait"}]}),
                "field `screenshots_b64`: 1 screenshots for 3 actions",
            ),
            (
                serde_json::json!({"episode_id": 1, "screenshots_b64": [shot], "actions": []}),
                "missing field `goal`",
            ),
        ];
        for (i, (rec, want)) in cases.iter().enumerate() {
            let file = dir.path().join(format!("bad{i}.jsonl"));
            let good = serde_json::json!({"episode_id": 0, "goal": "g", "screenshots_b64": [shot],
                "actions": [{"action_type": "navigate_home"}]});
            std::fs::write(&file, format!("{good}\n{rec}\n")).unwrap();
            let e = import_androidcontrol(&file, &dir.path().join("img"))
                .unwrap_err()
                .to_string();
            assert!(e.contains(&format!("bad{i}.jsonl")), "{e}");
            assert!(e.contains(": line 2: "), "record number in {e}");
            assert!(e.contains(want), "{e} lacks {want}");
        }
    }
}
