//! A simulated Android device that speaks the ADB transport protocol: the device
//! (adbd) side, on a loopback TCP port, so that Debian's real `adb` can
//! `adb connect 127.0.0.1:PORT` to it and everything above (the adb server, the
//! [`super::AdbDevice`], `sage explore --device adb:...`) is exercised for real
//! without a phone.
//!
//! The connection handshake is `CNXN` without `AUTH` (the device trusts every host).
//! Each `OPEN` of a `shell:CMD` or `exec:CMD` stream runs `CMD` through a small shell
//! ([`super::shell::split`]) and writes the output back in `WRTE`s, one at a time, each
//! acknowledged by the host's `OKAY`, then `CLSE`. The commands are the ones the ADB
//! device sends: `uiautomator dump`, `cat`, `rm`, `screencap -p`, `input`, `am`,
//! `monkey`, `dumpsys`, `wm size`, `ime`, `settings`, `cmd package resolve-activity`,
//! `getprop`, `echo`.

use std::collections::HashMap;
use std::io::{self, BufReader, BufWriter};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};

use std::fmt::Write as _;
use std::io::Write as _;

use base64::Engine as _;
use sage_explore::{DeviceError, Observation};

use super::protocol::{A_CLSE, A_CNXN, A_OKAY, A_OPEN, A_VERSION, A_WRTE, MAX_PAYLOAD, Message};
use super::shell::{SimpleCommand, input_text_decode, split};

/// What the simulated adbd drives: a device that takes raw `input` coordinates and
/// `am` commands, as a phone's shell does. Implemented for the simulator's `SimDevice`.
pub trait ShellDevice: Send {
    /// The package of the app under test.
    fn package(&self) -> String;
    /// Its launcher activity, for `cmd package resolve-activity`.
    fn launcher_activity(&self) -> Option<String>;
    /// Natural screen size, for `wm size`.
    fn screen_size(&self) -> (u32, u32);
    /// One observation (`uiautomator dump` takes one, `screencap` and `dumpsys` reuse it).
    fn observe(&mut self) -> Result<Observation, DeviceError>;
    /// Foreground `(package, activity)` when no observation is at hand.
    fn focus(&self) -> (String, String);
    /// A screenshot when no observation is at hand.
    fn screenshot(&mut self) -> Option<Vec<u8>>;
    /// `input tap X Y`.
    fn tap(&mut self, x: i32, y: i32) -> Result<(), DeviceError>;
    /// `input swipe X Y X Y MS` with MS >= 500 at one point.
    fn long_press(&mut self, x: i32, y: i32) -> Result<(), DeviceError>;
    /// `input swipe X1 Y1 X2 Y2`.
    fn swipe(&mut self, x1: i32, y1: i32, x2: i32, y2: i32) -> Result<(), DeviceError>;
    /// `input keyevent CODE`.
    fn key(&mut self, code: u32) -> Result<(), DeviceError>;
    /// `input tap X Y; input text T...` in one command line: focus a field and type.
    fn type_at(&mut self, x: i32, y: i32, text: &str) -> Result<(), DeviceError>;
    /// `input text T` alone: types into the focused field.
    fn input_text(&mut self, text: &str) -> Result<(), DeviceError>;
    /// `am start [-S] -n PKG/ACT` or `monkey -p PKG` (activity `None`).
    fn am_start(
        &mut self,
        package: &str,
        activity: Option<&str>,
        stop: bool,
    ) -> Result<(), DeviceError>;
    /// `am force-stop PKG`.
    fn force_stop(&mut self, package: &str) -> Result<(), DeviceError>;
    /// `am broadcast -a DROIDBOT_INPUT_TEXT --es text T --ei mode 0`: DroidBot's IME sets
    /// the focused field's text, replacing what it held.
    fn set_text(&mut self, text: &str) -> Result<(), DeviceError>;
    /// The truth of the last observation (a simulator's functional screen id and
    /// whether it counts as functional), for `--truth-log`; `None` when unknown.
    fn truth(&self) -> Option<(String, bool)> {
        None
    }
    /// The tasks `dumpsys activity activities` lists, the top task first, each as its
    /// activities `(package, activity)` from the top down; by default one task holding
    /// the focused activity.
    fn tasks(&self) -> Vec<Vec<(String, String)>> {
        vec![vec![self.focus()]]
    }
}

/// The input sources `input` takes before its command (`input touchscreen tap ...`).
const INPUT_SOURCES: &[&str] = &[
    "keyboard",
    "mouse",
    "joystick",
    "touchnavigation",
    "touchpad",
    "trackball",
    "dpad",
    "stylus",
    "gamepad",
    "touchscreen",
    "rotaryencoder",
];

