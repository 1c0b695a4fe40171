//! A tolerant parser of model responses.
//!
//! Models answer in several dialects; all of them are read into one [`ParsedResponse`]:
//!
//! - the Qwen `mobile_use` form: `Thought: ...`, `Action: ...` and a
//!   `<tool_call>{"name": "mobile_use", "arguments": {...}}</tool_call>` block;
//! - bare JSON: the same object (or only its `arguments`) without the tags, possibly in
//!   a Markdown code fence;
//! - UI-TARS calls: `click(point='<point>x y</point>')`, `long_press(...)`,
//!   `type(content='...')`, `scroll(point=..., direction='down')`,
//!   `drag(start_point=..., end_point=...)`, `press_back()`, `press_home()`,
//!   `open_app(app_name='...')`, `wait()`, `finished(...)`.
//!
//! The reliability decision is read from a `Reliability:` (or `Decision:`) line, a
//! `<reliability>` tag or a JSON `"reliability"` key; trusted step indices from a
//! `Trusted:` line, a `<trusted>` tag or a JSON `"trusted"` key.
//!
//! A response without a usable action is *unparsed*: it scores as wrong and is counted
//! separately with [`ParsedResponse::problem`] saying why.

use sage_perturb::Reliability;
use serde_json::Value;

use crate::tool::ToolAction;

/// Which dialect the action was found in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ResponseFormat {
    /// `<tool_call>` JSON (Qwen `mobile_use`).
    ToolCall,
    /// A JSON object without `<tool_call>` tags.
    BareJson,
    /// A UI-TARS style function call.
    UiTars,
}

/// Everything read from one response.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParsedResponse {
    /// The `Thought:` text, when present.
    pub thought: Option<String>,
    /// The `Action:` text (the action in plain words), when present.
    pub action_text: Option<String>,
    /// The executable action; `None` when the response is unparsed.
    pub tool: Option<ToolAction>,
    /// The dialect the action came in.
    pub format: Option<ResponseFormat>,
    /// The reliability decision, when one was stated.
    pub reliability: Option<Reliability>,
    /// Trusted step indices, when stated.
    pub trusted: Option<Vec<usize>>,
    /// Why no action could be read (set exactly when `tool` is `None`).
    pub problem: Option<String>,
}

impl ParsedResponse {
    /// Whether an executable action was found.
    pub fn is_parsed(&self) -> bool {
        self.tool.is_some()
    }
}

/// Parses one response. Never fails: what cannot be read is reported in
/// [`ParsedResponse::problem`].
///
/// # Complexity
/// Linear in the length of the response (each JSON candidate is scanned once).
///
/// # Example
/// ```
/// use sage_eval::{parse_response, ToolAction};
///
/// let r = parse_response(
///     "Thought: open settings\nReliability: FOLLOW\nTrusted: [0, 1]\nAction: tap Settings\n\
///      <tool_call>\n{\"name\": \"mobile_use\", \"arguments\": {\"action\": \"click\", \
///      \"coordinate\": [540, 960]}}\n</tool_call>",
/// );
/// assert_eq!(r.tool, Some(ToolAction::Click { coordinate: [540, 960] }));
/// assert_eq!(r.trusted, Some(vec![0, 1]));
///
/// let r = parse_response("click(point='<point>120 330</point>')");
/// assert_eq!(r.tool, Some(ToolAction::Click { coordinate: [120, 330] }));
/// ```
pub fn parse_response(text: &str) -> ParsedResponse {
    let mut out = ParsedResponse {
        thought: labelled_line(text, &["thought"]),
        action_text: labelled_line(text, &["action"]),
        tool: None,
        format: None,
        reliability: None,
        trusted: None,
        problem: None,
    };
    let mut problems: Vec<String> = Vec::new();

    // 1. <tool_call> blocks.
    let mut json_values: Vec<Value> = Vec::new();
    for block in tagged_blocks(text, "tool_call") {
        match first_json_object(block) {
            Some(v) => {
                if out.tool.is_none() {
                    match tool_from_value(&v) {
                        Ok(t) => {
                            out.tool = Some(t);
                            out.format = Some(ResponseFormat::ToolCall);
                        }
                        Err(e) => problems.push(format!("<tool_call>: {e}")),
                    }
                }
                json_values.push(v);
            }
            None => problems.push("<tool_call> block holds no JSON object".to_string()),
        }
    }

    // 2. Bare JSON anywhere.
    let bare = all_json_objects(text);
    if out.tool.is_none() {
        for v in &bare {
            if let Ok(t) = tool_from_value(v) {
                out.tool = Some(t);
                out.format = Some(ResponseFormat::BareJson);
                break;
            }
        }
    }
    json_values.extend(bare);

    // 3. UI-TARS calls.
    if out.tool.is_none() {
        match ui_tars_action(text) {
            Some(Ok(t)) => {
                out.tool = Some(t);
                out.format = Some(ResponseFormat::UiTars);
            }
            Some(Err(e)) => problems.push(e),
            None => {}
        }
    }

    // Reliability and trusted indices: tags, labelled lines, then JSON keys.
    out.reliability = tagged_blocks(text, "reliability")
        .into_iter()
        .find_map(reliability_word)
        .or_else(|| {
            labelled_line(text, &["reliability", "decision", "prior reliability"])
                .as_deref()
                .and_then(reliability_word)
        })
        .or_else(|| {
            json_values.iter().find_map(|v| {
                v.get("reliability")
                    .or_else(|| v.get("decision"))
                    .and_then(Value::as_str)
                    .and_then(reliability_word)
            })
        });
    out.trusted = tagged_blocks(text, "trusted")
        .into_iter()
        .find_map(index_list)
        .or_else(|| {
            labelled_line(text, &["trusted", "trusted steps", "trusted indices"])
                .as_deref()
                .and_then(index_list)
        })
        .or_else(|| inline_trusted(text))
        .or_else(|| {
            json_values.iter().find_map(|v| {
                let arr = v.get("trusted")?.as_array()?;
                arr.iter()
                    .map(|x| x.as_u64().map(|n| n as usize))
                    .collect::<Option<Vec<_>>>()
            })
        });

    if out.tool.is_none() {
        out.problem = Some(if problems.is_empty() {
            "no <tool_call>, JSON action or UI-TARS call found".to_string()
        } else {
            problems.join("; ")
        });
    }
    out
}

