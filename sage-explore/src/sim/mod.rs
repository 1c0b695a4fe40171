//! The app simulator: apps as data ([`SimApp`], `app.json`), a simulated phone
//! ([`SimDevice`]) implementing [`crate::Device`], the truth for metrics
//! ([`SimTruth`]), a generator ([`generate`]), version drift ([`drift`]) and fault
//! injection ([`FaultConfig`]). See docs/simulator.md.

mod device;
mod drift;
mod faults;
mod generate;
mod model;
mod render;

pub use device::{
    KEYCODE_BACK, KEYCODE_DEL, KEYCODE_ENTER, KEYCODE_HOME, OracleDevice, OracleGraph,
    OracleTarget, OracleView, SimDevice, SimTruth, TruthScreen,
};
pub use drift::{DRIFT_LOG_FORMAT_VERSION, DriftChange, DriftLog, DriftSettings, drift};
pub use faults::{FaultConfig, FaultCounters, FaultKind};
pub use generate::{
    Archetype, ArchetypeChoice, DEFAULT_SCREENS, MAX_SCREENS, MIN_SCREENS, generate, generate_as,
    parse_gen_spec,
};
pub use model::{
    BackRule, Control, ControlClass, Effect, Field, Intro, ItemTemplate, Realism,
    SIM_FORMAT_VERSION, ScreenKind, ScreenRole, Section, SimApp, SimScreen, TextContent,
    obfuscated,
};

#[cfg(test)]
mod tests;