/// Android key codes the simulated `input keyevent` understands by name.
fn keycode(name: &str) -> Option<u32> {
    if let Ok(n) = name.parse() {
        return Some(n);
    }
    Some(match name.trim_start_matches("KEYCODE_") {
        "HOME" => 3,
        "BACK" => 4,
        "ENTER" => 66,
        "DEL" => 67,
        "MENU" => 82,
        "APP_SWITCH" => 187,
        _ => return None,
    })
}

/// The shell state of the simulated device: its files and the observation that
/// `screencap` and `dumpsys` report until the next action.
struct Shell<D> {
    device: D,
    files: HashMap<String, Vec<u8>>,
    current: Option<Observation>,
    /// Commands that acted on the device so far.
    actions: u64,
    /// Where every `uiautomator dump` writes the truth of its observation.
    truth_log: Option<Box<dyn io::Write + Send>>,
}

/// Output and exit status of one command.
struct Ran {
    out: Vec<u8>,
    status: i32,
}

impl Ran {
    fn ok(out: impl Into<Vec<u8>>) -> Self {
        Ran {
            out: out.into(),
            status: 0,
        }
    }
    fn fail(out: impl Into<Vec<u8>>) -> Self {
        Ran {
            out: out.into(),
            status: 1,
        }
    }
}

fn int(w: Option<&impl AsRef<str>>) -> Option<i32> {
    w?.as_ref().parse().ok()
}

impl<D: ShellDevice> Shell<D> {
    fn new(device: D) -> Self {
        Shell {
            device,
            files: HashMap::new(),
            current: None,
            actions: 0,
            truth_log: None,
        }
    }

    fn observation(&mut self) -> Option<&Observation> {
        if self.current.is_none() {
            self.current = self.device.observe().ok();
        }
        self.current.as_ref()
    }

    /// An action: the screen changes, the observation is stale.
    fn acted(&mut self, r: Result<(), DeviceError>, what: &str) -> Ran {
        self.current = None;
        self.actions += 1;
        match r {
            Ok(()) => Ran::ok(Vec::new()),
            Err(DeviceError::Fatal(m)) => Ran::fail(format!("Error: {what}: {m}\n")),
            // A command that timed out on a phone prints nothing and returns late.
            Err(_) => Ran::fail(Vec::new()),
        }
    }

    /// Runs a whole command line.
    fn run_line(&mut self, line: &str) -> Vec<u8> {
        let cmds = match split(line) {
            Ok(c) => c,
            Err(e) => return format!("/system/bin/sh: syntax error: {e}\n").into_bytes(),
        };
        // `input tap X Y` followed by `input text`s (or an IME broadcast) in the same
        // line is one typing action, as the ADB device sends it.
        if let Some(r) = self.try_type_at(&cmds) {
            return r.out;
        }
        let mut out = Vec::new();
        let mut status = 0;
        for c in &cmds {
            let skip = match c.joined_by {
                Some("&&") => status != 0,
                Some("||") => status == 0,
                _ => false,
            };
            if skip {
                continue;
            }
            let r = self.run(&c.words);
            status = r.status;
            let to_null = c
                .redirects
                .iter()
                .any(|(fd, f)| fd.starts_with('1') && f == "/dev/null");
            if !to_null {
                out.extend_from_slice(&r.out);
            }
        }
        out
    }

    fn try_type_at(&mut self, cmds: &[SimpleCommand]) -> Option<Ran> {
        let (first, rest) = cmds.split_first()?;
        let w = &first.words;
        if rest.is_empty() || w.len() != 4 || w[0] != "input" || w[1] != "tap" {
            return None;
        }
        let (x, y) = (int(w.get(2))?, int(w.get(3))?);
        let mut text = String::new();
        for c in rest {
            let w = &c.words;
            match w.iter().map(String::as_str).collect::<Vec<_>>().as_slice() {
                ["input", "text", t] => text.push_str(&input_text_decode(t)),
                ["am", "broadcast", "-a", "ADB_INPUT_B64", "--es", "msg", b] => {
                    let bytes = base64::engine::general_purpose::STANDARD.decode(b).ok()?;
                    text.push_str(&String::from_utf8(bytes).ok()?);
                }
                _ => return None,
            }
        }
        let r = self.device.type_at(x, y, &text);
        Some(self.acted(r, "input text"))
    }

