//! The one prompt builder: the messages a model sees, identical at export (training and
//! test files) and at evaluation time (reference and VLM agents call the same functions).
//!
//! A prompt is a system message (the `mobile_use` tool and the answer form of the
//! [`PromptVariant`]) and a user message (`<image>` placeholder when there is a
//! screenshot, the goal, the coordinate convention, the screen's elements, the action
//! history and, except for [`PromptVariant::Direct`], the attached prior). The target
//! answer is written by [`render_response`] in the form the system message asks for.

use std::fmt::Write as _;
use std::path::Path;

use sage_graph::Screen;
use sage_perturb::Reliability;
use serde::{Deserialize, Serialize};

use crate::dataset::{DatasetResult, err};
use crate::sample::{ModelInput, ScreenRef};
use crate::tool::{CoordSystem, ToolAction};

/// The image placeholder of LLaMA-Factory and ms-swift: one per image, in order.
pub const IMAGE_PLACEHOLDER: &str = "<image>";

/// Most screen elements listed in a prompt; the rest are summarised as a count.
pub const MAX_SCREEN_ELEMENTS: usize = 80;

/// The four prompt variants of the method's ablation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PromptVariant {
    /// No prior, no reasoning: `Action` and tool call only.
    Direct,
    /// The prior is shown; answer without a Thought.
    NoCot,
    /// The prior is shown; Thought (the three checks), explicit Decision (label and
    /// trusted step indices), Action, tool call.
    #[default]
    FullCot,
    /// Full-CoT without the explicit Decision (no label, no trusted indices).
    PartCot,
}

impl PromptVariant {
    /// All four, in the order direct, nocot, fullcot, partcot.
    pub const ALL: [PromptVariant; 4] = [
        PromptVariant::Direct,
        PromptVariant::NoCot,
        PromptVariant::FullCot,
        PromptVariant::PartCot,
    ];

    /// The command-line and file name: `direct`, `nocot`, `fullcot`, `partcot`.
    pub fn as_str(self) -> &'static str {
        match self {
            PromptVariant::Direct => "direct",
            PromptVariant::NoCot => "nocot",
            PromptVariant::FullCot => "fullcot",
            PromptVariant::PartCot => "partcot",
        }
    }

    /// Parses [`PromptVariant::as_str`]'s names (also `no_cot`, `full_cot`, `part_cot`).
    pub fn parse(s: &str) -> Option<Self> {
        match s
            .trim()
            .to_ascii_lowercase()
            .replace(['_', '-'], "")
            .as_str()
        {
            "direct" => Some(PromptVariant::Direct),
            "nocot" => Some(PromptVariant::NoCot),
            "fullcot" => Some(PromptVariant::FullCot),
            "partcot" => Some(PromptVariant::PartCot),
            _ => None,
        }
    }

    /// Whether the prior is shown to the model.
    pub fn shows_prior(self) -> bool {
        !matches!(self, PromptVariant::Direct)
    }

    /// Whether the answer starts with a Thought.
    pub fn has_thought(self) -> bool {
        matches!(self, PromptVariant::FullCot | PromptVariant::PartCot)
    }

    /// Whether the answer states the reliability label and trusted step indices.
    pub fn has_decision(self) -> bool {
        matches!(self, PromptVariant::FullCot)
    }
}

/// One chat message, `{"role": ..., "content": ...}` as LLaMA-Factory (OpenAI-style
/// `messages`) and ms-swift read it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChatMessage {
    /// `system`, `user` or `assistant`.
    pub role: String,
    /// The text; images appear as [`IMAGE_PLACEHOLDER`]s.
    pub content: String,
}

/// A built prompt: the messages and the images their placeholders stand for, in order.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Prompt {
    /// System then user message.
    pub messages: Vec<ChatMessage>,
    /// Image paths (relative to the dataset folder), one per placeholder.
    pub images: Vec<String>,
}

/// The parts of a target answer; see [`render_response`].
#[derive(Clone, Copy, Debug)]
pub struct Response<'a> {
    /// The Thought (used by Full-CoT and Part-CoT only).
    pub thought: Option<&'a str>,
    /// The reliability label r* of the attached prior (Full-CoT only; `None` without prior).
    pub label: Option<Reliability>,
    /// Trusted step indices of the attached prior (Full-CoT only).
    pub trusted: &'a [usize],
    /// The action in plain words.
    pub action_text: &'a str,
    /// The tool call.
    pub tool: &'a ToolAction,
}

