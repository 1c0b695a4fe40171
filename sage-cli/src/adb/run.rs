//! Exploring on ADB devices: `sage explore --device adb:SERIAL --app PKG[/ACTIVITY]`,
//! one thread per device, each writing its own graph.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context as _, bail};
use sage_explore::{
    Checkpoint, Device, Explorer, RunConfig, RunParts, SimRunSettings, files, save_run,
};
use sage_graph::ScreenDeduper;
use serde_json::{Value, json};

use super::{AdbDevice, AdbOptions, AdbServer};

/// What one device's run produced.
#[derive(Debug, Clone)]
pub struct DeviceRun {
    /// The device serial.
    pub serial: String,
    /// The app explored (`PKG` or `PKG/ACTIVITY`).
    pub app: String,
    /// Where its graph and logs are.
    pub out: PathBuf,
    /// Steps taken.
    pub steps: u64,
    /// Screens after dedup.
    pub unique_screens: u64,
    /// Transitions (every one executed).
    pub transitions: u64,
    /// Restarts of the app.
    pub restarts: u64,
    /// Every step by what it was for and what it gave.
    pub steps_by_purpose: sage_explore::StepsByPurpose,
    /// Wall time.
    pub seconds: f64,
    /// Device notes (dump retries, restarts that only brought the old task forward).
    pub notes: Vec<String>,
}

impl DeviceRun {
    /// The JSON summary of the run.
    pub fn to_json(&self) -> Value {
        json!({
            "device": format!("adb:{}", self.serial),
            "app": self.app,
            "out": self.out,
            "steps": self.steps,
            "unique_screens": self.unique_screens,
            "transitions": self.transitions,
            "restarts": self.restarts,
            "steps_by_purpose": self.steps_by_purpose,
            "seconds": (self.seconds * 1000.0).round() / 1000.0,
            "device_notes": self.notes.len(),
        })
    }
}

/// The folder of one device's run: `out` itself for a single device, else
/// `out/SERIAL` with the serial made a safe file name (`127.0.0.1:5555` ->
/// `127.0.0.1_5555`).
pub fn device_dir(out: &Path, serial: &str, several: bool) -> PathBuf {
    if !several {
        return out.to_path_buf();
    }
    let safe: String = serial
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    // Never `.` or `..`: the folder stays inside `out`.
    let safe = if safe.trim_matches('.').is_empty() {
        format!("_{safe}")
    } else {
        safe
    };
    out.join(safe)
}

/// Makes the parts of a run on the app of this package that the caller has of its own
/// (a model's judge and annotator); those left `None` are the ones the settings name.
pub type PartsFactory<'a> = dyn Fn(&str) -> anyhow::Result<RunParts> + Sync + 'a;

/// What a run reports to and asks of its caller.
pub struct RunHooks<'a> {
    /// Called with the serial and the steps done after every step.
    pub progress: &'a (dyn Fn(&str, u64) + Sync),
    /// The judge and annotator of each device's run.
    pub parts: &'a PartsFactory<'a>,
    /// The checkpoint to continue from (a run on one device only).
    pub resume: Option<&'a Checkpoint>,
}

/// What an ADB run keeps in `checkpoint.extra["adb"]`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct AdbExtra {
    /// The device serial.
    pub serial: String,
    /// The app explored (`PKG` or `PKG/ACTIVITY`).
    pub app: String,
    /// Device notes so far.
    #[serde(default)]
    pub notes: Vec<String>,
    /// The run's settings (for `--resume`; missing in checkpoints of older builds).
    #[serde(default)]
    pub settings: Option<SimRunSettings>,
}

/// The ADB record of a checkpoint: `None` for a simulated run's.
///
/// # Errors
/// When `extra.adb` is there but malformed or without settings.
pub fn recorded_adb(cp: &Checkpoint) -> anyhow::Result<Option<(AdbExtra, SimRunSettings)>> {
    let Some(v) = cp.extra.get("adb") else {
        return Ok(None);
    };
    let adb: AdbExtra = serde_json::from_value(v.clone()).context("checkpoint field extra.adb")?;
    let settings = adb.settings.clone().context(
        "checkpoint field extra.adb.settings: missing (written by an older build, which did not record its settings); start a new run",
    )?;
    Ok(Some((adb, settings)))
}