    fn run(&mut self, words: &[String]) -> Ran {
        let mut w: Vec<&str> = words.iter().map(String::as_str).collect();
        // `input [SOURCE] COMMAND ...`: the input source (DroidBot sends
        // `input touchscreen swipe`) does not change what the simulator does.
        if w.first() == Some(&"input") && w.get(1).is_some_and(|s| INPUT_SOURCES.contains(s)) {
            w.remove(1);
        }
        match w.as_slice() {
            [] => Ran::ok(Vec::new()),
            ["echo", rest @ ..] => Ran::ok(format!("{}\n", rest.join(" "))),
            ["rm", args @ ..] => {
                for a in args.iter().filter(|a| !a.starts_with('-')) {
                    self.files.remove(*a);
                }
                Ran::ok(Vec::new())
            }
            ["cat", path] => match self.files.get(*path) {
                Some(b) => Ran::ok(b.clone()),
                None => Ran::fail(format!("cat: {path}: No such file or directory\n")),
            },
            ["uiautomator", "dump", args @ ..] => {
                let path = args
                    .iter()
                    .find(|a| !a.starts_with('-'))
                    .copied()
                    .unwrap_or("/sdcard/window_dump.xml")
                    .to_string();
                self.current = None;
                match self.device.observe() {
                    Ok(obs) => {
                        self.log_truth();
                        let xml = obs.xml.clone().into_bytes();
                        self.current = Some(obs);
                        if path == "/dev/tty" || path == "/dev/stdout" {
                            let mut out = xml;
                            out.extend_from_slice(
                                format!("UI hierchary dumped to: {path}\n").as_bytes(),
                            );
                            return Ran::ok(out);
                        }
                        self.files.insert(path.clone(), xml);
                        Ran::ok(format!("UI hierchary dumped to: {path}\n"))
                    }
                    // uiautomator reports its failures on stdout and exits 0.
                    Err(_) => Ran::ok("ERROR: could not get idle state.\n"),
                }
            }
            ["screencap" | "/system/bin/screencap", "-p"] => {
                let shot = match self.observation() {
                    Some(o) => o.screenshot.clone(),
                    None => self.device.screenshot(),
                };
                Ran::ok(shot.unwrap_or_default())
            }
            ["dumpsys", "activity", "activities" | "a", ..] => Ran::ok(self.dumpsys_activities()),
            ["dumpsys", "window", ..] => Ran::ok(self.dumpsys_window()),
            ["wm", "size"] => {
                let (w, h) = self.device.screen_size();
                Ran::ok(format!("Physical size: {w}x{h}\n"))
            }
            ["ime", "list", "-s", ..] => Ran::ok("com.android.inputmethod.latin/.LatinIME\n"),
            ["settings", "get", "secure", "default_input_method"] => {
                Ran::ok("com.android.inputmethod.latin/.LatinIME\n")
            }
            ["getprop", "ro.build.version.sdk"] => Ran::ok("34\n"),
            ["getprop", "ro.build.version.release"] => Ran::ok("14\n"),
            ["getprop", "ro.product.model"] => Ran::ok("sage_sim\n"),
            ["cmd", "package", "resolve-activity", args @ ..] => {
                let pkg = args.last().copied().unwrap_or("");
                match self.device.launcher_activity() {
                    Some(a) if pkg == self.device.package() => Ran::ok(format!(
                        "priority=0 preferredOrder=0 match=0x108000 specificIndex=-1 isDefault=false\n{pkg}/{a}\n"
                    )),
                    _ => Ran::fail("No activity found\n"),
                }
            }
            ["input", "tap", ..] => match (int(w.get(2)), int(w.get(3))) {
                (Some(x), Some(y)) => {
                    let r = self.device.tap(x, y);
                    self.acted(r, "input tap")
                }
                _ => Ran::fail("Error: Invalid arguments for command: tap\n"),
            },
            ["input", "swipe", ..] => {
                let n: Vec<Option<i32>> = w[2..].iter().map(|s| s.parse().ok()).collect();
                match n.as_slice() {
                    [Some(x1), Some(y1), Some(x2), Some(y2), rest @ ..] => {
                        let ms = rest.first().copied().flatten().unwrap_or(300);
                        let r = if x1 == x2 && y1 == y2 && ms >= 500 {
                            self.device.long_press(*x1, *y1)
                        } else {
                            self.device.swipe(*x1, *y1, *x2, *y2)
                        };
                        self.acted(r, "input swipe")
                    }
                    _ => Ran::fail("Error: Invalid arguments for command: swipe\n"),
                }
            }
            ["input", "keyevent", code] => match keycode(code) {
                Some(c) => {
                    let r = self.device.key(c);
                    self.acted(r, "input keyevent")
                }
                None => Ran::fail(format!("Error: Unknown keycode {code}\n")),
            },
            ["input", "text", t] => {
                let r = self.device.input_text(&input_text_decode(t));
                self.acted(r, "input text")
            }
            ["am", "broadcast", "-a", "ADB_INPUT_B64", "--es", "msg", b] => {
                let text = base64::engine::general_purpose::STANDARD
                    .decode(b)
                    .ok()
                    .and_then(|v| String::from_utf8(v).ok());
                match text {
                    Some(t) => {
                        let r = self.device.input_text(&t);
                        let mut ran = self.acted(r, "broadcast");
                        ran.out = b"Broadcasting: Intent { act=ADB_INPUT_B64 flg=0x400000 (has extras) }\nBroadcast completed: result=0\n".to_vec();
                        ran
                    }
                    None => Ran::fail("Error: bad base64 message\n"),
                }
            }
            [
                "am",
                "broadcast",
                "-a",
                "DROIDBOT_INPUT_TEXT",
                "--es",
                "text",
                t,
                "--ei",
                "mode",
                m,
            ] => {
                // DroidBot's IME: spaces are sent as "--"; mode 0 sets, 1 appends.
                let text = t.replace("--", " ");
                let r = match *m {
                    "0" => self.device.set_text(&text),
                    "1" => self.device.input_text(&text),
                    _ => return Ran::fail(format!("Error: bad mode {m}\n")),
                };
                let mut ran = self.acted(r, "broadcast");
                if ran.status == 0 {
                    ran.out = b"Broadcasting: Intent { act=DROIDBOT_INPUT_TEXT flg=0x400000 (has extras) }\nBroadcast completed: result=0\n".to_vec();
                }
                ran
            }
            ["am", "start", args @ ..] => {
                let stop = args.contains(&"-S");
                // `-n PKG/ACT`, or the component as the intent's last word
                // (`am start PKG/ACT`, as DroidBot's start intent is written).
                let comp = args
                    .iter()
                    .position(|a| *a == "-n")
                    .and_then(|i| args.get(i + 1))
                    .or_else(|| {
                        args.last()
                            .filter(|a| !a.starts_with('-') && a.contains('/'))
                    })
                    .copied();
                let Some((pkg, act)) = comp.and_then(|c| c.split_once('/')) else {
                    return Ran::fail(
                        "Error: Activity not started, no component given (-n PKG/ACT)\n",
                    );
                };
                let mut out = String::new();
                if stop {
                    let _ = writeln!(out, "Stopping: {pkg}");
                }
                let _ = writeln!(out, "Starting: Intent {{ cmp={pkg}/{act} }}");
                let r = self.device.am_start(pkg, Some(act), stop);
                let mut ran = self.acted(r, "am start");
                // Only a refused start says so; a command that timed out prints nothing.
                if !ran.out.is_empty() {
                    let _ = writeln!(
                        out,
                        "Error type 3\nError: Activity class {{{pkg}/{act}}} does not exist."
                    );
                }
                ran.out = out.into_bytes();
                ran
            }
            ["am", "force-stop", pkg] => {
                let r = self.device.force_stop(pkg);
                self.acted(r, "am force-stop")
            }
            ["monkey", "-p", pkg, ..] => {
                let r = self.device.am_start(pkg, None, false);
                let mut ran = self.acted(r, "monkey");
                // A refused start says so (Fatal carries a message); a timeout prints nothing.
                ran.out = if ran.status == 0 {
                    b"Events injected: 1\n## Network stats: elapsed time=12ms (0ms mobile, 0ms wifi, 12ms not connected)\n".to_vec()
                } else if ran.out.is_empty() {
                    Vec::new()
                } else {
                    b"** No activities found to run, monkey aborted.\n".to_vec()
                };
                ran
            }
            [cmd, ..] => Ran {
                out: format!("/system/bin/sh: {cmd}: inaccessible or not found\n").into_bytes(),
                status: 127,
            },
        }
    }

