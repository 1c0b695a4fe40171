//! [`AdbDevice`]: the `Device` seam over adb, for real phones, emulators and the
//! simulated adbd.

use std::time::Duration;

use sage_explore::{Device, DeviceError, Observation};
use sage_graph::{Action, Point};

use super::dump::{DumpFailure, dump_command, keep_app_windows, read_dump_output};
use super::dumpsys::{
    StartResult, parse_activities, parse_am_start, parse_window, parse_wm_size, top_task_packages,
};
use super::server::{AdbError, AdbServer, undo_crlf};
use super::shell::{self, TypeCommand};

/// Settings of an [`AdbDevice`].
#[derive(Debug, Clone)]
pub struct AdbOptions {
    /// How many times a failed dump is tried again.
    pub dump_retries: u32,
    /// First back-off between dump attempts; doubled each time.
    pub backoff: Duration,
    /// Duration of a swipe, in milliseconds.
    pub swipe_ms: u32,
    /// Duration of a long press, in milliseconds.
    pub long_press_ms: u32,
    /// Take screenshots with `screencap -p`.
    pub screenshots: bool,
    /// How long dumps (or any command) may keep failing, with no success between, before
    /// the device counts as gone ([`DeviceError::Fatal`]): a run whose device died or
    /// never dumps ends within this time instead of retrying through its budget.
    pub give_up_after: Duration,
}

/// [`AdbOptions::give_up_after`] by default.
pub const GIVE_UP_AFTER: Duration = Duration::from_secs(20);

impl Default for AdbOptions {
    fn default() -> Self {
        AdbOptions {
            dump_retries: 4,
            backoff: Duration::from_millis(250),
            swipe_ms: 300,
            long_press_ms: 800,
            screenshots: true,
            give_up_after: GIVE_UP_AFTER,
        }
    }
}

/// The foreground package and activity, and whether the app under test has an
/// activity in the foreground task (`None`: unknown).
type Focus = (Option<String>, Option<String>, Option<bool>);

/// An Android device reached through an adb server, selected by serial
/// (`emulator-5554`, `R58M12ABCDE`, `127.0.0.1:5555`).
///
/// `observe` runs one shell command that deletes the previous dump file, dumps afresh
/// and prints it (see [`super::dump`] for the traps), then `exec:screencap -p` and
/// `dumpsys activity activities` (`dumpsys window` when that names no activity).
/// Actions are `input tap/swipe/keyevent/text`; text is quoted for the device shell and
/// non-ASCII text goes through the ADBKeyBoard IME when it is installed.
#[derive(Debug)]
pub struct AdbDevice {
    server: AdbServer,
    serial: String,
    package: String,
    activity: Option<String>,
    options: AdbOptions,
    /// Natural (rotation 0) screen size.
    natural_size: (u32, u32),
    /// Rotation of the last dump (0-3).
    rotation: u8,
    ime_available: bool,
    /// When the failures in a row began (dumps or commands; reset by any success).
    failing_since: std::cell::Cell<Option<std::time::Instant>>,
    ime_package: Option<String>,
    /// A restart was requested and not yet confirmed by an observation.
    restart_pending: bool,
    /// Events worth knowing about (retries, fallbacks), for the run log.
    notes: Vec<String>,
}

/// Whether adb refused a request because the device cannot be reached for now (`device
/// offline`, `device 'X' not found`, `no devices/emulators found`): the request never
/// reached the device, so nothing was done on it. An open device that disappears this
/// way was unplugged, or its adb connection or emulator restarts.
fn unreachable(e: &AdbError) -> bool {
    let AdbError::Refused { message, .. } = e else {
        return false;
    };
    let m = message.to_ascii_lowercase();
    m.contains("device offline")
        || (m.contains("device") && m.contains("not found"))
        || m.contains("no devices/emulators found")
}

