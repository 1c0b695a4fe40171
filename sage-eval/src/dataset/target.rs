//! Targets from the true trajectory: the tool call and the plain-word action of a step.

use sage_graph::{Action, Direction};

use crate::prompt::{clean_text, device_point_to_coords};
use crate::sample::ScreenRef;
use crate::tool::{CoordSystem, ToolAction};

/// The action of one step of a true trajectory, in device pixels.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum StepAction {
    /// An action of the workspace vocabulary (a graph edge's, or an imported one).
    Act(Action),
    /// Type text into the focused field (imported data that names no field).
    Type(String),
    /// The Enter key (imported data).
    Enter,
    /// Wait for the screen to change (imported data: AndroidControl's `wait`).
    Wait,
    /// End of the trajectory: `terminate` with `success` (or `failure` for imported
    /// episodes marked impossible).
    Stop {
        /// Whether the task was completed.
        success: bool,
    },
}

fn quoted(s: &str) -> String {
    format!("\"{}\"", clean_text(s.trim()))
}

fn direction_word(d: Option<Direction>) -> &'static str {
    match d {
        Some(Direction::Up) => "up",
        Some(Direction::Down) => "down",
        Some(Direction::Left) => "left",
        Some(Direction::Right) => "right",
        None => "",
    }
}

/// The action in plain words, e.g. `tap "Settings"`, `swipe up on "list"`,
/// `type "cats" into "Search"`, `press Back`, `open com.example`, `stop: the task is complete`.
pub fn action_text(a: &StepAction) -> String {
    match a {
        StepAction::Act(act) => match act {
            Action::Tap { target } => format!("tap {}", quoted(&target.label())),
            Action::LongPress { target } => format!("long press {}", quoted(&target.label())),
            Action::Swipe { target, .. } => {
                let dir = direction_word(act.direction());
                match target {
                    Some(t) => format!("swipe {dir} on {}", quoted(&t.label())),
                    None => format!("swipe {dir}"),
                }
            }
            Action::TypeText { target, text } => {
                format!("type {} into {}", quoted(text), quoted(&target.label()))
            }
            Action::Back => "press Back".into(),
            Action::Home => "press Home".into(),
            Action::Launch { package, .. } => format!("open {}", clean_text(package)),
        },
        StepAction::Type(text) => format!("type {}", quoted(text)),
        StepAction::Enter => "press Enter".into(),
        StepAction::Wait => "wait".into(),
        StepAction::Stop { success: true } => "stop: the task is complete".into(),
        StepAction::Stop { success: false } => "stop: the task cannot be completed".into(),
    }
}

/// The `mobile_use` tool call of a step, with coordinates mapped from device pixels to
/// `coords` of the exported screenshot.
pub fn tool_call(a: &StepAction, screen: &ScreenRef, coords: CoordSystem) -> ToolAction {
    let map = |x: i32, y: i32| device_point_to_coords(screen, coords, x, y);
    match a {
        StepAction::Act(act) => match act {
            Action::Tap { target } => {
                let c = target.bounds.center();
                ToolAction::Click {
                    coordinate: map(c.x, c.y),
                }
            }
            Action::LongPress { target } => {
                let c = target.bounds.center();
                ToolAction::LongPress {
                    coordinate: map(c.x, c.y),
                    time: None,
                }
            }
            Action::Swipe { from, to, .. } => ToolAction::Swipe {
                coordinate: map(from.x, from.y),
                coordinate2: map(to.x, to.y),
            },
            Action::TypeText { text, .. } => ToolAction::Type { text: text.clone() },
            Action::Back => ToolAction::SystemButton {
                button: "Back".into(),
            },
            Action::Home => ToolAction::SystemButton {
                button: "Home".into(),
            },
            Action::Launch { package, .. } => ToolAction::Open {
                text: package.clone(),
            },
        },
        StepAction::Type(text) => ToolAction::Type { text: text.clone() },
        StepAction::Enter => ToolAction::SystemButton {
            button: "Enter".into(),
        },
        StepAction::Wait => ToolAction::Wait { time: None },
        StepAction::Stop { success } => ToolAction::Terminate {
            status: if *success { "success" } else { "failure" }.into(),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sage_graph::{Bounds, ControlPathId, Point, Target};

    fn screen() -> ScreenRef {
        ScreenRef {
            xml: "x.xml".into(),
            image: None,
            width: 1080,
            height: 1920,
            device_width: 1080,
            device_height: 1920,
        }
    }

    fn target(label: &str) -> Target {
        Target {
            path: ControlPathId(1),
            class: "android.widget.Button".into(),
            resource_id: String::new(),
            text: label.into(),
            content_desc: String::new(),
            bounds: Bounds::new(100, 200, 300, 400),
        }
    }

    #[test]
    fn taps_click_the_centre() {
        let a = StepAction::Act(Action::Tap {
            target: target("OK"),
        });
        assert_eq!(action_text(&a), "tap \"OK\"");
        assert_eq!(
            tool_call(&a, &screen(), CoordSystem::Abs),
            ToolAction::Click {
                coordinate: [200, 300]
            }
        );
        assert_eq!(
            tool_call(&a, &screen(), CoordSystem::Rel1000),
            ToolAction::Click {
                coordinate: [185, 156]
            }
        );
    }

    #[test]
    fn other_actions() {
        let swipe = StepAction::Act(Action::Swipe {
            from: Point { x: 500, y: 1500 },
            to: Point { x: 500, y: 500 },
            target: None,
        });
        assert_eq!(action_text(&swipe), "swipe up");
        assert_eq!(
            tool_call(&swipe, &screen(), CoordSystem::Abs),
            ToolAction::Swipe {
                coordinate: [500, 1500],
                coordinate2: [500, 500]
            }
        );
        assert_eq!(
            tool_call(&StepAction::Act(Action::Back), &screen(), CoordSystem::Abs),
            ToolAction::SystemButton {
                button: "Back".into()
            }
        );
        assert_eq!(
            tool_call(
                &StepAction::Stop { success: true },
                &screen(),
                CoordSystem::Abs
            ),
            ToolAction::Terminate {
                status: "success".into()
            }
        );
        assert_eq!(
            action_text(&StepAction::Stop { success: true }),
            "stop: the task is complete"
        );
    }
}
