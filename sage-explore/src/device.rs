//! The `Device` seam: what exploration needs from a phone, an emulator or the simulator.

use sage_graph::Action;

/// One observation of the device: what `adb shell uiautomator dump`, `screencap` and
/// `dumpsys` give.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Observation {
    /// The uiautomator XML dump.
    pub xml: String,
    /// PNG bytes of the screenshot, when one could be taken. Callers write it to disk
    /// and drop it; nothing keeps screenshots in memory.
    pub screenshot: Option<Vec<u8>>,
    /// Foreground package, when known.
    pub package: Option<String>,
    /// Foreground activity (short or fully qualified), when known.
    pub activity: Option<String>,
    /// Whether the app under test has an activity in the foreground task (the task
    /// stack DroidBot reads from `dumpsys activity activities`: its activity depth is
    /// 0 or more); `None` when the device does not say.
    pub app_in_task: Option<bool>,
}

/// What went wrong talking to a device.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DeviceError {
    /// Worth retrying: a dump failed, a command timed out, the device is busy.
    #[error("transient device error: {0}")]
    Transient(String),
    /// The device is not reachable for now (adb: `device offline`, `device 'X' not
    /// found`): the request never reached it, so nothing was done on it. Worth waiting
    /// for and retrying; an action refused this way is not a device action.
    #[error("device unreachable: {0}")]
    Offline(String),
    /// Not worth retrying: the device is gone or the app cannot be started.
    #[error("fatal device error: {0}")]
    Fatal(String),
}

impl DeviceError {
    /// Whether a retry may help.
    pub fn is_transient(&self) -> bool {
        matches!(self, DeviceError::Transient(_) | DeviceError::Offline(_))
    }

    /// Whether the request never reached the device ([`DeviceError::Offline`]).
    pub fn is_offline(&self) -> bool {
        matches!(self, DeviceError::Offline(_))
    }
}

/// A device under exploration. Implemented by the simulator (`SimDevice`) here and by
/// the ADB device in the `sage` binary.
pub trait Device {
    /// The package of the app under test.
    fn app_package(&self) -> &str;
    /// Screen size in pixels `(width, height)` in the current orientation.
    fn screen_size(&self) -> (u32, u32);
    /// Observes the current screen.
    fn observe(&mut self) -> Result<Observation, DeviceError>;
    /// Performs an action (tap, long press, swipe, type, back, home, launch).
    fn perform(&mut self, action: &Action) -> Result<(), DeviceError>;
    /// Presses BACK.
    fn back(&mut self) -> Result<(), DeviceError> {
        self.perform(&Action::Back)
    }
    /// Presses HOME.
    fn home(&mut self) -> Result<(), DeviceError> {
        self.perform(&Action::Home)
    }
    /// Force-stops and starts the app under test from its launcher activity
    /// (`am force-stop` then `am start -S -n`).
    fn restart_app(&mut self) -> Result<(), DeviceError>;
    /// Force-stops the app under test (`am force-stop`), as DroidBot's stop intent
    /// does; the next start is a cold start. A device that cannot force-stop sends the
    /// app to the background with HOME (then the next start resumes it), which is
    /// what this default does: the simulator and the ADB device force-stop.
    fn stop_app(&mut self) -> Result<(), DeviceError> {
        self.home()
    }
}
