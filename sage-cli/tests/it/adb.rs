//! End to end through Debian's real `adb`: the simulated device speaks the ADB transport
//! protocol (`sage sim serve-adb`), the adb server connects to it (`adb connect`), and
//! `sage explore --device adb:...` explores it through the server. The graph must be
//! byte-identical to exploring the simulator directly with the same seed.
//!
//! Skips with a notice when `adb` is not installed (`scripts/install-adb.sh`). Only
//! 127.0.0.1 is used; the adb server runs on a private port and is killed at the end.

use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::Path;
use std::process::{Child, Command, Stdio};

const SAGE: &str = env!("CARGO_BIN_EXE_sage");

fn have_adb() -> bool {
    let ok = Command::new("adb")
        .arg("version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        eprintln!("skipping: `adb` is not installed (bash scripts/install-adb.sh installs it)");
    }
    ok
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A private adb server, killed on drop.
struct Server(u16);

impl Server {
    fn start() -> Self {
        let port = free_port();
        let out = Command::new("adb")
            .args(["-P", &port.to_string(), "start-server"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "adb start-server: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        Server(port)
    }

    fn adb(&self, args: &[&str]) -> String {
        let out = Command::new("adb")
            .arg("-P")
            .arg(self.0.to_string())
            .args(args)
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr)
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = Command::new("adb")
            .args(["-P", &self.0.to_string(), "kill-server"])
            .output();
    }
}

/// A running `sage sim serve-adb`, killed on drop.
struct Served {
    child: Child,
    serial: String,
    package: String,
    /// The JSON line `sage sim serve-adb` printed on start.
    line: serde_json::Value,
}

impl Served {
    fn start(app: &str, seed: u64) -> Self {
        Self::start_on(app, seed, 0)
    }

    fn start_on(app: &str, seed: u64, port: u16) -> Self {
        Self::start_with(app, seed, port, &[])
    }

    fn start_with(app: &str, seed: u64, port: u16, extra: &[&std::ffi::OsStr]) -> Self {
        let mut child = Command::new(SAGE)
            .args([
                "sim",
                "serve-adb",
                "--app",
                app,
                "--port",
                &port.to_string(),
                "--seed",
                &seed.to_string(),
            ])
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let v: serde_json::Value =
            serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line:?}"));
        Served {
            child,
            serial: v["serial"].as_str().unwrap().to_string(),
            package: v["package"].as_str().unwrap().to_string(),
            line: v,
        }
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn sage(args: &[&str], adb_port: Option<u16>) -> String {
    let mut c = Command::new(SAGE);
    c.args(args);
    if let Some(p) = adb_port {
        c.env("ANDROID_ADB_SERVER_PORT", p.to_string())
            .env_remove("ADB_SERVER_SOCKET");
    }
    let out = c.output().unwrap();
    assert!(
        out.status.success(),
        "sage {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn graph(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("graph.json")).unwrap()
}

#[test]
fn explore_through_real_adb_gives_the_simulator_graph() {
    if !have_adb() {
        return;
    }
    let server = Server::start();
    let dev = Served::start("sim:gen:7", 3);
    let msg = server.adb(&["connect", &dev.serial]);
    assert!(msg.contains("connected to"), "adb connect: {msg}");
    let state = server.adb(&["-s", &dev.serial, "get-state"]);
    assert_eq!(state.trim(), "device");
    // The shell service, as `adb shell` uses it.
    let focus = server.adb(&["-s", &dev.serial, "shell", "dumpsys", "window"]);
    assert!(focus.contains("mCurrentFocus=Window{"), "{focus}");

    let tmp = tempfile::tempdir().unwrap();
    let (via_adb, direct) = (tmp.path().join("adb"), tmp.path().join("sim"));
    let device = format!("adb:{}", dev.serial);
    let out = sage(
        &[
            "explore",
            "--device",
            &device,
            "--app",
            &dev.package,
            "--steps",
            "200",
            "--seed",
            "3",
            "--json",
            "--out",
            via_adb.to_str().unwrap(),
        ],
        Some(server.0),
    );
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["steps"], 200, "{out}");
    assert!(v["unique_screens"].as_u64().unwrap() > 5, "{out}");
    sage(
        &[
            "explore",
            "--app",
            "sim:gen:7",
            "--steps",
            "200",
            "--seed",
            "3",
            "--out",
            direct.to_str().unwrap(),
        ],
        None,
    );
    assert!(
        graph(&via_adb) == graph(&direct),
        "the graph through adb differs from the direct one"
    );
}

#[test]
fn several_devices_explore_in_parallel_each_into_its_own_graph() {
    if !have_adb() {
        return;
    }
    let server = Server::start();
    // Two phones with the same app; the first is connected by hand, the second is
    // connected by `sage explore` itself.
    let (a, b) = (
        Served::start("sim:gen:11", 5),
        Served::start("sim:gen:11", 5),
    );
    assert!(server.adb(&["connect", &a.serial]).contains("connected to"));
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("fleet");
    let (da, db) = (format!("adb:{}", a.serial), format!("adb:{}", b.serial));
    let json = sage(
        &[
            "explore",
            "--device",
            &da,
            "--device",
            &db,
            "--app",
            &a.package,
            "--steps",
            "60",
            "--seed",
            "5",
            "--json",
            "--out",
            out.to_str().unwrap(),
        ],
        Some(server.0),
    );
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["devices"].as_array().map(Vec::len), Some(2), "{json}");
    let direct = tmp.path().join("direct");
    sage(
        &[
            "explore",
            "--app",
            "sim:gen:11",
            "--steps",
            "60",
            "--seed",
            "5",
            "--out",
            direct.to_str().unwrap(),
        ],
        None,
    );
    for d in [&a, &b] {
        let dir = out.join(d.serial.replace(':', "_"));
        assert!(
            graph(&dir) == graph(&direct),
            "{} differs from the direct run",
            dir.display()
        );
    }
}

#[test]
fn bad_device_usage_is_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let out = Command::new(SAGE)
        .args([
            "explore",
            "--device",
            "adb:127.0.0.1:9",
            "--app",
            "sim:gen:1",
            "--out",
        ])
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("installed package"));
}

