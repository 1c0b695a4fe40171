//! `sage sim serve-adb`: a simulated app served as an Android device over the ADB
//! transport protocol on a loopback port.

use std::net::TcpListener;
use std::path::Path;
use std::sync::Arc;

use anyhow::{Context as _, bail};
use sage_explore::{FaultConfig, SimApp, SimDevice};
use serde_json::json;

use std::io::Write as _;

use crate::util::Outcome;

const LONG_ABOUT: &str = "\
Serve a simulated app as an Android device that speaks the ADB transport protocol \
(the adbd side: CNXN/OPEN/OKAY/WRTE/CLSE) on 127.0.0.1:PORT, so that the real `adb` \
connects to it with `adb connect 127.0.0.1:PORT` and `sage explore --device \
adb:127.0.0.1:PORT --app PKG` explores it through the adb server, exactly as it would a \
phone. The `shell:` and `exec:` services answer `uiautomator dump`, `cat`, `rm`, \
`screencap -p`, `input tap/swipe/keyevent/text`, `am start [-S] -n`, `am force-stop`, \
`monkey -p`, `dumpsys activity activities`, `dumpsys window`, `wm size`, `ime list`, \
`settings get`, `cmd package resolve-activity`, and DroidBot's IME broadcast \
(`am broadcast -a DROIDBOT_INPUT_TEXT`). With --truth-log it writes the simulator's truth \
of every dump, so that a tool driving the device can be measured in truth screens.

On start it prints one JSON line on stdout: {\"serial\", \"port\", \"package\", \
\"activity\"}; then it serves until killed. With the same --seed (and --screenshots) as \
`sage explore --app sim:... --seed S`, exploring through adb gives the same graph as \
exploring the simulator directly.";

const EXAMPLES: &str = "\
Examples:
  sage sim serve-adb --app sim:gen:7 --port 5600 --seed 1 &
  adb connect 127.0.0.1:5600
  sage explore --device adb:127.0.0.1:5600 --app com.sage.gen7 --steps 200 --seed 1 --out runs/adb7";

/// Arguments of `sage sim serve-adb`.
#[derive(Debug, Clone, clap::Args)]
#[command(long_about = LONG_ABOUT, after_help = EXAMPLES)]
pub struct ServeAdbArgs {
    /// The simulated app: `sim:gen:SEED` or `sim:PATH` (an app.json).
    #[arg(long, value_name = "SPEC")]
    pub app: String,
    /// TCP port on 127.0.0.1 (0: any free port, printed on start).
    #[arg(long, value_name = "P")]
    pub port: u16,
    /// Seed of the simulated device (give the run seed of the exploration to compare).
    #[arg(long, default_value_t = 0, value_name = "S")]
    pub seed: u64,
    /// Faults the simulated device injects: `KIND=RATE[,KIND=RATE...]`.
    #[arg(long, value_name = "SPEC")]
    pub faults: Option<String>,
    /// Draw screenshots for `screencap -p` (otherwise it prints nothing).
    #[arg(long)]
    pub screenshots: bool,
    /// Write the simulator's truth of every `uiautomator dump` to FILE, one JSON line
    /// each: `{"actions": N, "screen": ID, "functional": BOOL}` (N: the commands that
    /// acted on the device before the dump). Measures any tool that drives the served
    /// app (e.g. DroidBot through `scripts/droidbot-on-sim.sh`) in truth screens.
    #[arg(long, value_name = "FILE")]
    pub truth_log: Option<std::path::PathBuf>,
}

/// Loads `sim:gen:SEED` or `sim:PATH`.
pub fn load_app(spec: &str) -> anyhow::Result<SimApp> {
    let Some(rest) = spec.strip_prefix("sim:") else {
        bail!("--app {spec:?}: expected sim:gen:SEED or sim:PATH");
    };
    if let Some(g) = rest.strip_prefix("gen:") {
        let (archetype, seed) =
            sage_explore::parse_gen_spec(g).with_context(|| format!("--app {spec:?}"))?;
        return sage_explore::generate_as(seed, sage_explore::DEFAULT_SCREENS, archetype)
            .with_context(|| format!("--app {spec:?}"));
    }
    SimApp::load(Path::new(rest)).with_context(|| format!("--app {spec:?}"))
}

/// The simulated device of these arguments.
pub fn device(args: &ServeAdbArgs) -> anyhow::Result<SimDevice> {
    let app = load_app(&args.app)?;
    let faults = match &args.faults {
        Some(f) => FaultConfig::parse(f).context("--faults")?,
        None => FaultConfig::none(),
    };
    Ok(SimDevice::shared(Arc::new(app), args.seed)
        .with_faults(faults)
        .with_screenshots(args.screenshots))
}

/// Runs `sage sim serve-adb` (until the process is killed).
pub fn run(args: &ServeAdbArgs) -> anyhow::Result<Outcome> {
    let dev = device(args)?;
    let package = dev.app().package.clone();
    let activity = super::adbd::ShellDevice::launcher_activity(&dev);
    let listener = TcpListener::bind(("127.0.0.1", args.port))
        .with_context(|| format!("binding 127.0.0.1:{}", args.port))?;
    let truth_log: Option<Box<dyn std::io::Write + Send>> = match &args.truth_log {
        Some(p) => Some(Box::new(std::io::BufWriter::new(
            std::fs::File::create(p)
                .with_context(|| format!("--truth-log {}: cannot create it", p.display()))?,
        ))),
        None => None,
    };
    let adbd = super::adbd::spawn_logging(listener, dev, truth_log)
        .context("starting the simulated adbd")?;
    let port = adbd.port();
    // One line, flushed: scripts and tests read it to learn the port.
    let line = json!({
        "serial": format!("127.0.0.1:{port}"),
        "port": port,
        "package": package,
        "activity": activity,
    });
    let mut out = std::io::stdout().lock();
    writeln!(out, "{line}")?;
    out.flush()?;
    drop(out);
    eprintln!(
        "serving {package} as an adb device on 127.0.0.1:{port}; connect with `adb connect 127.0.0.1:{port}`"
    );
    loop {
        std::thread::park();
    }
}