/// The text after `Label:` on the first line that starts with one of `labels`
/// (case-insensitive), up to the next labelled line or tag.
fn labelled_line(text: &str, labels: &[&str]) -> Option<String> {
    let lines: Vec<&str> = text.lines().collect();
    for (i, line) in lines.iter().enumerate() {
        let trimmed = line.trim_start().trim_start_matches(['*', '#', '-', ' ']);
        let Some((head, rest)) = trimmed.split_once(':') else {
            continue;
        };
        let head = head
            .trim()
            .trim_end_matches('*')
            .trim()
            .to_ascii_lowercase();
        if !labels.contains(&head.as_str()) {
            continue;
        }
        let mut value = rest.trim_start_matches('*').trim().to_string();
        // Continuation lines, until a blank line, a tag or another `Label:` line.
        for next in &lines[i + 1..] {
            let n = next.trim();
            if n.is_empty() || n.starts_with('<') || n.starts_with('{') || starts_with_label(n) {
                break;
            }
            value.push(' ');
            value.push_str(n);
        }
        let value = value.trim().to_string();
        if !value.is_empty() {
            return Some(value);
        }
    }
    None
}

/// `trusted steps: [0, 2]` inside a line (the Full-CoT `Decision:` line), outside any
/// tool call.
fn inline_trusted(text: &str) -> Option<Vec<usize>> {
    let before_call = text.split("<tool_call>").next().unwrap_or(text);
    for line in before_call.lines() {
        let lower = line.to_ascii_lowercase();
        let Some(p) = lower.find("trusted") else {
            continue;
        };
        let rest = &line[p..];
        let Some((_, value)) = rest.split_once(':') else {
            continue;
        };
        let value = value.trim();
        let value = match (value.find('['), value.find(']')) {
            (Some(a), Some(b)) if a < b => &value[a..=b],
            _ => value,
        };
        if let Some(list) = index_list(value) {
            return Some(list);
        }
    }
    None
}

fn starts_with_label(line: &str) -> bool {
    let line = line.trim_start_matches(['*', '#', '-', ' ']);
    match line.split_once(':') {
        Some((head, _)) => {
            let head = head.trim().trim_end_matches('*');
            !head.is_empty()
                && head.len() <= 24
                && head
                    .chars()
                    .all(|c| c.is_alphabetic() || c == ' ' || c == '_')
        }
        None => false,
    }
}