#[cfg(test)]
impl RunHooks<'_> {
    /// No progress, the judges the settings name.
    pub fn none() -> RunHooks<'static> {
        RunHooks {
            progress: &|_, _| {},
            parts: &|_| Ok(RunParts::default()),
            resume: None,
        }
    }
}

/// Explores `app` on one device until the budget is spent; writes `out`.
pub fn explore_one(
    server: &AdbServer,
    serial: &str,
    app: &str,
    settings: &SimRunSettings,
    out: &Path,
    cli: &Value,
    hooks: &RunHooks<'_>,
) -> anyhow::Result<DeviceRun> {
    let progress = hooks.progress;
    let started = Instant::now();
    let options = AdbOptions {
        screenshots: settings.screenshots,
        ..AdbOptions::default()
    };
    let mut dev = AdbDevice::open(server.clone(), serial, app, options)
        .with_context(|| format!("opening adb:{serial}"))?;
    let size = dev.screen_size();
    // The same dedup rule as a simulated run's, so that the two compare exactly.
    let parts = (hooks.parts)(dev.app_package())?;
    let (config, judge) = settings.dedup_with(parts.judge)?;
    let annotator = settings.annotator_with(parts.annotator)?;
    let shots = settings.screenshots.then(|| out.join(files::SCREENS));
    let mut notes: Vec<String> = Vec::new();
    let mut ex = if let Some(cp) = hooks.resume {
        // A resumed run goes on where the checkpoint left it; the explorer restarts
        // the app on the device (its position is unknown after the break).
        let mut cp = cp.clone();
        cp.session.config.screenshot_dir = shots;
        if let Some(adb) = cp.extra.get("adb") {
            if let Ok(before) = serde_json::from_value::<AdbExtra>(adb.clone()) {
                notes = before.notes;
            }
        }
        let graph = cp.graph.to_graph();
        let dedup = ScreenDeduper::from_graph(&graph, config, judge, Some(out));
        Explorer::resume(&cp, settings.steps, annotator, dedup, size)?
    } else {
        let mut rc = RunConfig::with_budget(settings.steps);
        rc.screenshot_dir = shots;
        Explorer::new(
            settings.policy,
            settings.seed,
            dev.app_package(),
            rc,
            settings.budgets,
            annotator,
            ScreenDeduper::new(config, judge),
            size,
        )?
    };
    let every = settings.checkpoint_every.filter(|n| *n > 0);
    let extra = |notes: &[String]| json!({ "cli": cli, "adb": { "serial": serial, "app": app, "notes": notes, "settings": settings } });
    loop {
        let more = match ex.step(&mut dev) {
            Ok(more) => more,
            Err(e) => {
                // A fatal device error (gone, never dumps): keep what the run found, with
                // a checkpoint to resume from, and fail (a non-zero exit), not a normal end.
                notes.extend(dev.take_notes());
                let e = sage_explore::stopped(out, &ex, extra(&notes), e);
                return Err(anyhow::Error::new(e).context(format!("exploring on adb:{serial}")));
            }
        };
        notes.extend(dev.take_notes());
        let steps = ex.session().steps();
        progress(serial, steps);
        if let Some(n) = every {
            if more && steps % n == 0 {
                save_run(out, &ex, extra(&notes))?;
            }
        }
        if !more {
            break;
        }
    }
    save_run(out, &ex, extra(&notes)).with_context(|| format!("writing {}", out.display()))?;
    let s = ex.session();
    Ok(DeviceRun {
        serial: serial.to_string(),
        app: app.to_string(),
        out: out.to_path_buf(),
        steps: s.state.stats.steps,
        unique_screens: s.graph.screen_count() as u64,
        transitions: s.graph.transition_count() as u64,
        restarts: s.state.stats.restarts,
        steps_by_purpose: s.state.stats.steps_by_purpose,
        seconds: started.elapsed().as_secs_f64(),
        notes,
    })
}

