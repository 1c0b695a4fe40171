//! The simulator behind the simulated adbd: [`ShellDevice`] for `SimDevice`.

use sage_explore::{Device, DeviceError, Observation, SimDevice};

use super::adbd::ShellDevice;

impl ShellDevice for SimDevice {
    fn package(&self) -> String {
        self.app().package.clone()
    }

    fn launcher_activity(&self) -> Option<String> {
        let app = self.app();
        app.screen(&app.launch)
            .map(|s| s.activity.clone())
            .filter(|a| !a.is_empty())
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
}