// Issue 20: the device of an ADB run dies mid-run (the served simulator is killed): the
// run stops with a fatal error and a checkpoint, and once the device is back the run
// is resumed from it to its new total.
#[test]
fn a_run_whose_device_is_killed_stops_with_a_checkpoint_and_is_resumed() {
    if !have_adb() {
        return;
    }
    let server = Server::start();
    let dev = Served::start("sim:gen:7", 3);
    let port: u16 = dev.serial.rsplit(':').next().unwrap().parse().unwrap();
    let (serial, package) = (dev.serial.clone(), dev.package.clone());
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let device = format!("adb:{serial}");
    let child = Command::new(SAGE)
        .args([
            "explore",
            "--device",
            &device,
            "--app",
            &package,
            "--steps",
            "100000",
            "--seed",
            "3",
            "--checkpoint-every",
            "20",
            "--out",
            out.to_str().unwrap(),
        ])
        .env("ANDROID_ADB_SERVER_PORT", server.0.to_string())
        .env_remove("ADB_SERVER_SOCKET")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while !out.join("checkpoint.json").exists() {
        assert!(
            started.elapsed().as_secs() < 300,
            "no checkpoint after 300 s"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    drop(dev); // SIGKILL: the device is gone
    let killed = std::time::Instant::now();
    let done = child.wait_with_output().unwrap();
    let waited = killed.elapsed().as_secs_f64();
    let stderr = String::from_utf8_lossy(&done.stderr);
    assert!(
        !done.status.success(),
        "a run whose device died exited 0: {stderr}"
    );
    assert!(
        stderr.contains("is saved in") && stderr.contains("--resume"),
        "{stderr}"
    );
    assert!(waited < 120.0, "the run took {waited:.1} s to give up");
    let cp: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("checkpoint.json")).unwrap())
            .unwrap();
    let steps = cp["session"]["stats"]["steps"].as_u64().unwrap();
    let screens = cp["graph"]["screens"].as_array().unwrap().len();
    assert!((20..100_000).contains(&steps), "{steps} steps");
    assert_eq!(cp["extra"]["adb"]["serial"], serial.as_str());

    // The device comes back on the same port; the run goes on from its checkpoint.
    let back = Served::start_on("sim:gen:7", 3, port);
    let total = (steps + 60).to_string();
    let json = sage(
        &[
            "explore",
            "--resume",
            out.to_str().unwrap(),
            "--steps",
            &total,
            "--json",
        ],
        Some(server.0),
    );
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["steps"].as_u64(), Some(steps + 60), "{json}");
    assert!(
        v["unique_screens"].as_u64().unwrap() >= screens as u64,
        "{json}"
    );
    let g = sage_graph::UiGraph::load(&out.join("graph.json")).unwrap();
    assert!(g.screen_count() >= screens);
    drop(back);
}