/// Explores on every `adb:SERIAL` of `devices` in parallel, one thread each. `apps`
/// holds one app for all devices or one per device, in order.
pub fn explore_adb(
    devices: &[String],
    apps: &[String],
    settings: &SimRunSettings,
    out: &Path,
    cli: &Value,
    hooks: &RunHooks<'_>,
) -> anyhow::Result<Vec<DeviceRun>> {
    let serials: Vec<&str> = devices
        .iter()
        .map(|d| {
            d.strip_prefix("adb:")
                .filter(|s| !s.is_empty())
                .with_context(|| format!("--device {d:?}: expected adb:SERIAL"))
        })
        .collect::<anyhow::Result<_>>()?;
    let apps: Vec<&str> = match apps {
        [one] => vec![one.as_str(); serials.len()],
        many if many.len() == serials.len() => many.iter().map(String::as_str).collect(),
        many => bail!(
            "--app given {} times for {} devices: give one app for all, or one per --device",
            many.len(),
            serials.len()
        ),
    };
    for (i, s) in serials.iter().enumerate() {
        if serials[..i].contains(s) {
            bail!("--device adb:{s} given twice");
        }
    }
    if hooks.resume.is_some() && serials.len() != 1 {
        bail!(
            "--resume continues the run of one device (each device of a run on several has its own folder, OUT/SERIAL, to resume); got {} devices",
            serials.len()
        );
    }
    let server = AdbServer::from_env();
    let several = serials.len() > 1;
    let results: Vec<anyhow::Result<DeviceRun>> = std::thread::scope(|scope| {
        let handles: Vec<_> = serials
            .iter()
            .zip(&apps)
            .map(|(serial, app)| {
                let dir = device_dir(out, serial, several);
                let server = &server;
                scope.spawn(move || explore_one(server, serial, app, settings, &dir, cli, hooks))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a device thread panicked")))
            })
            .collect()
    });
    let mut ok = Vec::new();
    let mut failed = Vec::new();
    for r in results {
        match r {
            Ok(run) => ok.push(run),
            Err(e) => failed.push(format!("{e:#}")),
        }
    }
    if !failed.is_empty() {
        bail!(
            "{} of {} devices failed ({} finished): {}",
            failed.len(),
            serials.len(),
            ok.len(),
            failed.join("; ")
        );
    }
    Ok(ok)
}