    /// One line of `--truth-log` for the observation just taken: the commands that
    /// acted so far and the truth of what was dumped.
    fn log_truth(&mut self) {
        let Some(w) = self.truth_log.as_mut() else {
            return;
        };
        let Some((screen, functional)) = self.device.truth() else {
            return;
        };
        let line = serde_json::json!({
            "actions": self.actions,
            "screen": screen,
            "functional": functional,
        });
        if writeln!(w, "{line}").and_then(|()| w.flush()).is_err() {
            eprintln!("sage adbd: the truth log could not be written; it stops here");
            self.truth_log = None;
        }
    }

    fn focus_now(&mut self) -> (String, String) {
        if let Some(o) = self.observation() {
            if let (Some(p), Some(a)) = (&o.package, &o.activity) {
                return (p.clone(), a.clone());
            }
        }
        self.device.focus()
    }

    /// `dumpsys activity activities` in the Android 14 layout: every task with its
    /// activity records (`* Hist #N`, the top first), the top task first.
    fn dumpsys_activities(&mut self) -> String {
        let (pkg, act) = self.focus_now();
        let rec = format!("ActivityRecord{{5e1a2b3 u0 {pkg}/{act} t17}}");
        let mut tasks = self.device.tasks();
        // The observation decides what is on top (a stale dump shows an earlier screen).
        if tasks.first().and_then(|t| t.first()) != Some(&(pkg.clone(), act.clone())) {
            tasks = vec![vec![(pkg.clone(), act.clone())]];
        }
        let mut out = String::from(
            "ACTIVITY MANAGER ACTIVITIES (dumpsys activity activities)\n\
             Display #0 (activities from top to bottom):\n",
        );
        let app = self.device.package();
        for (k, task) in tasks.iter().enumerate() {
            let owner = task.last().map_or("", |(p, _)| p.as_str());
            // Task ids stay with their task: the app's is 17 whatever is above it.
            let id = if owner == app { 17 } else { 18 + k };
            let _ = writeln!(
                out,
                "  * Task{{4c3b2a{k} #{id} type=standard A=10123:{owner} U=0 visible={} sz={}}}",
                k == 0,
                task.len()
            );
            if k == 0 {
                let _ = writeln!(out, "    topResumedActivity={rec}");
            }
            for (i, (p, a)) in task.iter().enumerate() {
                let n = task.len() - 1 - i;
                let _ = writeln!(
                    out,
                    "    * Hist  #{n}: ActivityRecord{{5e1a2{id:02}{i} u0 {p}/{a} t{id}}}\n      packageName={p} processName={p}\n      state={}",
                    if k == 0 && i == 0 {
                        "RESUMED"
                    } else {
                        "STOPPED"
                    }
                );
            }
        }
        let _ = write!(
            out,
            "\n  Resumed activities in task display areas (from top to bottom):\n    Resumed: {rec}\n\n  ResumedActivity: {rec}\n"
        );
        out
    }