const TOOL_DOC: &str = "You are a GUI agent operating an Android phone. At each step you see the current screen \
and choose the next action towards the user's goal.\n\
You act by calling the function mobile_use exactly once, wrapped in tags:\n\
<tool_call>\n{\"name\": \"mobile_use\", \"arguments\": {\"action\": \"click\", \"coordinate\": [x, y]}}\n</tool_call>\n\
Actions (arguments):\n\
- click: tap at \"coordinate\" [x, y]\n\
- long_press: press at \"coordinate\" [x, y], optional \"time\" in seconds\n\
- swipe: from \"coordinate\" [x, y] to \"coordinate2\" [x2, y2]\n\
- type: type \"text\" into the focused field\n\
- system_button: press \"button\": \"Back\", \"Home\", \"Menu\" or \"Enter\"\n\
- open: open the app named \"text\"\n\
- wait: wait \"time\" seconds\n\
- terminate: end the task with \"status\": \"success\" or \"failure\"\n\
Coordinates follow the convention stated in the user message.\n";

const PRIOR_DOC: &str = "A prior may be given: a trajectory recorded earlier for a similar goal. It can be \
correct, reworded, missing steps, shifted to another path, padded with irrelevant operations, or \
recorded for another goal.\n";

const CHECKS_DOC: &str = "Before acting, check the prior three ways: (1) goal consistency: does it serve \
this goal? (2) history consistency: are the actions so far a prefix of its steps? (3) UI grounding: \
is its next step possible on this screen?\n";

/// The system message of `variant` (it does not depend on the sample).
pub fn system_prompt(variant: PromptVariant) -> String {
    let mut s = String::with_capacity(TOOL_DOC.len() + 600);
    s.push_str(TOOL_DOC);
    match variant {
        PromptVariant::Direct => {
            s.push_str("Answer in this form:\nAction: <the action in plain words>\n<tool_call>...</tool_call>");
        }
        PromptVariant::NoCot => {
            s.push_str(PRIOR_DOC);
            s.push_str(
                "Use it only as far as it is reliable. Answer in this form, without explanation:\n\
                 Action: <the action in plain words>\n<tool_call>...</tool_call>",
            );
        }
        PromptVariant::FullCot => {
            s.push_str(PRIOR_DOC);
            s.push_str(CHECKS_DOC);
            s.push_str(
                "Then decide: FOLLOW the prior, trust only some steps (PARTIAL), or IGNORE it. \
                 Answer in this form:\nThought: <the three checks>\n\
                 Decision: FOLLOW|PARTIAL|IGNORE; trusted steps: [i, j, ...]\n\
                 Action: <the action in plain words>\n<tool_call>...</tool_call>",
            );
        }
        PromptVariant::PartCot => {
            s.push_str(PRIOR_DOC);
            s.push_str(CHECKS_DOC);
            s.push_str(
                "Answer in this form:\nThought: <the three checks>\n\
                 Action: <the action in plain words>\n<tool_call>...</tool_call>",
            );
        }
    }
    s
}

/// The sentence that states the coordinate convention for a `width` x `height` screenshot.
pub fn coordinate_statement(coords: CoordSystem, width: u32, height: u32) -> String {
    match coords {
        CoordSystem::Abs => format!(
            "Coordinates are absolute pixels of the {width}x{height} screenshot, origin at the top-left."
        ),
        CoordSystem::Rel999 => {
            "Coordinates are relative: x and y run from 0 (left, top) to 999 (right, bottom), \
             whatever the screenshot size."
                .to_string()
        }
        CoordSystem::Rel1000 => {
            "Coordinates are relative: x and y run from 0 (left, top) to 1000 (right, bottom), \
             whatever the screenshot size."
                .to_string()
        }
    }
}