/// `--truth-log` in a folder that does not exist is refused at start, naming the flag.
#[test]
fn serve_adb_refuses_a_truth_log_it_cannot_create() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("missing").join("truth.jsonl");
    let out = Command::new(SAGE)
        .args([
            "sim",
            "serve-adb",
            "--app",
            "sim:gen:1",
            "--port",
            "0",
            "--truth-log",
        ])
        .arg(&bad)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--truth-log") && err.contains("truth.jsonl"),
        "{err}"
    );
}

/// Runs `cmd` on a served device over the ADB transport protocol, as a host does.
fn transport_shell(sock: &mut std::net::TcpStream, local: u32, cmd: &str) -> String {
    use sage_cli::adb::protocol::{A_CLSE, A_OKAY, A_OPEN, A_WRTE, Message};
    Message::new(A_OPEN, local, 0, format!("shell:{cmd}\0").into_bytes())
        .write_to(sock)
        .unwrap();
    let mut out = Vec::new();
    loop {
        let m = Message::read_from(sock, false).unwrap();
        match m.command {
            A_WRTE => {
                out.extend_from_slice(&m.data);
                Message::new(A_OKAY, local, m.arg0, Vec::new())
                    .write_to(sock)
                    .unwrap();
            }
            A_CLSE => return String::from_utf8_lossy(&out).into_owned(),
            _ => {}
        }
    }
}

/// `sage sim serve-adb --truth-log`: DroidBot's commands (a touch as `input touchscreen
/// swipe`, the start intent without `-n`) drive the served app, and every dump writes
/// the simulator's truth, the commands that acted before it counted.
#[test]
fn serve_adb_writes_the_truth_of_every_dump_a_tool_takes() {
    use sage_cli::adb::protocol::{A_CNXN, A_VERSION, Message};
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("truth.jsonl");
    let served = Served::start_with(
        "sim:gen:2",
        1,
        0,
        &["--truth-log".as_ref(), log.as_os_str()],
    );
    let v = served.line.clone();
    let port = v["port"].as_u64().unwrap() as u16;
    let (pkg, act) = (
        v["package"].as_str().unwrap(),
        v["activity"].as_str().unwrap(),
    );
    let mut sock = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
    sock.set_read_timeout(Some(std::time::Duration::from_secs(10)))
        .unwrap();
    Message::new(A_CNXN, A_VERSION, 4096, b"host::\0".to_vec())
        .write_to(&mut sock)
        .unwrap();
    assert_eq!(
        Message::read_from(&mut sock, false).unwrap().command,
        A_CNXN
    );
    let mut local = 0;
    let mut sh = |cmd: &str| {
        local += 1;
        transport_shell(&mut sock, local, cmd)
    };
    sh("uiautomator dump /sdcard/window_dump.xml");
    let started = sh(&format!("am start {pkg}/{act}"));
    assert!(started.contains("Starting"), "{started}");
    let dump = sh("uiautomator dump /dev/tty");
    // Touch the first clickable view, as DroidBot does (a 200 ms press).
    let screen = sage_graph::Screen::parse(
        dump.split("UI hierchary dumped").next().unwrap(),
        "<served>",
    )
    .unwrap();
    let n = screen.nodes.iter().find(|n| n.flags.clickable).unwrap();
    let c = n.bounds.center();
    sh(&format!(
        "input touchscreen swipe {} {} {} {} 200",
        c.x, c.y, c.x, c.y
    ));
    sh("uiautomator dump /sdcard/window_dump.xml");
    drop(sock);
    drop(served);
    let rows: Vec<serde_json::Value> = std::fs::read_to_string(&log)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows.len(), 3, "{rows:?}");
    assert_eq!(rows[0]["screen"], "launcher");
    assert_eq!(rows[0]["actions"], 0);
    assert_eq!(rows[1]["actions"], 1);
    assert_eq!(rows[2]["actions"], 2);
    assert_ne!(
        rows[1]["screen"], "launcher",
        "the start intent started the app"
    );
    assert_ne!(
        rows[1]["screen"], rows[2]["screen"],
        "the touch went through: {rows:?}"
    );
}