/// adb's errors as device errors: an unreachable device is [`DeviceError::Offline`] (an
/// action it refused costs the run no step), other retryable failures are
/// [`DeviceError::Transient`], the rest [`DeviceError::Fatal`].
#[allow(clippy::needless_pass_by_value)] // used as `.map_err(map_err)`
fn map_err(e: AdbError) -> DeviceError {
    if unreachable(&e) {
        DeviceError::Offline(e.to_string())
    } else if e.is_transient() {
        DeviceError::Transient(e.to_string())
    } else {
        DeviceError::Fatal(e.to_string())
    }
}

impl AdbDevice {
    /// Opens device `serial` for the app `app` (`PKG` or `PKG/ACTIVITY`): checks that
    /// the server lists it as `device`, reads the screen size and the keyboard.
    pub fn open(
        server: AdbServer,
        serial: &str,
        app: &str,
        options: AdbOptions,
    ) -> Result<Self, DeviceError> {
        let (package, activity) = match app.split_once('/') {
            Some((p, a)) => (p.to_string(), Some(a.to_string())),
            None => (app.to_string(), None),
        };
        if package.is_empty()
            || !package
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'.' || b == b'_')
        {
            return Err(DeviceError::Fatal(format!(
                "--app {app:?}: expected PKG or PKG/ACTIVITY with a Java package name"
            )));
        }
        // A network serial (`HOST:PORT`) the server does not know yet is connected
        // (`adb connect`); an offline or authorizing device is waited for (about 20 s).
        // A network device still offline after a few waits (the server kept the
        // transport of a device that went away and came back, e.g. before a --resume)
        // is disconnected and connected again, once.
        let network = serial.contains(':');
        let mut tried_connect = false;
        let mut reconnected = false;
        let mut state = None;
        for attempt in 0..20 {
            state = server.device_state(serial).map_err(map_err)?;
            match state.as_deref() {
                Some("offline") if network && !reconnected && attempt >= 3 => {
                    reconnected = true;
                    let _ = server.disconnect_device(serial);
                    if let Err(e) = server.connect_device(serial) {
                        return Err(DeviceError::Fatal(format!("adb connect {serial}: {e}")));
                    }
                }
                None if network && !tried_connect => {
                    tried_connect = true;
                    if let Err(e) = server.connect_device(serial) {
                        return Err(DeviceError::Fatal(format!("adb connect {serial}: {e}")));
                    }
                }
                Some("device") | None => break,
                Some(_) => {}
            }
            std::thread::sleep(Duration::from_millis(100 * (attempt + 1)));
        }
        match state.as_deref() {
            Some("device") => {}
            Some(other) => {
                return Err(DeviceError::Fatal(format!(
                    "device {serial} is {other}, not ready (unlock it and accept the debugging prompt)"
                )));
            }
            None => {
                return Err(DeviceError::Fatal(format!(
                    "the adb server at {} does not list device {serial} (`adb devices`; for a network \
                     device run `adb connect {serial}` first)",
                    server.addr()
                )));
            }
        }
        let mut dev = AdbDevice {
            server,
            serial: serial.to_string(),
            package,
            activity,
            options,
            natural_size: (0, 0),
            rotation: 0,
            ime_available: false,
            ime_package: None,
            restart_pending: false,
            notes: Vec::new(),
            failing_since: std::cell::Cell::new(None),
        };
        if dev.activity.is_none() {
            // `am start -S -n` restarts in one command; it needs the launcher activity.
            let out = dev.sh_words(&[
                "cmd",
                "package",
                "resolve-activity",
                "--brief",
                "-c",
                "android.intent.category.LAUNCHER",
                &dev.package,
            ])?;
            dev.activity = out
                .lines()
                .rev()
                .find_map(|l| {
                    l.trim()
                        .strip_prefix(&format!("{}/", dev.package))
                        .map(str::to_string)
                })
                .filter(|a| !a.is_empty());
        }
        let size = dev.sh("wm size")?;
        dev.natural_size = parse_wm_size(&size).ok_or_else(|| {
            DeviceError::Fatal(format!(
                "device {serial}: cannot read `wm size` output {size:?}"
            ))
        })?;
        let imes = dev.sh("ime list -s")?;
        dev.ime_available = imes
            .lines()
            .any(|l| l.trim().starts_with("com.android.adbkeyboard/"));
        let default_ime = dev.sh("settings get secure default_input_method")?;
        dev.ime_package = default_ime
            .trim()
            .split_once('/')
            .map(|(p, _)| p.to_string())
            .filter(|p| !p.is_empty());
        Ok(dev)
    }

    /// Takes the notes gathered since the last call (dump retries, restarts that only
    /// brought the old task forward), for the run log.
    pub fn take_notes(&mut self) -> Vec<String> {
        std::mem::take(&mut self.notes)
    }

    fn sh(&self, cmd: &str) -> Result<String, DeviceError> {
        self.server
            .shell(&self.serial, cmd)
            .map_err(|e| self.failed(map_err(e)))
    }

    /// A retryable failure becomes fatal once failures have lasted
    /// [`AdbOptions::give_up_after`] with no successful dump between (other commands
    /// that succeed meanwhile, a restart, do not count: the run needs dumps).
    fn failed(&self, e: DeviceError) -> DeviceError {
        if !e.is_transient() {
            return e;
        }
        let now = std::time::Instant::now();
        let since = *self.failing_since.get().get_or_insert(now);
        self.failing_since.set(Some(since));
        if now.duration_since(since) >= self.options.give_up_after {
            return DeviceError::Fatal(format!(
                "device {}: every dump and command failed for {:.1} s, giving up (the device \
                 is gone or cannot dump its screen); last error: {e}",
                self.serial,
                now.duration_since(since).as_secs_f64()
            ));
        }
        e
    }

    fn sh_words(&self, words: &[&str]) -> Result<String, DeviceError> {
        let line = shell::command(words).map_err(|e| DeviceError::Fatal(e.to_string()))?;
        self.sh(&line)
    }

    /// One dump, retried with back-off on the failures that exit 0.
    fn dump(&mut self) -> Result<String, DeviceError> {
        let mut wait = self.options.backoff;
        let mut last: Option<DumpFailure> = None;
        for attempt in 0..=self.options.dump_retries {
            if attempt > 0 {
                std::thread::sleep(wait);
                wait *= 2;
            }
            let out = self.sh(&dump_command())?;
            match read_dump_output(&out) {
                Ok(xml) => {
                    self.failing_since.set(None);
                    if let Some(f) = &last {
                        self.notes
                            .push(format!("dump succeeded after {attempt} retries ({f})"));
                    }
                    return Ok(xml.to_string());
                }
                Err(f) => last = Some(f),
            }
        }
        let f = last.map_or_else(String::new, |f| f.to_string());
        Err(self.failed(DeviceError::Transient(format!(
            "device {}: uiautomator dump failed {} times: {f}",
            self.serial,
            self.options.dump_retries + 1
        ))))
    }

    /// The screenshot, `None` when there is none; a reply over its cap (a peer that
    /// streams without end) is an error, not a missing screenshot.
    fn screenshot(&self) -> Result<Option<Vec<u8>>, DeviceError> {
        if !self.options.screenshots {
            return Ok(None);
        }
        const PNG: &[u8] = b"\x89PNG\r\n\x1a\n";
        match self.server.exec(&self.serial, "screencap -p") {
            Ok(b) if b.starts_with(PNG) => Ok(Some(b)),
            Ok(b) if b.is_empty() => Ok(None),
            Err(e @ AdbError::TooLarge { .. }) => Err(map_err(e)),
            // Old devices without `exec:`: the legacy shell's pty turned LF into CRLF.
            _ => {
                let b = match self.server.run(&self.serial, "shell:screencap -p") {
                    Ok(b) => b,
                    Err(e @ AdbError::TooLarge { .. }) => return Err(map_err(e)),
                    Err(_) => return Ok(None),
                };
                let fixed = if b.starts_with(b"\x89PNG\r\r\n") {
                    undo_crlf(&b)
                } else {
                    b
                };
                Ok(fixed.starts_with(PNG).then_some(fixed))
            }
        }
    }

    /// The foreground package and activity, and whether the app under test has an
    /// activity in the foreground task.
    fn foreground(&self) -> Result<Focus, DeviceError> {
        let acts = self.sh("dumpsys activity activities")?;
        let in_task = top_task_packages(&acts).map(|ps| ps.contains(&self.package));
        let fg = match parse_activities(&acts) {
            Some(fg) => Some(fg),
            None => parse_window(&self.sh("dumpsys window windows")?),
        };
        Ok(match fg {
            Some(f) => (Some(f.package), Some(f.activity), in_task),
            None => (None, None, in_task),
        })
    }

    fn start_app(&mut self, force_stop: bool) -> Result<(), DeviceError> {
        let pkg = self.package.clone();
        if let Some(act) = self.activity.clone() {
            {
                let comp = format!("{pkg}/{act}");
                let words: Vec<&str> = if force_stop {
                    vec!["am", "start", "-S", "-n", &comp]
                } else {
                    vec!["am", "start", "-n", &comp]
                };
                let out = self.sh_words(&words)?;
                match parse_am_start(&out) {
                    StartResult::BroughtToFront if force_stop => {
                        // `-S` did not stop it (a foreground service, a slow stop):
                        // stop it explicitly and start once more.
                        self.notes.push(format!(
                            "restart of {pkg} only brought the old task forward; stopping it again"
                        ));
                        self.sh_words(&["am", "force-stop", &pkg])?;
                        let out = self.sh_words(&["am", "start", "-n", &comp])?;
                        if let StartResult::Failed(m) = parse_am_start(&out) {
                            return Err(DeviceError::Fatal(format!("am start {comp}: {m}")));
                        }
                    }
                    StartResult::Started | StartResult::BroughtToFront => {}
                    StartResult::Failed(m) => {
                        return Err(DeviceError::Fatal(format!("am start {comp}: {m}")));
                    }
                }
            }
        } else {
            {
                if force_stop {
                    self.sh_words(&["am", "force-stop", &pkg])?;
                }
                let out = self.sh_words(&[
                    "monkey",
                    "-p",
                    &pkg,
                    "-c",
                    "android.intent.category.LAUNCHER",
                    "1",
                ])?;
                if out.contains("No activities found") || out.contains("monkey aborted") {
                    return Err(DeviceError::Fatal(format!(
                        "{pkg} has no launcher activity on {}",
                        self.serial
                    )));
                }
            }
        }
        Ok(())
    }
}