/// Maps a point in device pixels (the XML's bounds) to `coords` for the exported
/// screenshot of `screen` (rescaled when the screenshot was resized).
pub fn device_point_to_coords(screen: &ScreenRef, coords: CoordSystem, x: i32, y: i32) -> [i32; 2] {
    let (ix, iy) = device_to_image(screen, x, y);
    if coords == CoordSystem::Abs {
        // Absolute targets name a pixel of the image: an element partly off screen (or
        // a point on the right or bottom edge) is clamped to the last row and column.
        let inside = |v: i32, size: u32| {
            if size == 0 {
                v
            } else {
                v.clamp(0, (size - 1).min(i32::MAX as u32) as i32)
            }
        };
        return [inside(ix, screen.width), inside(iy, screen.height)];
    }
    coords.from_pixels(ix, iy, screen.width, screen.height)
}

/// Device pixels to pixels of the exported screenshot.
fn device_to_image(screen: &ScreenRef, x: i32, y: i32) -> (i32, i32) {
    let scale = |v: i32, img: u32, dev: u32| -> i32 {
        if dev == 0 || img == dev {
            v
        } else {
            (f64::from(v) * f64::from(img) / f64::from(dev)).round() as i32
        }
    };
    (
        scale(x, screen.width, screen.device_width),
        scale(y, screen.height, screen.device_height),
    )
}

/// Removes media placeholders and line breaks from text taken from outside (goals,
/// labels, prior steps), so that the placeholder count always equals the image count.
pub fn clean_text(s: &str) -> String {
    strip_placeholders(&s.replace(['\n', '\r', '\t'], " ")).into_owned()
}

/// Defuses media placeholders (`<image>` becomes `< image >`, same for `<video>` and
/// `<audio>`) in multi-line text such as a screen digest; line breaks are kept.
pub fn strip_placeholders(s: &str) -> std::borrow::Cow<'_, str> {
    const TAGS: [(&str, &str); 3] = [
        ("<image>", "< image >"),
        ("<video>", "< video >"),
        ("<audio>", "< audio >"),
    ];
    if !TAGS.iter().any(|(t, _)| s.contains(t)) {
        return std::borrow::Cow::Borrowed(s);
    }
    let mut out = s.to_string();
    for (tag, safe) in TAGS {
        out = out.replace(tag, safe);
    }
    std::borrow::Cow::Owned(out)
}

fn short(s: &str, max: usize) -> String {
    let s = clean_text(s.trim());
    if s.chars().count() <= max {
        s
    } else {
        let mut t: String = s.chars().take(max).collect();
        t.push_str("...");
        t
    }
}

/// The screen's elements as the prompt lists them: one line per visible element that
/// can be acted on or carries text, with its centre in `coords`, at most
/// [`MAX_SCREEN_ELEMENTS`] lines.
///
/// # Complexity
/// O(n) in the number of nodes.
pub fn screen_digest(screen: &Screen, screen_ref: &ScreenRef, coords: CoordSystem) -> String {
    let mut out = String::new();
    let mut listed = 0usize;
    let mut more = 0usize;
    for n in &screen.nodes {
        let f = &n.flags;
        let editable = n.class.ends_with("EditText");
        let actionable = f.clickable || f.long_clickable || f.scrollable || f.checkable || editable;
        let has_text = !n.text.trim().is_empty() || !n.content_desc.trim().is_empty();
        if n.bounds.area() <= 0 || f.visible_to_user == Some(false) || !(actionable || has_text) {
            continue;
        }
        if listed == MAX_SCREEN_ELEMENTS {
            more += 1;
            continue;
        }
        let c = n.bounds.center();
        let p = device_point_to_coords(screen_ref, coords, c.x, c.y);
        let class = n.class.rsplit('.').next().unwrap_or(&n.class);
        let _ = write!(
            out,
            "[{listed}] {} \"{}\" at ({}, {})",
            class,
            short(&n.label(), 60),
            p[0],
            p[1]
        );
        for (on, name) in [
            (f.clickable, "clickable"),
            (f.long_clickable, "long-clickable"),
            (f.scrollable, "scrollable"),
            (editable, "editable"),
            (f.checkable && f.checked, "checked"),
            (f.selected, "selected"),
        ] {
            if on {
                out.push(' ');
                out.push_str(name);
            }
        }
        out.push('\n');
        listed += 1;
    }
    if more > 0 {
        let _ = writeln!(out, "... and {more} more elements");
    }
    if listed == 0 {
        out.push_str("(no listed elements)\n");
    }
    out
}