    /// `dumpsys window windows` in the Android 14 layout.
    fn dumpsys_window(&mut self) -> String {
        let (pkg, act) = self.focus_now();
        format!(
            "WINDOW MANAGER WINDOWS (dumpsys window windows)\n\
             \x20 Window #3 Window{{8a9b0c1 u0 {pkg}/{act}}}:\n\
             \x20   mDisplayId=0 rootTaskId=17 package={pkg} appop=NONE\n\n\
             \x20 mCurrentFocus=Window{{8a9b0c1 u0 {pkg}/{act}}}\n\
             \x20 mFocusedApp=ActivityRecord{{5e1a2b3 u0 {pkg}/{act} t17}}\n"
        )
    }
}

/// The device banner sent in `CNXN`.
const BANNER: &[u8] = b"device::ro.product.name=sage_sim;ro.product.model=sage_sim;ro.product.device=sage_sim;features=cmd";

/// One open stream: output not yet written, and whether our `CLSE` was sent.
struct Stream {
    remote: u32,
    pending: std::collections::VecDeque<Vec<u8>>,
}

/// Serves one adb server connection until it closes.
fn serve_connection<D: ShellDevice>(sock: TcpStream, shell: &Mutex<Shell<D>>) -> io::Result<()> {
    let _ = sock.set_nodelay(true);
    let mut reader = BufReader::new(sock.try_clone()?);
    let mut writer = BufWriter::new(sock);
    let mut check_crc = true;
    let mut max_payload = 4096usize;
    let mut streams: HashMap<u32, Stream> = HashMap::new();
    let mut next_id: u32 = 1;
    loop {
        let m = match Message::read_from(&mut reader, check_crc) {
            Ok(m) => m,
            Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => return Ok(()),
            Err(e) => return Err(e),
        };
        match m.command {
            A_CNXN => {
                check_crc = m.arg0 < A_VERSION;
                max_payload = (m.arg1.clamp(4096, MAX_PAYLOAD)) as usize;
                streams.clear();
                Message::new(A_CNXN, m.arg0.min(A_VERSION), MAX_PAYLOAD, BANNER.to_vec())
                    .write_to(&mut writer)?;
            }
            A_OPEN => {
                let local = m.arg0;
                let service = String::from_utf8_lossy(&m.data)
                    .trim_end_matches('\0')
                    .to_string();
                let cmd = service
                    .strip_prefix("shell:")
                    .or_else(|| service.strip_prefix("exec:"))
                    .filter(|c| !c.is_empty());
                let Some(cmd) = cmd else {
                    // Interactive shells, sync, reboot...: not offered.
                    Message::new(A_CLSE, 0, local, Vec::new()).write_to(&mut writer)?;
                    continue;
                };
                let out = shell
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .run_line(cmd);
                let id = next_id;
                next_id = next_id.wrapping_add(1).max(1);
                Message::new(A_OKAY, id, local, Vec::new()).write_to(&mut writer)?;
                let mut pending: std::collections::VecDeque<Vec<u8>> =
                    out.chunks(max_payload).map(<[u8]>::to_vec).collect();
                match pending.pop_front() {
                    Some(first) => {
                        Message::new(A_WRTE, id, local, first).write_to(&mut writer)?;
                        streams.insert(
                            id,
                            Stream {
                                remote: local,
                                pending,
                            },
                        );
                    }
                    None => Message::new(A_CLSE, id, local, Vec::new()).write_to(&mut writer)?,
                }
            }
            A_OKAY => {
                let id = m.arg1;
                if let Some(s) = streams.get_mut(&id) {
                    if let Some(chunk) = s.pending.pop_front() {
                        Message::new(A_WRTE, id, s.remote, chunk).write_to(&mut writer)?;
                    } else {
                        Message::new(A_CLSE, id, s.remote, Vec::new()).write_to(&mut writer)?;
                        streams.remove(&id);
                    }
                }
            }
            A_WRTE => {
                // Input on a stream (stdin): acknowledged and ignored.
                Message::new(A_OKAY, m.arg1, m.arg0, Vec::new()).write_to(&mut writer)?;
            }
            A_CLSE => {
                streams.remove(&m.arg1);
            }
            // AUTH (never asked for: this device trusts every host), SYNC, STLS.
            _ => {}
        }
    }
}