impl Device for AdbDevice {
    fn app_package(&self) -> &str {
        &self.package
    }

    fn screen_size(&self) -> (u32, u32) {
        let (w, h) = self.natural_size;
        if self.rotation % 2 == 1 {
            (h, w)
        } else {
            (w, h)
        }
    }

    fn observe(&mut self) -> Result<Observation, DeviceError> {
        let raw = self.dump()?;
        let xml = keep_app_windows(&raw, self.ime_package.as_deref()).map_err(|e| {
            DeviceError::Transient(format!("device {}: unreadable dump: {e}", self.serial))
        })?;
        self.rotation = rotation_of(&xml);
        let screenshot = self.screenshot()?;
        let (package, activity, app_in_task) = self.foreground()?;
        if self.restart_pending {
            self.restart_pending = false;
            if package.as_deref() != Some(self.package.as_str()) {
                self.notes.push(format!(
                    "after the restart the foreground is {}, not {}",
                    package.as_deref().unwrap_or("unknown"),
                    self.package
                ));
            }
        }
        Ok(Observation {
            xml,
            screenshot,
            package,
            activity,
            app_in_task,
        })
    }

    fn perform(&mut self, action: &Action) -> Result<(), DeviceError> {
        match action {
            Action::Tap { target } => {
                let (x, y) = input_point(target.bounds.center());
                self.sh_words(&["input", "tap", &x, &y])?;
            }
            Action::LongPress { target } => {
                let (x, y) = input_point(target.bounds.center());
                let ms = self.options.long_press_ms.to_string();
                self.sh_words(&["input", "swipe", &x, &y, &x, &y, &ms])?;
            }
            Action::Swipe { from, to, .. } => {
                let (x1, y1) = input_point(*from);
                let (x2, y2) = input_point(*to);
                let ms = self.options.swipe_ms.to_string();
                self.sh_words(&["input", "swipe", &x1, &y1, &x2, &y2, &ms])?;
            }
            Action::TypeText { target, text } => {
                let cmds = shell::type_text_commands(text, self.ime_available)
                    .map_err(|e| DeviceError::Fatal(format!("device {}: {e}", self.serial)))?;
                // Focus the field and type, in one command line: one device operation.
                let (x, y) = input_point(target.bounds.center());
                let mut line = shell::command(&["input", "tap", &x, &y])
                    .map_err(|e| DeviceError::Fatal(e.to_string()))?;
                for c in &cmds {
                    if let TypeCommand::ImeBroadcast(_) = c {
                        self.notes
                            .push("typed non-ASCII text through the ADBKeyBoard IME".into());
                    }
                    line.push_str("; ");
                    line.push_str(c.line());
                }
                self.sh(&line)?;
            }
            Action::Back => {
                self.sh("input keyevent 4")?;
            }
            Action::Home => {
                self.sh("input keyevent 3")?;
            }
            Action::Launch { package, activity } => match activity {
                Some(a) => {
                    let comp = format!("{package}/{a}");
                    let out = self.sh_words(&["am", "start", "-n", &comp])?;
                    if let StartResult::Failed(m) = parse_am_start(&out) {
                        return Err(DeviceError::Fatal(format!("am start {comp}: {m}")));
                    }
                }
                None => {
                    self.sh_words(&[
                        "monkey",
                        "-p",
                        package,
                        "-c",
                        "android.intent.category.LAUNCHER",
                        "1",
                    ])?;
                }
            },
        }
        Ok(())
    }