/// Reads the sample's screen XML (relative to `dataset_dir`) and builds its
/// [`screen_digest`]: what an evaluator calls to rebuild a test prompt exactly.
pub fn screen_digest_from_file(dataset_dir: &Path, input: &ModelInput) -> DatasetResult<String> {
    let path = crate::dataset::resolve_inside(dataset_dir, &input.screen.xml)?;
    let bytes = crate::dataset::read_inside(
        dataset_dir,
        &input.screen.xml,
        sage_graph::ParseLimits::default().max_bytes as u64,
        "screen XML",
    )?;
    let text = String::from_utf8_lossy(&bytes);
    let screen = Screen::parse(&text, &path.display().to_string())
        .map_err(|e| err::record(&path, 1, format!("screen XML: {e}")))?;
    Ok(screen_digest(&screen, &input.screen, input.coords))
}

/// Builds the system and user messages for `input` under `variant`. `digest` is the
/// screen's element list ([`screen_digest`]); pass the same value at export and at
/// evaluation (datasets always pass it).
pub fn build_prompt(input: &ModelInput, variant: PromptVariant, digest: Option<&str>) -> Prompt {
    let mut user = String::with_capacity(256 + digest.map_or(0, str::len));
    let mut images = Vec::new();
    if let Some(img) = &input.screen.image {
        user.push_str(IMAGE_PLACEHOLDER);
        user.push('\n');
        images.push(img.clone());
    }
    let _ = writeln!(user, "Goal: {}", clean_text(&input.goal));
    user.push_str(&coordinate_statement(
        input.coords,
        input.screen.width,
        input.screen.height,
    ));
    user.push('\n');
    if let Some(d) = digest {
        user.push_str("Screen elements:\n");
        user.push_str(&strip_placeholders(d));
    }
    user.push_str("Previous actions:");
    if input.history.is_empty() {
        user.push_str(" none\n");
    } else {
        user.push('\n');
        for (i, h) in input.history.iter().enumerate() {
            let _ = writeln!(user, "{}. {}", i + 1, clean_text(h));
        }
    }
    if variant.shows_prior() {
        match &input.prior {
            Some(p) => {
                let _ = writeln!(
                    user,
                    "Prior (recorded for the goal \"{}\"):",
                    clean_text(&p.goal)
                );
                for (i, s) in p.steps.iter().enumerate() {
                    let _ = writeln!(user, "Step {i}: {}", clean_text(s));
                }
            }
            None => user.push_str("Prior: none\n"),
        }
    }
    user.push_str("What is the next action?");
    Prompt {
        messages: vec![
            ChatMessage {
                role: "system".into(),
                content: system_prompt(variant),
            },
            ChatMessage {
                role: "user".into(),
                content: user,
            },
        ],
        images,
    }
}

/// The tool call as Qwen's `mobile_use` answers it:
/// `<tool_call>\n{"name": "mobile_use", "arguments": {...}}\n</tool_call>`.
pub fn render_tool_call(tool: &ToolAction) -> String {
    // Serialising a plain enum of strings and integers cannot fail.
    let args = serde_json::to_string(tool).unwrap_or_default();
    format!("<tool_call>\n{{\"name\": \"mobile_use\", \"arguments\": {args}}}\n</tool_call>")
}

