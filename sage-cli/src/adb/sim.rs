//! The simulator behind the simulated adbd: [`ShellDevice`] for `SimDevice`.

use sage_explore::{Device, DeviceError, Observation, SimDevice, SimTruth as _};

use super::adbd::ShellDevice;

impl ShellDevice for SimDevice {
    fn package(&self) -> String {
        self.app().package.clone()
    }

    fn launcher_activity(&self) -> Option<String> {
        Some(SimDevice::launcher_activity(self)).filter(|a| !a.is_empty())
    }

    fn screen_size(&self) -> (u32, u32) {
        Device::screen_size(self)
    }

    fn observe(&mut self) -> Result<Observation, DeviceError> {
        Device::observe(self)
    }

    fn focus(&self) -> (String, String) {
        self.current_focus()
    }

    fn screenshot(&mut self) -> Option<Vec<u8>> {
        SimDevice::screenshot(self)
    }

    fn tap(&mut self, x: i32, y: i32) -> Result<(), DeviceError> {
        self.tap_at(x, y)
    }

    fn long_press(&mut self, x: i32, y: i32) -> Result<(), DeviceError> {
        self.long_press_at(x, y)
    }

    fn swipe(&mut self, x1: i32, y1: i32, x2: i32, y2: i32) -> Result<(), DeviceError> {
        SimDevice::swipe(self, x1, y1, x2, y2)
    }

    fn key(&mut self, code: u32) -> Result<(), DeviceError> {
        self.key_event(code)
    }

    fn type_at(&mut self, x: i32, y: i32, text: &str) -> Result<(), DeviceError> {
        // `input text` appends to the field, as on a phone.
        self.type_at_appending(x, y, text)
    }

    fn input_text(&mut self, text: &str) -> Result<(), DeviceError> {
        SimDevice::input_text(self, text)
    }

    fn am_start(
        &mut self,
        package: &str,
        activity: Option<&str>,
        stop: bool,
    ) -> Result<(), DeviceError> {
        SimDevice::am_start(self, package, activity, stop)
    }

    fn force_stop(&mut self, package: &str) -> Result<(), DeviceError> {
        SimDevice::force_stop(self, package)
    }

    fn set_text(&mut self, text: &str) -> Result<(), DeviceError> {
        self.set_focused_text(text)
    }

    fn tasks(&self) -> Vec<Vec<(String, String)>> {
        self.task_stack()
    }

    fn truth(&self) -> Option<(String, bool)> {
        self.observed_truth().map(|t| (t.id.clone(), t.functional))
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use sage_explore::{Archetype, SimDevice, generate_as};

    use super::ShellDevice;

    /// The activity the served device names (its JSON line, `cmd package
    /// resolve-activity`) is the one `am start` accepts, also for apps whose first
    /// screen comes before home (a welcome or onboarding screen).
    #[test]
    fn the_named_launcher_activity_is_the_one_that_starts() {
        for archetype in [
            Archetype::Tabs,
            Archetype::LoginFirst,
            Archetype::Onboarding,
        ] {
            let app = generate_as(4, 120, archetype).unwrap();
            let mut dev = SimDevice::shared(Arc::new(app), 1);
            let act = ShellDevice::launcher_activity(&dev).unwrap();
            let pkg = ShellDevice::package(&dev);
            assert!(
                ShellDevice::am_start(&mut dev, &pkg, Some(&act), false).is_ok(),
                "{archetype:?}: {act}"
            );
            // The app's task holds it (a permission prompt may be shown above it).
            let tasks = dev.task_stack();
            assert!(
                tasks
                    .iter()
                    .flatten()
                    .any(|t| *t == (pkg.clone(), act.clone())),
                "{archetype:?}: {tasks:?}"
            );
        }
    }
}