/// A running simulated adbd.
#[derive(Debug)]
pub struct Adbd {
    port: u16,
    stop: Arc<AtomicBool>,
}

impl Adbd {
    /// The TCP port it listens on.
    pub fn port(&self) -> u16 {
        self.port
    }
}

impl Drop for Adbd {
    /// Stops accepting connections (open ones end when the host closes them).
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        let _ = TcpStream::connect(("127.0.0.1", self.port));
    }
}

/// Starts serving `device` on `listener` in background threads (one per connection;
/// the adb server holds one per `adb connect`). Commands from all connections run one
/// at a time on the one device.
pub fn spawn<D: ShellDevice + 'static>(listener: TcpListener, device: D) -> io::Result<Adbd> {
    spawn_logging(listener, device, None)
}

/// [`spawn`], writing one JSON line per `uiautomator dump` to `truth_log`:
/// `{"actions": N, "screen": ID, "functional": BOOL}` (N: the commands that acted on the
/// device before the dump), when the device knows its truth ([`ShellDevice::truth`]).
pub fn spawn_logging<D: ShellDevice + 'static>(
    listener: TcpListener,
    device: D,
    truth_log: Option<Box<dyn io::Write + Send>>,
) -> io::Result<Adbd> {
    let port = listener.local_addr()?.port();
    let stop = Arc::new(AtomicBool::new(false));
    let mut sh = Shell::new(device);
    sh.truth_log = truth_log;
    let shell = Arc::new(Mutex::new(sh));
    let stop2 = Arc::clone(&stop);
    std::thread::spawn(move || {
        for conn in listener.incoming() {
            if stop2.load(Ordering::SeqCst) {
                break;
            }
            let Ok(sock) = conn else { continue };
            let shell = Arc::clone(&shell);
            std::thread::spawn(move || {
                if let Err(e) = serve_connection(sock, &shell) {
                    eprintln!("sage adbd: connection ended: {e}");
                }
            });
        }
    });
    Ok(Adbd { port, stop })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scripted device that records what it was asked to do.
    #[derive(Default)]
    struct Fake {
        log: Arc<Mutex<Vec<String>>>,
        observes: u32,
        fail_next_dump: bool,
    }

    impl ShellDevice for Fake {
        fn package(&self) -> String {
            "com.example".into()
        }
        fn launcher_activity(&self) -> Option<String> {
            Some(".Main".into())
        }
        fn screen_size(&self) -> (u32, u32) {
            (1080, 2400)
        }
        fn observe(&mut self) -> Result<Observation, DeviceError> {
            if std::mem::take(&mut self.fail_next_dump) {
                return Err(DeviceError::Transient("not idle".into()));
            }
            self.observes += 1;
            Ok(Observation {
                xml: format!(
                    "<?xml version='1.0' ?><hierarchy rotation=\"0\"><node text=\"{}\"/></hierarchy>",
                    self.observes
                ),
                screenshot: Some(b"\x89PNG\r\n\x1a\n\0\r\n".to_vec()),
                package: Some("com.example".into()),
                activity: Some(".Main".into()),
                app_in_task: None,
            })
        }
        fn focus(&self) -> (String, String) {
            ("com.example".into(), ".Main".into())
        }
        fn screenshot(&mut self) -> Option<Vec<u8>> {
            None
        }
        fn tap(&mut self, x: i32, y: i32) -> Result<(), DeviceError> {
            self.log.lock().unwrap().push(format!("tap {x} {y}"));
            Ok(())
        }
        fn long_press(&mut self, x: i32, y: i32) -> Result<(), DeviceError> {
            self.log.lock().unwrap().push(format!("long {x} {y}"));
            Ok(())
        }
        fn swipe(&mut self, a: i32, b: i32, c: i32, d: i32) -> Result<(), DeviceError> {
            self.log
                .lock()
                .unwrap()
                .push(format!("swipe {a} {b} {c} {d}"));
            Ok(())
        }
        fn key(&mut self, code: u32) -> Result<(), DeviceError> {
            self.log.lock().unwrap().push(format!("key {code}"));
            Ok(())
        }
        fn type_at(&mut self, x: i32, y: i32, text: &str) -> Result<(), DeviceError> {
            self.log
                .lock()
                .unwrap()
                .push(format!("type {x} {y} {text}"));
            Ok(())
        }
        fn input_text(&mut self, text: &str) -> Result<(), DeviceError> {
            self.log.lock().unwrap().push(format!("text {text}"));
            Ok(())
        }
        fn am_start(&mut self, p: &str, a: Option<&str>, stop: bool) -> Result<(), DeviceError> {
            if a == Some(".Missing") {
                return Err(DeviceError::Fatal("not exported".into()));
            }
            self.log
                .lock()
                .unwrap()
                .push(format!("start {p} {a:?} {stop}"));
            Ok(())
        }
        fn force_stop(&mut self, p: &str) -> Result<(), DeviceError> {
            self.log.lock().unwrap().push(format!("stop {p}"));
            Ok(())
        }
        fn set_text(&mut self, t: &str) -> Result<(), DeviceError> {
            self.log.lock().unwrap().push(format!("set text {t}"));
            Ok(())
        }
        fn truth(&self) -> Option<(String, bool)> {
            Some((format!("s{}", self.observes), self.observes % 2 == 1))
        }
    }

    #[test]
    fn shell_commands_drive_the_device() {
        let log = Arc::new(Mutex::new(Vec::new()));
        let mut sh = Shell::new(Fake {
            log: Arc::clone(&log),
            ..Fake::default()
        });
        let out = String::from_utf8(sh.run_line(&super::super::dump::dump_command())).unwrap();
        assert!(
            out.starts_with("UI hierchary dumped to: /sdcard/sage_window_dump.xml\n<?xml"),
            "{out}"
        );
        // screencap and dumpsys reuse the dump's observation.
        let shot = sh.run_line("screencap -p");
        assert_eq!(shot, b"\x89PNG\r\n\x1a\n\0\r\n");
        let d = String::from_utf8(sh.run_line("dumpsys activity activities")).unwrap();
        assert_eq!(
            super::super::dumpsys::parse_activities(&d).map(|f| f.activity),
            Some(".Main".to_string())
        );
        assert_eq!(sh.device.observes, 1);
        sh.run_line("input tap 10 20");
        sh.run_line("input swipe 1 2 3 4 300");
        sh.run_line("input swipe 5 5 5 5 800");
        sh.run_line("input keyevent KEYCODE_BACK");
        sh.run_line(
            "input tap 7 8; input text 'it'\\''s%sfine'; input text '100%'; input text 's'",
        );
        sh.run_line("am start -S -n com.example/.Main");
        sh.run_line("monkey -p com.example -c android.intent.category.LAUNCHER 1");
        sh.run_line("am force-stop com.example");
        let err = String::from_utf8(sh.run_line("am start -n com.example/.Missing")).unwrap();
        assert!(err.contains("does not exist"));
        assert_eq!(
            *log.lock().unwrap(),
            [
                "tap 10 20",
                "swipe 1 2 3 4",
                "long 5 5",
                "key 4",
                "type 7 8 it's fine100%s",
                "start com.example Some(\".Main\") true",
                "start com.example None false",
                "stop com.example",
            ]
        );
        // A failed dump exits 0 with the message real devices print, and writes no file.
        sh.device.fail_next_dump = true;
        let out = String::from_utf8(sh.run_line(&super::super::dump::dump_command())).unwrap();
        assert!(out.starts_with("ERROR: could not get idle state."), "{out}");
        assert!(out.contains("No such file"), "{out}");
        // Injection attempts are syntax errors, never a second command.
        let out =
            String::from_utf8(sh.run_line("input text a$(am force-stop com.example)")).unwrap();
        assert!(out.contains("syntax error"));
        assert_eq!(log.lock().unwrap().len(), 8);
    }

    /// A writer whose bytes a test reads back.
    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);

    impl io::Write for Shared {
        fn write(&mut self, b: &[u8]) -> io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn droidbot_commands_and_the_truth_log() {
        let log = Arc::new(Mutex::new(Vec::new()));
        let mut sh = Shell::new(Fake {
            log: Arc::clone(&log),
            ..Fake::default()
        });
        let truth = Shared::default();
        sh.truth_log = Some(Box::new(truth.clone()));
        sh.run_line("uiautomator dump /sdcard/window_dump.xml");
        // DroidBot's start intent names the component without -n; its IME sends spaces
        // as "--" and sets (mode 0) or appends (mode 1).
        let out = String::from_utf8(sh.run_line("am start com.example/.Main")).unwrap();
        assert!(out.contains("cmp=com.example/.Main"), "{out}");
        // DroidBot touches with a 200 ms drag at one point through the touchscreen source.
        sh.run_line("input touchscreen swipe 5 6 5 6 200");
        sh.run_line("input touchscreen swipe 5 6 5 6 500");
        let out = String::from_utf8(
            sh.run_line("am broadcast -a DROIDBOT_INPUT_TEXT --es text Hello--World --ei mode 0"),
        )
        .unwrap();
        assert!(out.contains("Broadcast completed"), "{out}");
        sh.run_line("am broadcast -a DROIDBOT_INPUT_TEXT --es text more --ei mode 1");
        let bad = String::from_utf8(
            sh.run_line("am broadcast -a DROIDBOT_INPUT_TEXT --es text x --ei mode 7"),
        )
        .unwrap();
        assert!(bad.contains("bad mode"), "{bad}");
        sh.run_line("uiautomator dump /dev/tty");
        assert_eq!(
            *log.lock().unwrap(),
            [
                "start com.example Some(\".Main\") false",
                "swipe 5 6 5 6",
                "long 5 6",
                "set text Hello World",
                "text more",
            ]
        );
        // One line per dump: the commands that acted before it, and its truth.
        let lines = String::from_utf8(truth.0.lock().unwrap().clone()).unwrap();
        let rows: Vec<serde_json::Value> = lines
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(rows.len(), 2, "{lines}");
        assert_eq!(rows[0]["actions"], 0);
        assert_eq!(rows[0]["screen"], "s1");
        assert_eq!(rows[0]["functional"], true);
        assert_eq!(rows[1]["actions"], 5);
        assert_eq!(rows[1]["screen"], "s2");
        assert_eq!(rows[1]["functional"], false);
    }

    #[test]
    fn protocol_handshake_and_stream() {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        let adbd = spawn(l, Fake::default()).unwrap();
        let mut s = TcpStream::connect(("127.0.0.1", adbd.port())).unwrap();
        s.set_read_timeout(Some(std::time::Duration::from_secs(5)))
            .unwrap();
        Message::new(A_CNXN, A_VERSION, 4096, b"host::features=shell_v2".to_vec())
            .write_to(&mut s)
            .unwrap();
        let c = Message::read_from(&mut s, false).unwrap();
        assert_eq!(c.command, A_CNXN);
        assert!(c.data.starts_with(b"device::"));
        Message::new(A_OPEN, 9, 0, b"exec:screencap -p\0".to_vec())
            .write_to(&mut s)
            .unwrap();
        let ok = Message::read_from(&mut s, false).unwrap();
        assert_eq!((ok.command, ok.arg1), (A_OKAY, 9));
        let w = Message::read_from(&mut s, false).unwrap();
        assert_eq!(w.command, A_WRTE);
        assert_eq!(w.data, b"\x89PNG\r\n\x1a\n\0\r\n");
        Message::new(A_OKAY, 9, ok.arg0, Vec::new())
            .write_to(&mut s)
            .unwrap();
        let c = Message::read_from(&mut s, false).unwrap();
        assert_eq!(c.command, A_CLSE);
        s.flush().unwrap();
        drop(adbd);
    }
}