/// Qwen's published `mobile_use` function, as qwen-agent's `NousFnCallPrompt` lists it
/// inside `<tools>` (`json.dumps({"type": "function", "function": tool.function},
/// ensure_ascii=False)` of `MobileUse` in QwenLM/Qwen2.5-VL
/// `cookbooks/utils/agent_function_call.py` at f0af299), with `{width}` and `{height}`
/// standing for the screenshot's size (the cookbook writes the smart-resized size).
const QWEN_MOBILE_USE: &str = r#"{"type": "function", "function": {"name": "mobile_use", "description": "Use a touchscreen to interact with a mobile device, and take screenshots.\n* This is an interface to a mobile device with touchscreen. You can perform actions like clicking, typing, swiping, etc.\n* Some applications may take time to start or process actions, so you may need to wait and take successive screenshots to see the results of your actions.\n* The screen's resolution is {width}x{height}.\n* Make sure to click any buttons, links, icons, etc with the cursor tip in the center of the element. Don't click boxes on their edges unless asked.", "parameters": {"properties": {"action": {"description": "The action to perform. The available actions are:\n* `key`: Perform a key event on the mobile device.\n    - This supports adb's `keyevent` syntax.\n    - Examples: \"volume_up\", \"volume_down\", \"power\", \"camera\", \"clear\".\n* `click`: Click the point on the screen with coordinate (x, y).\n* `long_press`: Press the point on the screen with coordinate (x, y) for specified seconds.\n* `swipe`: Swipe from the starting point with coordinate (x, y) to the end point with coordinates2 (x2, y2).\n* `type`: Input the specified text into the activated input box.\n* `system_button`: Press the system button.\n* `open`: Open an app on the device.\n* `wait`: Wait specified seconds for the change to happen.\n* `terminate`: Terminate the current task and report its completion status.", "enum": ["key", "click", "long_press", "swipe", "type", "system_button", "open", "wait", "terminate"], "type": "string"}, "coordinate": {"description": "(x, y): The x (pixels from the left edge) and y (pixels from the top edge) coordinates to move the mouse to. Required only by `action=click`, `action=long_press`, and `action=swipe`.", "type": "array"}, "coordinate2": {"description": "(x, y): The x (pixels from the left edge) and y (pixels from the top edge) coordinates to move the mouse to. Required only by `action=swipe`.", "type": "array"}, "text": {"description": "Required only by `action=key`, `action=type`, and `action=open`.", "type": "string"}, "time": {"description": "The seconds to wait. Required only by `action=long_press` and `action=wait`.", "type": "number"}, "button": {"description": "Back means returning to the previous interface, Home means returning to the desktop, Menu means opening the application background menu, and Enter means pressing the enter. Required only by `action=system_button`", "enum": ["Back", "Home", "Menu", "Enter"], "type": "string"}, "status": {"description": "The status of the task. Required only by `action=terminate`.", "type": "string", "enum": ["success", "failure"]}}, "required": ["action"], "type": "object"}}}"#;

/// qwen-agent's `FN_CALL_TEMPLATE` (QwenLM/Qwen-Agent
/// `qwen_agent/llm/fncall_prompts/nous_fncall_prompt.py` at 31a4d36) around the tool list.
const QWEN_FN_CALL_HEAD: &str = "# Tools\n\nYou may call one or more functions to assist with the user query.\n\n\
You are provided with function signatures within <tools></tools> XML tags:\n<tools>\n";
const QWEN_FN_CALL_TAIL: &str = "\n</tools>\n\nFor each function call, return a json object with function name \
and arguments within <tool_call></tool_call> XML tags:\n<tool_call>\n\
{\"name\": <function-name>, \"arguments\": <args-json-object>}\n</tool_call>";

/// The `mobile_use` function entry of Qwen's tool list for a `width` x `height` screen.
pub fn qwen_mobile_use_function(width: u32, height: u32) -> String {
    QWEN_MOBILE_USE
        .replace("{width}", &width.to_string())
        .replace("{height}", &height.to_string())
}

/// The system message of `variant` in Qwen's published function-call form: the task
/// instructions of [`system_prompt`] without its prose tool description, then, as
/// `NousFnCallPrompt.preprocess_fncall_messages` appends it to a system message, two line
/// breaks and the `# Tools` block with the `mobile_use` function for a `width` x `height`
/// screen.
pub fn qwen_system_prompt(variant: PromptVariant, width: u32, height: u32) -> String {
    let mut s = framework_system_prompt(variant);
    s.reserve(QWEN_MOBILE_USE.len() + 400);
    s.push_str("\n\n");
    s.push_str(QWEN_FN_CALL_HEAD);
    s.push_str(&qwen_mobile_use_function(width, height));
    s.push_str(QWEN_FN_CALL_TAIL);
    s
}

/// The system message of `variant` for `--tool-format framework`: [`qwen_system_prompt`]
/// without its `# Tools` block, which the framework's template appends from the record's
/// `tools` column (LLaMA-Factory's `QWEN_TOOL_PROMPT`, ms-swift's hermes agent template,
/// both with the two line breaks qwen-agent puts before it).
pub fn framework_system_prompt(variant: PromptVariant) -> String {
    let text = system_prompt(variant);
    let instructions = text.strip_prefix(TOOL_DOC).unwrap_or(&text);
    let mut s = String::with_capacity(instructions.len() + 200);
    s.push_str(
        "You are a GUI agent operating an Android phone. At each step you see the current \
         screen and choose the next action towards the user's goal, by calling mobile_use \
         once.\n",
    );
    s.push_str(instructions);
    s
}

