//! Android devices over adb: the [`AdbDevice`] (the `Device` seam for real phones and
//! emulators), a client of the adb server, the parsers for what devices print, shell
//! escaping, and a simulated device that speaks the ADB transport protocol
//! ([`adbd`]) so that all of it runs for real without a phone.

pub mod adbd;
mod device;
pub mod dump;
pub mod dumpsys;
pub mod protocol;
mod run;
pub mod serve;
pub mod server;
pub mod shell;
mod sim;

pub use device::{AdbDevice, AdbOptions};
pub use run::{AdbExtra, explore_cli, recorded_adb};
pub use server::AdbServer;