/// Contents of every `<tag>...</tag>` (an unclosed last tag runs to the end).
fn tagged_blocks<'a>(text: &'a str, tag: &str) -> Vec<&'a str> {
    let open = format!("<{tag}>");
    let close = format!("</{tag}>");
    let lower = text.to_ascii_lowercase();
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(start) = lower[from..].find(&open) {
        let body_start = from + start + open.len();
        let body_end = lower[body_start..]
            .find(&close)
            .map_or(text.len(), |e| body_start + e);
        out.push(&text[body_start..body_end]);
        from = (body_end + close.len()).min(text.len());
        if body_end == text.len() {
            break;
        }
    }
    out
}

/// The first JSON object in `text` that parses.
fn first_json_object(text: &str) -> Option<Value> {
    all_json_objects(text).into_iter().next()
}

/// Every top-level JSON object in `text` that parses, in order: from each `{` (left to
/// right, past the objects already read) to the `}` that balances it, skipping strings,
/// the spans that parse as objects.
///
/// # Complexity
/// O(n) to find every span ([`balanced_ends`]), plus the JSON parses of the spans tried.
fn all_json_objects(text: &str) -> Vec<Value> {
    let (opens, ends) = balanced_ends(text.as_bytes());
    let mut out = Vec::new();
    let mut from = 0;
    for (&start, end) in opens.iter().zip(ends) {
        let Some(end) = end else { continue };
        if start < from {
            continue;
        }
        if let Ok(v) = serde_json::from_str::<Value>(&text[start..=end]) {
            if v.is_object() {
                out.push(v);
                from = end + 1;
            }
        }
    }
    out
}