/// The `tools` column of `--tool-format framework`: a JSON list holding Qwen's
/// `mobile_use` function for a `width` x `height` screen, as a string (LLaMA-Factory's
/// `ToolFormatter` parses the column with `json.loads`; ms-swift accepts a string too).
pub fn framework_tools(width: u32, height: u32) -> String {
    format!("[{}]", qwen_mobile_use_function(width, height))
}

/// The call of `tool` as the JSON object of a `tool_call` turn (ms-swift), as Python's
/// `json.dumps` writes it: `{"name": "mobile_use", "arguments": {...}}`.
pub fn tool_call_json(tool: &ToolAction) -> String {
    #[derive(Serialize)]
    struct Call<'a> {
        name: &'static str,
        arguments: &'a ToolAction,
    }
    python_json(&Call {
        name: "mobile_use",
        arguments: tool,
    })
}

/// serde_json formatting with Python `json.dumps`' default separators (`", "`, `": "`).
struct PythonJson;

/// The separator Python writes before every element but the first.
fn python_separator<W: ?Sized + std::io::Write>(
    writer: &mut W,
    first: bool,
) -> std::io::Result<()> {
    if first {
        Ok(())
    } else {
        writer.write_all(b", ")
    }
}

impl serde_json::ser::Formatter for PythonJson {
    fn begin_array_value<W: ?Sized + std::io::Write>(
        &mut self,
        writer: &mut W,
        first: bool,
    ) -> std::io::Result<()> {
        python_separator(writer, first)
    }

    fn begin_object_key<W: ?Sized + std::io::Write>(
        &mut self,
        writer: &mut W,
        first: bool,
    ) -> std::io::Result<()> {
        python_separator(writer, first)
    }

    fn begin_object_value<W: ?Sized + std::io::Write>(
        &mut self,
        writer: &mut W,
    ) -> std::io::Result<()> {
        writer.write_all(b": ")
    }
}

/// `value` as Python's `json.dumps(value, ensure_ascii=False)` writes it (fields in
/// declaration order; serde_json and Python escape the same characters).
pub fn python_json<T: Serialize>(value: &T) -> String {
    let mut out = Vec::with_capacity(128);
    let mut ser = serde_json::Serializer::with_formatter(&mut out, PythonJson);
    // Serialising plain data (strings, integers, enums) into memory cannot fail.
    let _ = value.serialize(&mut ser);
    String::from_utf8(out).unwrap_or_default()
}

/// The tool call exactly as Qwen2.5-VL's mobile agent answers it (qwen-agent's
/// `json.dumps({"name": ..., "arguments": ...}, ensure_ascii=False)` inside
/// `<tool_call>\n...\n</tool_call>`): `{"name": "mobile_use", "arguments": {"action":
/// "click", "coordinate": [x, y]}}`.
pub fn render_tool_call_qwen(tool: &ToolAction) -> String {
    format!("<tool_call>\n{}\n</tool_call>", tool_call_json(tool))
}

/// The `Decision:` line of Full-CoT: `Decision: PARTIAL; trusted steps: [0, 2]`.
pub fn render_decision(label: Reliability, trusted: &[usize]) -> String {
    let list: Vec<String> = trusted.iter().map(ToString::to_string).collect();
    format!(
        "Decision: {}; trusted steps: [{}]",
        label.as_str(),
        list.join(", ")
    )
}

/// The target answer for `variant`: Thought (Full-/Part-CoT), Decision (Full-CoT, when
/// a prior is attached), Action, tool call.
pub fn render_response(variant: PromptVariant, r: &Response<'_>) -> String {
    let mut out = String::with_capacity(256);
    if variant.has_thought() {
        let _ = writeln!(out, "Thought: {}", clean_text(r.thought.unwrap_or("")));
    }
    if variant.has_decision() {
        if let Some(label) = r.label {
            out.push_str(&render_decision(label, r.trusted));
            out.push('\n');
        }
    }
    let _ = writeln!(out, "Action: {}", clean_text(r.action_text));
    out.push_str(&render_tool_call(r.tool));
    out
}