    fn restart_app(&mut self) -> Result<(), DeviceError> {
        self.start_app(true)?;
        self.restart_pending = true;
        Ok(())
    }

    fn stop_app(&mut self) -> Result<(), DeviceError> {
        let package = self.package.clone();
        self.sh_words(&["am", "force-stop", &package])?;
        Ok(())
    }
}

/// `input` coordinates of a point (negative ones clamped to the screen edge).
fn input_point(p: Point) -> (String, String) {
    (p.x.max(0).to_string(), p.y.max(0).to_string())
}

/// The `rotation` attribute of a dump's `<hierarchy>` (0 when absent).
fn rotation_of(xml: &str) -> u8 {
    let Some(i) = xml.find("<hierarchy") else {
        return 0;
    };
    let head = &xml[i..xml[i..].find('>').map_or(xml.len(), |e| i + e)];
    head.split("rotation=\"")
        .nth(1)
        .and_then(|r| r.split('"').next())
        .and_then(|r| r.parse().ok())
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Read, Write};
    use std::net::{SocketAddr, TcpListener};
    use std::sync::{Arc, Mutex};

    use sage_graph::{Bounds, ControlPathId, Target};

    fn data(name: &str) -> String {
        let p = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/");
        std::fs::read_to_string(format!("{p}{name}")).unwrap()
    }

    fn read_request(s: &mut std::net::TcpStream) -> Option<String> {
        let mut len = [0u8; 4];
        s.read_exact(&mut len).ok()?;
        let n = usize::from_str_radix(std::str::from_utf8(&len).ok()?, 16).ok()?;
        let mut req = vec![0u8; n];
        s.read_exact(&mut req).ok()?;
        String::from_utf8(req).ok()
    }

    /// A fake adb server for device `emu` whose shell answers with `answer(command)`;
    /// every command is logged.
    fn fake_server(
        answer: impl Fn(&str) -> Vec<u8> + Send + 'static,
    ) -> (AdbServer, Arc<Mutex<Vec<String>>>) {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr: SocketAddr = l.local_addr().unwrap();
        let log = Arc::new(Mutex::new(Vec::new()));
        let log2 = Arc::clone(&log);
        std::thread::spawn(move || {
            for conn in l.incoming() {
                let Ok(mut s) = conn else { continue };
                let Some(req) = read_request(&mut s) else {
                    continue;
                };
                if req == "host:devices" {
                    let body = "emu\tdevice\n";
                    let _ = write!(s, "OKAY{:04x}{body}", body.len());
                    continue;
                }
                assert_eq!(req, "host:transport:emu");
                let _ = s.write_all(b"OKAY");
                let Some(svc) = read_request(&mut s) else {
                    continue;
                };
                let cmd = svc.split_once(':').map_or("", |(_, c)| c).to_string();
                log2.lock().unwrap().push(cmd.clone());
                let _ = s.write_all(b"OKAY");
                let _ = s.write_all(&answer(&cmd));
            }
        });
        (AdbServer::new(addr), log)
    }

    #[test]
    fn dumps_that_never_succeed_end_with_a_fatal_error_in_bounded_time() {
        let (server, _) = fake_server(move |cmd| {
            let text = match cmd {
                "wm size" => data("dumpsys/wm_size.txt"),
                c if c == dump_command() => data("uiautomator/idle_error.txt"),
                _ => String::new(),
            };
            text.into_bytes()
        });
        let opts = AdbOptions {
            backoff: Duration::from_millis(1),
            give_up_after: Duration::from_millis(300),
            screenshots: false,
            ..AdbOptions::default()
        };
        let mut dev = AdbDevice::open(server, "emu", "com.example.notes/.Main", opts).unwrap();
        let t = std::time::Instant::now();
        let mut calls = 0;
        let e = loop {
            calls += 1;
            match dev.observe() {
                Err(e @ DeviceError::Fatal(_)) => break e,
                Err(_) => assert!(calls < 10_000, "never gave up"),
                Ok(_) => panic!("a failing dump was accepted"),
            }
        };
        assert!(t.elapsed() < Duration::from_secs(10), "{:?}", t.elapsed());
        let msg = e.to_string();
        assert!(
            msg.contains("device emu") && msg.contains("giving up"),
            "{msg}"
        );
        assert!(msg.contains("idle state"), "{msg}");
    }

    #[test]
    fn traps_of_a_real_device_are_handled() {
        let dumps = Arc::new(Mutex::new(0));
        let d2 = Arc::clone(&dumps);
        let (server, log) = fake_server(move |cmd| {
            let text = match cmd {
                c if c.starts_with("cmd package resolve-activity") => "priority=0\ncom.example.notes/.ui.MainActivity\n".to_string(),
                "wm size" => data("dumpsys/wm_size.txt"),
                "ime list -s" => "com.google.android.inputmethod.latin/com.android.inputmethod.latin.LatinIME\ncom.android.adbkeyboard/.AdbIME\n".into(),
                "settings get secure default_input_method" => "com.google.android.inputmethod.latin/com.android.inputmethod.latin.LatinIME\n".into(),
                c if c == dump_command() => {
                    let mut n = d2.lock().unwrap();
                    *n += 1;
                    // The first dump fails the way real devices do: exit 0, a message.
                    if *n == 1 { data("uiautomator/idle_error.txt") } else { data("uiautomator/multiwindow_ok.txt") }
                }
                "screencap -p" => "\u{89}PNG".into(),
                "dumpsys activity activities" => data("dumpsys/activities_android13.txt"),
                c if c.starts_with("am start -S") => data("dumpsys/am_start_brought_to_front.txt"),
                c if c.starts_with("am start") => data("dumpsys/am_start_ok.txt"),
                _ => String::new(),
            };
            text.into_bytes()
        });
        let opts = AdbOptions {
            backoff: Duration::from_millis(1),
            ..AdbOptions::default()
        };
        let mut dev = AdbDevice::open(server, "emu", "com.example.notes", opts).unwrap();
        assert_eq!(dev.activity.as_deref(), Some(".ui.MainActivity"));
        let obs = dev.observe().unwrap();
        // Retried once; the keyboard and the status bar are gone, the permission dialog stays.
        assert_eq!(*dumps.lock().unwrap(), 2);
        assert!(!obs.xml.contains("inputmethod") && !obs.xml.contains("systemui"));
        assert!(obs.xml.contains("permissioncontroller"));
        assert_eq!(obs.activity.as_deref(), Some(".ui.EditorActivity"));
        // Landscape dump: the size follows the rotation.
        assert_eq!(dev.screen_size(), (2400, 1080));
        // A restart that only brought the old task forward is done again, properly.
        dev.restart_app().unwrap();
        let target = Target {
            path: ControlPathId(1),
            class: "android.widget.EditText".into(),
            resource_id: String::new(),
            text: String::new(),
            content_desc: String::new(),
            bounds: Bounds::new(40, 230, 2360, 600),
        };
        dev.perform(&Action::TypeText {
            target,
            text: "héllo".into(),
        })
        .unwrap();
        let cmds = log.lock().unwrap().clone();
        let at = cmds
            .iter()
            .position(|c| c.starts_with("am start -S"))
            .unwrap();
        assert_eq!(
            &cmds[at..at + 3],
            [
                "am start -S -n com.example.notes/.ui.MainActivity",
                "am force-stop com.example.notes",
                "am start -n com.example.notes/.ui.MainActivity",
            ]
        );
        // Non-ASCII goes through the IME, focused by a tap in the same command line.
        assert_eq!(
            cmds.last().unwrap(),
            "input tap 1200 415; am broadcast -a ADB_INPUT_B64 --es msg 'aMOpbGxv'"
        );
        let notes = dev.take_notes().join("\n");
        assert!(notes.contains("after 1 retries"), "{notes}");
        assert!(notes.contains("brought the old task forward"), "{notes}");
    }

    #[test]
    fn an_unreachable_device_is_offline_other_failures_keep_their_kind() {
        let refused = |message: &str| AdbError::Refused {
            service: "host:transport:emulator-5554".into(),
            message: message.into(),
        };
        for message in [
            "device offline",
            "device 'emulator-5554' not found",
            "no devices/emulators found",
            "error: device not found",
        ] {
            let e = map_err(refused(message));
            assert!(
                matches!(&e, DeviceError::Offline(m) if m.contains(message)),
                "{message}: {e:?}"
            );
            assert!(e.is_transient() && e.is_offline());
        }
        // Still reachable, but not ready: worth retrying, and each attempt is a step.
        for message in ["device still connecting", "device still authorizing"] {
            let e = map_err(refused(message));
            assert!(matches!(e, DeviceError::Transient(_)), "{message}: {e:?}");
        }
        let io = AdbError::Io {
            service: "shell:uiautomator dump".into(),
            source: std::io::Error::new(std::io::ErrorKind::TimedOut, "timed out"),
        };
        assert!(matches!(map_err(io), DeviceError::Transient(_)));
        let e = map_err(refused("closed"));
        assert!(matches!(e, DeviceError::Fatal(_)), "{e:?}");
        let e = map_err(AdbError::Protocol {
            service: "host:version".into(),
            answer: "HTTP".into(),
        });
        assert!(matches!(e, DeviceError::Fatal(_)), "{e:?}");
    }

    #[test]
    fn rotation_is_read_from_the_root() {
        assert_eq!(
            rotation_of(r#"<?xml ?><hierarchy rotation="1"><node/></hierarchy>"#),
            1
        );
        assert_eq!(
            rotation_of("<hierarchy><node rotation=\"3\"/></hierarchy>"),
            0
        );
        assert_eq!(rotation_of("nothing"), 0);
    }
}