/// The positions of every `{` of `bytes`, in order, and for each the position of the
/// `}` that closes it when the text is read from that `{` with strings skipped (`{` and
/// `}` inside `"..."` do not count), `None` when none does. Each `{` is read on its
/// own: a `{` inside what an earlier `{` reads as a string is outside a string for its
/// own read (a model's truncated object may hold a whole one in an unterminated string).
///
/// One pass. Reads begun at different `{` differ only in their string state, of which
/// there are three (outside a string, inside, just after a backslash inside): the pass
/// keeps one stack of open braces per state, an entry being a class of `{` (union-find)
/// that the same `}` will close. Reads that reach the same state at the same byte go on
/// identically from there, so their stacks are merged, top to top.
///
/// # Complexity
/// O(n α(n)) time and O(n) memory for n bytes: a merge costs the length of the shorter
/// stack, which it removes from the total of the stack lengths, and that total grows by
/// one per `{` only.
fn balanced_ends(bytes: &[u8]) -> (Vec<usize>, Vec<Option<usize>>) {
    const CODE: usize = 0;
    const STRING: usize = 1;
    const ESCAPE: usize = 2;
    let mut classes = Classes::default();
    // One stack per string state; an entry is one class (any member of it).
    let mut lanes: [Vec<usize>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    for (k, &b) in bytes.iter().enumerate() {
        // Whatever follows a backslash is inside the string again.
        let escaped = std::mem::take(&mut lanes[ESCAPE]);
        match b {
            // A read begun here is outside a string, as is every read on the CODE
            // stack: the brace opens there.
            b'{' => lanes[CODE].push(classes.open(k)),
            b'}' => {
                if let Some(top) = lanes[CODE].pop() {
                    classes.close(top, k);
                }
            }
            b'"' => lanes.swap(CODE, STRING),
            b'\\' => lanes[ESCAPE] = std::mem::take(&mut lanes[STRING]),
            _ => {}
        }
        if !escaped.is_empty() {
            let string = std::mem::take(&mut lanes[STRING]);
            lanes[STRING] = classes.merge(string, escaped);
        }
    }
    classes.finish()
}

/// The `{` seen by [`balanced_ends`], as union-find classes closed by one `}`.
#[derive(Default)]
struct Classes {
    /// Position of each `{`, in order.
    at: Vec<usize>,
    /// Union-find parent of each `{` (by order).
    parent: Vec<usize>,
    /// The `}` that closed a class, on its root.
    closed_at: Vec<Option<usize>>,
}

impl Classes {
    fn open(&mut self, at: usize) -> usize {
        let id = self.at.len();
        self.at.push(at);
        self.parent.push(id);
        self.closed_at.push(None);
        id
    }

    fn root(&mut self, mut x: usize) -> usize {
        while self.parent[x] != x {
            self.parent[x] = self.parent[self.parent[x]];
            x = self.parent[x];
        }
        x
    }

    fn close(&mut self, class: usize, at: usize) {
        let r = self.root(class);
        self.closed_at[r] = Some(at);
    }

    /// Merges the stacks of two reads that go on identically: the tops are closed by
    /// the same `}`, and so on down. Costs the length of the shorter stack.
    fn merge(&mut self, a: Vec<usize>, b: Vec<usize>) -> Vec<usize> {
        let (mut long, short) = if a.len() >= b.len() { (a, b) } else { (b, a) };
        let offset = long.len() - short.len();
        for (t, &x) in short.iter().enumerate() {
            let (rx, ry) = (self.root(x), self.root(long[offset + t]));
            self.parent[rx] = ry;
            long[offset + t] = ry;
        }
        long
    }

    fn finish(mut self) -> (Vec<usize>, Vec<Option<usize>>) {
        let ends = (0..self.at.len())
            .map(|id| {
                let r = self.root(id);
                self.closed_at[r]
            })
            .collect();
        (self.at, ends)
    }
}

/// Reads a `mobile_use` action from `{"name", "arguments"}` or a bare arguments object.
/// Numbers may be floats or numeric strings; `arguments` may itself be a JSON string.
pub fn tool_from_value(v: &Value) -> Result<ToolAction, String> {
    let args_owned;
    let args = match v.get("arguments") {
        Some(Value::String(s)) => {
            args_owned = serde_json::from_str::<Value>(s)
                .map_err(|e| format!("`arguments` is a string but not JSON: {e}"))?;
            &args_owned
        }
        Some(a) => a,
        None => v,
    };
    let action = args
        .get("action")
        .and_then(Value::as_str)
        .ok_or_else(|| "no `action` field".to_string())?
        .trim()
        .to_ascii_lowercase();
    let point = |key: &str| -> Result<[i32; 2], String> {
        let c = args
            .get(key)
            .ok_or_else(|| format!("`{action}` without `{key}`"))?;
        point_of(c).ok_or_else(|| format!("`{key}` is not an [x, y] pair: {c}"))
    };
    let text = |keys: &[&str]| -> Option<String> {
        keys.iter()
            .find_map(|k| args.get(*k).and_then(Value::as_str))
            .map(str::to_string)
    };
    let time = args.get("time").and_then(number).map(|t| t.max(0.0) as u32);
    Ok(match action.as_str() {
        "click" | "tap" => ToolAction::Click {
            coordinate: point("coordinate")?,
        },
        "long_press" | "longpress" | "long_click" => ToolAction::LongPress {
            coordinate: point("coordinate")?,
            time,
        },
        "swipe" | "scroll" | "drag" => ToolAction::Swipe {
            coordinate: point("coordinate")?,
            coordinate2: point("coordinate2")?,
        },
        "type" | "input_text" | "type_text" => ToolAction::Type {
            text: text(&["text", "content"]).ok_or("`type` without `text`")?,
        },
        "system_button" | "key" | "press" => {
            let b = text(&["button", "text", "key"]).ok_or("`system_button` without `button`")?;
            ToolAction::SystemButton {
                button: canonical_button(&b),
            }
        }
        "navigate_back" | "back" => ToolAction::SystemButton {
            button: "Back".into(),
        },
        "navigate_home" | "home" => ToolAction::SystemButton {
            button: "Home".into(),
        },
        "open" | "open_app" | "launch" => ToolAction::Open {
            text: text(&["text", "app_name", "app"]).ok_or("`open` without `text`")?,
        },
        "wait" => ToolAction::Wait { time },
        "terminate" | "finished" | "stop" | "done" => ToolAction::Terminate {
            status: text(&["status"])
                .map_or_else(|| "success".to_string(), |s| s.to_ascii_lowercase()),
        },
        other => return Err(format!("unknown action `{other}`")),
    })
}

fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        Value::String(s) => s.trim().parse().ok(),
        _ => None,
    }
}

fn point_of(v: &Value) -> Option<[i32; 2]> {
    match v {
        Value::Array(a) if a.len() == 2 => {
            Some([number(&a[0])?.round() as i32, number(&a[1])?.round() as i32])
        }
        Value::String(s) => two_numbers(s),
        _ => None,
    }
}