/// The assistant message of a target answer.
pub fn assistant_message(content: String) -> ChatMessage {
    ChatMessage {
        role: "assistant".into(),
        content,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::PromptPrior;

    fn input(image: bool, prior: bool) -> ModelInput {
        ModelInput {
            goal: "Turn on <image> dark mode".into(),
            history: vec!["tap \"Settings\"".into()],
            prior: prior.then(|| PromptPrior {
                goal: "Enable dark mode".into(),
                steps: vec!["tap \"Settings\"".into(), "tap \"Display\"".into()],
            }),
            screen: ScreenRef {
                xml: "screens/a/s0.xml".into(),
                image: image.then(|| "images/a/s0.png".into()),
                width: 540,
                height: 960,
                device_width: 1080,
                device_height: 1920,
            },
            coords: CoordSystem::Abs,
        }
    }

    #[test]
    fn placeholders_match_images() {
        for v in PromptVariant::ALL {
            for img in [false, true] {
                let p = build_prompt(
                    &input(img, true),
                    v,
                    Some("[0] Button \"<image>\" at (1, 2)\n"),
                );
                let n: usize = p
                    .messages
                    .iter()
                    .map(|m| m.content.matches(IMAGE_PLACEHOLDER).count())
                    .sum();
                assert_eq!(n, p.images.len(), "{v:?} image={img}");
            }
        }
    }

    #[test]
    fn direct_hides_prior_and_others_show_it() {
        let d = build_prompt(&input(true, true), PromptVariant::Direct, None);
        assert!(!d.messages[1].content.contains("Prior"));
        let f = build_prompt(&input(true, true), PromptVariant::FullCot, None);
        assert!(f.messages[1].content.contains("Step 1: tap \"Display\""));
        let n = build_prompt(&input(true, false), PromptVariant::NoCot, None);
        assert!(n.messages[1].content.contains("Prior: none"));
    }

    #[test]
    fn response_forms() {
        let tool = ToolAction::Click {
            coordinate: [10, 20],
        };
        let r = Response {
            thought: Some("checks"),
            label: Some(Reliability::Partial),
            trusted: &[0, 2],
            action_text: "tap \"OK\"",
            tool: &tool,
        };
        let full = render_response(PromptVariant::FullCot, &r);
        assert!(full.starts_with(
            "Thought: checks\nDecision: PARTIAL; trusted steps: [0, 2]\nAction: tap \"OK\"\n"
        ));
        assert!(full.ends_with(
            "<tool_call>\n{\"name\": \"mobile_use\", \"arguments\": {\"action\":\"click\",\"coordinate\":[10,20]}}\n</tool_call>"
        ));
        let part = render_response(PromptVariant::PartCot, &r);
        assert!(
            part.contains("Thought:") && !part.contains("Decision") && !part.contains("PARTIAL")
        );
        let direct = render_response(PromptVariant::Direct, &r);
        assert!(direct.starts_with("Action: "));
    }

    #[test]
    fn device_points_are_rescaled() {
        let i = input(true, false);
        assert_eq!(
            device_point_to_coords(&i.screen, CoordSystem::Abs, 1078, 960),
            [539, 480]
        );
        // The right edge and points off screen are clamped into the image.
        assert_eq!(
            device_point_to_coords(&i.screen, CoordSystem::Abs, 1080, -5),
            [539, 0]
        );
        assert_eq!(
            device_point_to_coords(&i.screen, CoordSystem::Rel1000, 540, 960),
            [500, 500]
        );
        assert_eq!(
            device_point_to_coords(&i.screen, CoordSystem::Rel999, 1080, 1920),
            [999, 999]
        );
    }

    #[test]
    fn variant_names_round_trip() {
        for v in PromptVariant::ALL {
            assert_eq!(PromptVariant::parse(v.as_str()), Some(v));
        }
        assert_eq!(
            PromptVariant::parse("full-cot"),
            Some(PromptVariant::FullCot)
        );
        assert_eq!(PromptVariant::parse("cot"), None);
    }
}