/// `sage explore --device adb:SERIAL...`: explores, then prints one summary (one
/// object per device with several, under `"devices"`).
pub fn explore_cli(
    devices: &[String],
    apps: &[String],
    settings: &SimRunSettings,
    out: &Path,
    json_out: bool,
    parts: &PartsFactory<'_>,
    resume: Option<&Checkpoint>,
) -> anyhow::Result<crate::util::Outcome> {
    if apps.is_empty() {
        bail!("--device adb:SERIAL needs --app PKG[/ACTIVITY]");
    }
    if let Some(bad) = apps.iter().find(|a| a.starts_with("sim:")) {
        bail!("--app {bad}: on an ADB device the app is an installed package, PKG or PKG/ACTIVITY");
    }
    if !settings.faults.is_none() {
        bail!(
            "--faults injects faults into the simulator; on an ADB device give them to `sage sim serve-adb`"
        );
    }
    let cli = json!({ "apps": apps, "devices": devices });
    let bar = crate::util::progress(
        settings.steps * devices.len() as u64,
        settings.policy.name(),
    );
    let done = std::sync::Mutex::new(std::collections::HashMap::<String, u64>::new());
    let tick = |serial: &str, steps: u64| {
        let mut d = done
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        d.insert(serial.to_string(), steps);
        bar.set_position(d.values().sum());
    };
    let hooks = RunHooks {
        progress: &tick,
        parts,
        resume,
    };
    let runs = explore_adb(devices, apps, settings, out, &cli, &hooks)?;
    bar.finish_and_clear();
    if json_out {
        let v = match runs.as_slice() {
            [one] => one.to_json(),
            many => json!({ "devices": many.iter().map(DeviceRun::to_json).collect::<Vec<_>>() }),
        };
        crate::util::print_json(&v)?;
    } else {
        for r in &runs {
            eprintln!(
                "adb:{}: {} steps, {} screens, {} transitions, {} restarts, {:.2}s -> {}",
                r.serial,
                r.steps,
                r.unique_screens,
                r.transitions,
                r.restarts,
                r.seconds,
                r.out.display()
            );
            for n in &r.notes {
                eprintln!("  note: {n}");
            }
        }
    }
    Ok(crate::util::Outcome::Ok)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::{SocketAddr, TcpListener};
    use std::process::Command;
    use std::sync::Arc;

    /// A private adb server on a free port, killed on drop.
    struct AdbServerProcess(u16);

    impl AdbServerProcess {
        fn start() -> Option<Self> {
            if Command::new("adb").arg("version").output().is_err() {
                eprintln!("skipping: no `adb` executable (scripts/install-adb.sh installs it)");
                return None;
            }
            let port = TcpListener::bind("127.0.0.1:0")
                .ok()?
                .local_addr()
                .ok()?
                .port();
            let ok = Command::new("adb")
                .args(["-P", &port.to_string(), "start-server"])
                .output()
                .is_ok_and(|o| o.status.success());
            assert!(ok, "adb start-server on port {port} failed");
            Some(AdbServerProcess(port))
        }
    }

    impl Drop for AdbServerProcess {
        fn drop(&mut self) {
            let _ = Command::new("adb")
                .args(["-P", &self.0.to_string(), "kill-server"])
                .output();
        }
    }

    #[test]
    fn exploring_through_real_adb_equals_exploring_the_simulator() {
        let Some(srv) = AdbServerProcess::start() else {
            return;
        };
        let app = Arc::new(sage_explore::generate(7, sage_explore::DEFAULT_SCREENS).unwrap());
        let settings = SimRunSettings::new(sage_explore::Policy::Sage, 3, 200);
        let dev = sage_explore::SimDevice::shared(Arc::clone(&app), settings.seed);
        let adbd =
            super::super::adbd::spawn(TcpListener::bind("127.0.0.1:0").unwrap(), dev).unwrap();
        let server = AdbServer::new(SocketAddr::from(([127, 0, 0, 1], srv.0)));
        let serial = format!("127.0.0.1:{}", adbd.port());
        server.connect_device(&serial).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let via_adb = dir.path().join("adb");
        let run = explore_one(
            &server,
            &serial,
            &app.package,
            &settings,
            &via_adb,
            &json!(null),
            &RunHooks::none(),
        )
        .unwrap();
        assert_eq!(run.steps, 200);
        let direct = dir.path().join("sim");
        sage_explore::explore_sim(
            Arc::clone(&app),
            &settings,
            Some(&direct),
            None,
            &json!(null),
            &mut |_| {},
        )
        .unwrap();
        let a = std::fs::read_to_string(via_adb.join(files::GRAPH)).unwrap();
        let b = std::fs::read_to_string(direct.join(files::GRAPH)).unwrap();
        assert!(run.unique_screens > 5, "{run:?}");
        assert!(a == b, "graphs differ: {} vs {} bytes", a.len(), b.len());
        drop(adbd);
    }

    #[test]
    fn device_dirs_are_safe_and_distinct() {
        let out = Path::new("runs");
        assert_eq!(device_dir(out, "127.0.0.1:5555", false), Path::new("runs"));
        assert_eq!(
            device_dir(out, "127.0.0.1:5555", true),
            Path::new("runs/127.0.0.1_5555")
        );
        assert_eq!(device_dir(out, "../x", true), Path::new("runs/.._x"));
        assert_eq!(device_dir(out, "..", true), Path::new("runs/_.."));
    }
}