/// The first two numbers in `s`, rounded (`"(12, 34)"`, `"<point>12 34</point>"`).
fn two_numbers(s: &str) -> Option<[i32; 2]> {
    let mut nums = Vec::with_capacity(2);
    let mut cur = String::new();
    for c in s.chars().chain(std::iter::once(' ')) {
        if c.is_ascii_digit() || c == '.' || (c == '-' && cur.is_empty()) {
            cur.push(c);
        } else if !cur.is_empty() {
            if let Ok(n) = cur.parse::<f64>() {
                nums.push(n);
                if nums.len() == 2 {
                    break;
                }
            }
            cur.clear();
        }
    }
    (nums.len() == 2).then(|| [nums[0].round() as i32, nums[1].round() as i32])
}

fn canonical_button(b: &str) -> String {
    let l = b.trim().to_ascii_lowercase();
    let l = l.strip_prefix("keycode_").unwrap_or(&l);
    match l {
        "back" => "Back".into(),
        "home" => "Home".into(),
        "menu" | "app_switch" | "recent" => "Menu".into(),
        "enter" | "return" => "Enter".into(),
        _ => b.trim().to_string(),
    }
}

/// `FOLLOW`, `PARTIAL` or `IGNORE` as the first such word of `s` (case-insensitive).
fn reliability_word(s: &str) -> Option<Reliability> {
    s.split(|c: char| !c.is_ascii_alphabetic()).find_map(|w| {
        match w.to_ascii_uppercase().as_str() {
            "FOLLOW" => Some(Reliability::Follow),
            "PARTIAL" => Some(Reliability::Partial),
            "IGNORE" => Some(Reliability::Ignore),
            _ => None,
        }
    })
}

/// Non-negative integers of `s` (`[0, 2]`, `0,2`, `steps 0 and 2`); `none` and `[]` give
/// an empty list, text without digits gives `None`.
fn index_list(s: &str) -> Option<Vec<usize>> {
    let t = s.trim().to_ascii_lowercase();
    if t.is_empty() {
        return None;
    }
    let nums: Vec<usize> = t
        .split(|c: char| !c.is_ascii_digit())
        .filter(|w| !w.is_empty())
        .filter_map(|w| w.parse().ok())
        .collect();
    if nums.is_empty() {
        let empty = t.starts_with("none") || t.starts_with("[]") || t.starts_with('-');
        return empty.then(Vec::new);
    }
    Some(nums)
}

/// The first UI-TARS style call in `text`: `None` when there is none, `Some(Err)` when
/// one was found but its arguments are unusable.
fn ui_tars_action(text: &str) -> Option<Result<ToolAction, String>> {
    const NAMES: [&str; 12] = [
        "long_press",
        "click",
        "left_single",
        "type",
        "scroll",
        "drag",
        "press_back",
        "press_home",
        "open_app",
        "wait",
        "finished",
        "hotkey",
    ];
    let lower = text.to_ascii_lowercase();
    // The earliest call wins (a Thought may mention words, but not `name(`).
    let mut best: Option<(usize, &str)> = None;
    for name in NAMES {
        let pat = format!("{name}(");
        let mut from = 0;
        while let Some(p) = lower[from..].find(&pat) {
            let at = from + p;
            let boundary = at == 0
                || !lower.as_bytes()[at - 1].is_ascii_alphanumeric()
                    && lower.as_bytes()[at - 1] != b'_';
            if boundary {
                if best.is_none_or(|(b, _)| at < b) {
                    best = Some((at, name));
                }
                break;
            }
            from = at + pat.len();
        }
    }
    let (at, name) = best?;
    let args_start = at + name.len() + 1;
    let args_end = call_end(text, args_start);
    let args = &text[args_start..args_end];
    let arg = |key: &str| named_arg(args, key);
    let pt = |keys: &[&str]| -> Option<[i32; 2]> {
        keys.iter()
            .find_map(|k| arg(k).as_deref().and_then(two_numbers))
    };
    Some(match name {
        "click" | "left_single" => pt(&["point", "start_box", "start_point"])
            .map(|c| ToolAction::Click { coordinate: c })
            .ok_or_else(|| format!("`{name}(...)` without a point")),
        "long_press" => pt(&["point", "start_box", "start_point"])
            .map(|c| ToolAction::LongPress {
                coordinate: c,
                time: None,
            })
            .ok_or_else(|| "`long_press(...)` without a point".to_string()),
        "type" => arg("content")
            .or_else(|| arg("text"))
            .map(|t| ToolAction::Type { text: unescape(&t) })
            .ok_or_else(|| "`type(...)` without content".to_string()),
        "scroll" => {
            let start = pt(&["point", "start_box", "start_point"]).unwrap_or([500, 500]);
            let dir = arg("direction").unwrap_or_default().to_ascii_lowercase();
            // UI-TARS `direction` is where the content moves into view: `down` means
            // the finger moves up.
            let d = 200;
            let end = match dir.trim() {
                "down" => Some([start[0], start[1] - d]),
                "up" => Some([start[0], start[1] + d]),
                "right" => Some([start[0] - d, start[1]]),
                "left" => Some([start[0] + d, start[1]]),
                _ => None,
            };
            end.map(|e| ToolAction::Swipe {
                coordinate: start,
                coordinate2: e,
            })
            .ok_or_else(|| format!("`scroll(...)` with direction `{dir}`"))
        }
        "drag" => match (
            pt(&["start_point", "start_box"]),
            pt(&["end_point", "end_box"]),
        ) {
            (Some(a), Some(b)) => Ok(ToolAction::Swipe {
                coordinate: a,
                coordinate2: b,
            }),
            _ => Err("`drag(...)` without start and end points".to_string()),
        },
        "press_back" => Ok(ToolAction::SystemButton {
            button: "Back".into(),
        }),
        "press_home" => Ok(ToolAction::SystemButton {
            button: "Home".into(),
        }),
        "hotkey" => arg("key")
            .map(|k| ToolAction::SystemButton {
                button: canonical_button(&k),
            })
            .ok_or_else(|| "`hotkey(...)` without key".to_string()),
        "open_app" => arg("app_name")
            .or_else(|| arg("app"))
            .map(|t| ToolAction::Open { text: t })
            .ok_or_else(|| "`open_app(...)` without app_name".to_string()),
        "wait" => Ok(ToolAction::Wait { time: None }),
        _ => Ok(ToolAction::Terminate {
            status: "success".into(),
        }),
    })
}

/// End of the argument list that starts at `start` (the matching `)` outside quotes).
fn call_end(text: &str, start: usize) -> usize {
    let mut depth = 1usize;
    let mut quote: Option<char> = None;
    let mut escaped = false;
    for (k, c) in text[start..].char_indices() {
        if let Some(q) = quote {
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == q {
                quote = None;
            }
            continue;
        }
        match c {
            '\'' | '"' => quote = Some(c),
            '(' => depth += 1,
            ')' => {
                depth -= 1;
                if depth == 0 {
                    return start + k;
                }
            }
            _ => {}
        }
    }
    text.len()
}

/// The value of `key='...'` / `key="..."` / `key=bare` in a UI-TARS argument list.
fn named_arg(args: &str, key: &str) -> Option<String> {
    let lower = args.to_ascii_lowercase();
    let mut from = 0;
    while let Some(p) = lower[from..].find(key) {
        let at = from + p;
        from = at + key.len();
        let before_ok = at == 0 || {
            let b = lower.as_bytes()[at - 1];
            !b.is_ascii_alphanumeric() && b != b'_'
        };
        let rest = args[at + key.len()..].trim_start();
        if !before_ok || !rest.starts_with('=') {
            continue;
        }
        let rest = rest[1..].trim_start();
        let mut chars = rest.chars();
        return match chars.next() {
            Some(q @ ('\'' | '"')) => {
                let mut value = String::new();
                let mut escaped = false;
                for c in chars {
                    if escaped {
                        value.push('\\');
                        value.push(c);
                        escaped = false;
                    } else if c == '\\' {
                        escaped = true;
                    } else if c == q {
                        break;
                    } else {
                        value.push(c);
                    }
                }
                Some(value)
            }
            Some(_) => Some(
                rest.split([',', ')'])
                    .next()
                    .unwrap_or_default()
                    .trim()
                    .to_string(),
            ),
            None => None,
        };
    }
    None
}

fn unescape(s: &str) -> String {
    s.replace("\\n", "\n")
        .replace("\\'", "'")
        .replace("\\\"", "\"")
        .replace("\\\\", "\\")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tool_call_with_thought_reliability_and_trusted() {
        let r = parse_response(
            "Thought: the prior matches the goal.\nReliability: PARTIAL\nTrusted: [0, 2]\n\
             Action: tap \"Wi-Fi\"\n<tool_call>\n{\"name\": \"mobile_use\", \"arguments\": \
             {\"action\": \"click\", \"coordinate\": [100.4, 200.6]}}\n</tool_call>",
        );
        assert_eq!(
            r.tool,
            Some(ToolAction::Click {
                coordinate: [100, 201]
            })
        );
        assert_eq!(r.format, Some(ResponseFormat::ToolCall));
        assert_eq!(r.reliability, Some(Reliability::Partial));
        assert_eq!(r.trusted, Some(vec![0, 2]));
        assert_eq!(r.thought.as_deref(), Some("the prior matches the goal."));
        assert_eq!(r.action_text.as_deref(), Some("tap \"Wi-Fi\""));
        assert!(r.problem.is_none());
    }

    #[test]
    fn full_cot_decision_line() {
        let r = parse_response(
            "Thought: checks.\nDecision: PARTIAL; trusted steps: [0, 2]\nAction: tap \"A\"\n\
             <tool_call>\n{\"name\": \"mobile_use\", \"arguments\": {\"action\": \"click\", \"coordinate\": [1, 2]}}\n</tool_call>",
        );
        assert_eq!(r.reliability, Some(Reliability::Partial));
        assert_eq!(r.trusted, Some(vec![0, 2]));
        let r = parse_response("Decision: IGNORE; trusted steps: []\nAction: x\npress_back()");
        assert_eq!(r.reliability, Some(Reliability::Ignore));
        assert_eq!(r.trusted, Some(vec![]));
    }

    #[test]
    fn bare_json_in_code_fence_and_arguments_only() {
        let r = parse_response(
            "```json\n{\"action\": \"swipe\", \"coordinate\": [5, 900], \"coordinate2\": [5, 300]}\n```",
        );
        assert_eq!(
            r.tool,
            Some(ToolAction::Swipe {
                coordinate: [5, 900],
                coordinate2: [5, 300]
            })
        );
        assert_eq!(r.format, Some(ResponseFormat::BareJson));
        let r = parse_response(
            "{\"name\":\"mobile_use\",\"arguments\":\"{\\\"action\\\":\\\"type\\\",\\\"text\\\":\\\"hi\\\"}\"}",
        );
        assert_eq!(r.tool, Some(ToolAction::Type { text: "hi".into() }));
    }

    #[test]
    fn ui_tars_variants() {
        let cases = [
            (
                "Thought: go\nAction: click(point='<point>12 34</point>')",
                ToolAction::Click {
                    coordinate: [12, 34],
                },
            ),
            (
                "click(start_box='(7,8)')",
                ToolAction::Click { coordinate: [7, 8] },
            ),
            (
                "type(content='hello \\'x\\'')",
                ToolAction::Type {
                    text: "hello 'x'".into(),
                },
            ),
            (
                "scroll(point='<point>500 500</point>', direction='down')",
                ToolAction::Swipe {
                    coordinate: [500, 500],
                    coordinate2: [500, 300],
                },
            ),
            (
                "press_back()",
                ToolAction::SystemButton {
                    button: "Back".into(),
                },
            ),
            (
                "finished(content='done')",
                ToolAction::Terminate {
                    status: "success".into(),
                },
            ),
            (
                "open_app(app_name='Clock')",
                ToolAction::Open {
                    text: "Clock".into(),
                },
            ),
        ];
        for (text, want) in cases {
            let r = parse_response(text);
            assert_eq!(r.tool, Some(want), "{text}");
            assert_eq!(r.format, Some(ResponseFormat::UiTars), "{text}");
        }
    }

    #[test]
    fn unparsed_responses_say_why() {
        let r = parse_response("I think I should tap the button.");
        assert!(!r.is_parsed());
        assert!(
            r.problem
                .as_deref()
                .unwrap_or("")
                .contains("no <tool_call>")
        );
        let r = parse_response(
            "<tool_call>{\"name\":\"mobile_use\",\"arguments\":{\"action\":\"fly\"}}</tool_call>",
        );
        assert!(
            r.problem
                .as_deref()
                .unwrap_or("")
                .contains("unknown action `fly`")
        );
        let r = parse_response(
            "<tool_call>{\"arguments\":{\"action\":\"click\",\"coordinate\":[1]}}</tool_call>",
        );
        assert!(
            r.problem
                .as_deref()
                .unwrap_or("")
                .contains("not an [x, y] pair")
        );
        let r = parse_response("click(point='')");
        assert!(
            r.problem
                .as_deref()
                .unwrap_or("")
                .contains("without a point")
        );
    }

    #[test]
    fn reliability_in_tags_and_json() {
        let r = parse_response(
            "<reliability>ignore</reliability><trusted>none</trusted>\
             <tool_call>{\"name\":\"mobile_use\",\"arguments\":{\"action\":\"system_button\",\"button\":\"KEYCODE_BACK\"}}</tool_call>",
        );
        assert_eq!(r.reliability, Some(Reliability::Ignore));
        assert_eq!(r.trusted, Some(vec![]));
        assert_eq!(
            r.tool,
            Some(ToolAction::SystemButton {
                button: "Back".into()
            })
        );
        let r = parse_response(
            "{\"reliability\": \"FOLLOW\", \"trusted\": [0,1,2]}\n{\"action\":\"terminate\",\"status\":\"success\"}",
        );
        assert_eq!(r.reliability, Some(Reliability::Follow));
        assert_eq!(r.trusted, Some(vec![0, 1, 2]));
        assert_eq!(
            r.tool,
            Some(ToolAction::Terminate {
                status: "success".into()
            })
        );
    }

    #[test]
    fn roundtrip_of_serialised_tool_actions() {
        let actions = [
            ToolAction::Click { coordinate: [1, 2] },
            ToolAction::LongPress {
                coordinate: [3, 4],
                time: Some(2),
            },
            ToolAction::Swipe {
                coordinate: [1, 2],
                coordinate2: [3, 4],
            },
            ToolAction::Type { text: "a b".into() },
            ToolAction::SystemButton {
                button: "Enter".into(),
            },
            ToolAction::Open {
                text: "Maps".into(),
            },
            ToolAction::Wait { time: Some(1) },
            ToolAction::Terminate {
                status: "failure".into(),
            },
        ];
        for a in actions {
            let json = serde_json::json!({"name": "mobile_use", "arguments": a});
            let r = parse_response(&format!("<tool_call>\n{json}\n</tool_call>"));
            assert_eq!(r.tool, Some(a));
        }
    }

    /// The matcher as it was before [`balanced_ends`]: a scan from one `{` to the `}`
    /// that balances it, skipping strings. Quadratic over a whole text; the oracle.
    fn balanced_end_by_rescan(bytes: &[u8], start: usize) -> Option<usize> {
        let mut depth = 0usize;
        let mut in_string = false;
        let mut escaped = false;
        for (k, &b) in bytes.iter().enumerate().skip(start) {
            if in_string {
                if escaped {
                    escaped = false;
                } else if b == b'\\' {
                    escaped = true;
                } else if b == b'"' {
                    in_string = false;
                }
                continue;
            }
            match b {
                b'"' => in_string = true,
                b'{' => depth += 1,
                b'}' => {
                    depth = depth.checked_sub(1)?;
                    if depth == 0 {
                        return Some(k);
                    }
                }
                _ => {}
            }
        }
        None
    }

    fn ends_by_rescan(text: &str) -> (Vec<usize>, Vec<Option<usize>>) {
        let b = text.as_bytes();
        let opens: Vec<usize> = (0..b.len()).filter(|&i| b[i] == b'{').collect();
        let ends = opens
            .iter()
            .map(|&i| balanced_end_by_rescan(b, i))
            .collect();
        (opens, ends)
    }

    #[test]
    fn each_brace_is_read_on_its_own_string_state() {
        // The first `{` reads `{"a":1}` as the inside of a string that never ends; the
        // second, read on its own, is a whole object.
        let text = r#"Thought: {"note": "tap {"name": "mobile_use", "arguments": {"action": "click", "coordinate": [5, 6]}}"#;
        let r = parse_response(text);
        assert_eq!(r.tool, Some(ToolAction::Click { coordinate: [5, 6] }));
        assert_eq!(r.format, Some(ResponseFormat::BareJson));
        // Escapes: after `\"` the string goes on, after `\\"` it ends.
        for text in [
            r#"{"a": "x\"} {"b": 1}"#,
            r#"{"a": "x\\"} {"b": "\\\"{"} } }"#,
            r#"}}{{"}"{"\{"}"#,
            "{{{{{",
        ] {
            assert_eq!(
                balanced_ends(text.as_bytes()),
                ends_by_rescan(text),
                "{text}"
            );
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 2000, ..Default::default() })]

        /// The one-pass matcher closes every `{` where a scan from that `{` alone does,
        /// on texts made of the characters that matter (braces, quotes, backslashes).
        #[test]
        fn one_pass_matching_agrees_with_a_scan_from_each_brace(text in r#"[{}"\\a:1 ]{0,64}"#) {
            proptest::prop_assert_eq!(balanced_ends(text.as_bytes()), ends_by_rescan(&text));
        }
    }
}
