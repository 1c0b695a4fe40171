//! Fault injection: per-kind rates, their `KIND=RATE[,KIND=RATE...]` form, and counters.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::error::ExploreError;

/// A kind of device or app fault the simulator can inject.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// `observe` fails with a transient error (uiautomator could not get idle state).
    DumpFail,
    /// `observe` returns the previous dump instead of the current screen.
    StaleDump,
    /// A call times out (transient); for actions, whether it happened is unknown.
    Timeout,
    /// The device disappears for a few calls (transient errors), then comes back.
    Disconnect,
    /// An action crashes the app to the launcher.
    Crash,
    /// An action leaves an "isn't responding" dialog with Wait / Close app.
    Anr,
    /// BACK lands on another screen than the one below.
    BackElsewhere,
    /// A requested screenshot is missing from the observation.
    NoScreenshot,
}

impl FaultKind {
    /// Every kind, in a fixed order.
    pub const ALL: [FaultKind; 8] = [
        FaultKind::DumpFail,
        FaultKind::StaleDump,
        FaultKind::Timeout,
        FaultKind::Disconnect,
        FaultKind::Crash,
        FaultKind::Anr,
        FaultKind::BackElsewhere,
        FaultKind::NoScreenshot,
    ];

    /// The command-line name (`dump-fail`, ...).
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::DumpFail => "dump-fail",
            FaultKind::StaleDump => "stale-dump",
            FaultKind::Timeout => "timeout",
            FaultKind::Disconnect => "disconnect",
            FaultKind::Crash => "crash",
            FaultKind::Anr => "anr",
            FaultKind::BackElsewhere => "back-elsewhere",
            FaultKind::NoScreenshot => "no-screenshot",
        }
    }

    /// The kind named `name` (`None` for unknown names and for `all`).
    pub fn from_name(name: &str) -> Option<Self> {
        FaultKind::ALL.into_iter().find(|k| k.name() == name)
    }

    fn index(self) -> usize {
        self as usize
    }
}

impl fmt::Display for FaultKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Per-kind fault rates in `[0, 1]`: the probability that one eligible call (an
/// observe, an action, a BACK, a screenshot) suffers the fault. All zero by default.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FaultConfig {
    rates: [f64; 8],
}

impl FaultConfig {
    /// No faults.
    pub fn none() -> Self {
        FaultConfig::default()
    }

    /// Every kind at `rate` (clamped to `[0, 1]`).
    pub fn all(rate: f64) -> Self {
        FaultConfig {
            rates: [rate.clamp(0.0, 1.0); 8],
        }
    }

    /// The rate of one kind.
    pub fn rate(&self, kind: FaultKind) -> f64 {
        self.rates[kind.index()]
    }

    /// Sets the rate of one kind (clamped to `[0, 1]`).
    pub fn set(&mut self, kind: FaultKind, rate: f64) {
        self.rates[kind.index()] = rate.clamp(0.0, 1.0);
    }

    /// Builder form of [`FaultConfig::set`].
    pub fn with(mut self, kind: FaultKind, rate: f64) -> Self {
        self.set(kind, rate);
        self
    }

    /// Whether every rate is zero.
    pub fn is_none(&self) -> bool {
        self.rates.iter().all(|r| *r == 0.0)
    }

    /// Parses `KIND=RATE[,KIND=RATE...]`, KIND one of `dump-fail`, `stale-dump`,
    /// `timeout`, `disconnect`, `crash`, `anr`, `back-elsewhere`, `no-screenshot` or
    /// `all`, RATE a number in `[0, 1]`. Later items override earlier ones, so
    /// `all=0.05,crash=0` is every fault at 5% except crashes. An empty string is no
    /// faults.
    pub fn parse(spec: &str) -> Result<Self, ExploreError> {
        let mut cfg = FaultConfig::none();
        if spec.trim().is_empty() {
            return Ok(cfg);
        }
        let mut position = 1usize;
        for item in spec.split(',') {
            let err = |message: String| ExploreError::FaultSpec {
                spec: spec.to_string(),
                position,
                message,
            };
            let trimmed = item.trim();
            if trimmed.is_empty() {
                return Err(err("empty item: expected KIND=RATE".into()));
            }
            let Some((kind, rate)) = trimmed.split_once('=') else {
                return Err(err(format!(
                    "{trimmed:?} has no `=`: expected KIND=RATE, e.g. crash=0.1"
                )));
            };
            let kind = kind.trim();
            let rate_text = rate.trim();
            let rate: f64 = rate_text
                .parse()
                .map_err(|_| err(format!("rate {rate_text:?} of {kind:?} is not a number")))?;
            if !(0.0..=1.0).contains(&rate) {
                return Err(err(format!("rate {rate} of {kind:?} is not in [0, 1]")));
            }
            if kind == "all" {
                cfg = FaultConfig::all(rate);
            } else if let Some(k) = FaultKind::from_name(kind) {
                cfg.set(k, rate);
            } else {
                let names: Vec<&str> = FaultKind::ALL.iter().map(|k| k.name()).collect();
                return Err(err(format!(
                    "unknown fault kind {kind:?}: expected one of {}, all",
                    names.join(", ")
                )));
            }
            position += item.chars().count() + 1;
        }
        Ok(cfg)
    }
}

impl FromStr for FaultConfig {
    type Err = ExploreError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        FaultConfig::parse(s)
    }
}

impl fmt::Display for FaultConfig {
    /// The canonical `KIND=RATE,...` form (non-zero kinds only; empty for none).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut first = true;
        for k in FaultKind::ALL {
            let r = self.rate(k);
            if r > 0.0 {
                if !first {
                    f.write_str(",")?;
                }
                write!(f, "{}={r}", k.name())?;
                first = false;
            }
        }
        Ok(())
    }
}

/// How many faults of each kind were injected.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FaultCounters {
    counts: [u64; 8],
}

impl FaultCounters {
    /// Faults of one kind.
    pub fn get(&self, kind: FaultKind) -> u64 {
        self.counts[kind.index()]
    }

    /// Faults of every kind.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// `(kind, count)` for every kind, in [`FaultKind::ALL`] order.
    pub fn iter(&self) -> impl Iterator<Item = (FaultKind, u64)> + '_ {
        FaultKind::ALL.into_iter().map(|k| (k, self.get(k)))
    }

    pub(crate) fn bump(&mut self, kind: FaultKind) {
        self.counts[kind.index()] += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_kinds_and_all_with_overrides() {
        let c = FaultConfig::parse("all=0.1,crash=0").unwrap();
        assert_eq!(c.rate(FaultKind::DumpFail), 0.1);
        assert_eq!(c.rate(FaultKind::Crash), 0.0);
        let c: FaultConfig = "dump-fail=0.5, back-elsewhere=1".parse().unwrap();
        assert_eq!(c.rate(FaultKind::DumpFail), 0.5);
        assert_eq!(c.rate(FaultKind::BackElsewhere), 1.0);
        assert_eq!(c.rate(FaultKind::Anr), 0.0);
        assert_eq!(c.to_string(), "dump-fail=0.5,back-elsewhere=1");
        assert!(FaultConfig::parse("").unwrap().is_none());
    }

    #[test]
    fn round_trips_through_display() {
        for k in FaultKind::ALL {
            let c = FaultConfig::none().with(k, 0.25);
            assert_eq!(FaultConfig::parse(&c.to_string()).unwrap(), c);
            assert_eq!(FaultKind::from_name(k.name()), Some(k));
        }
    }

    #[test]
    fn rejections_name_the_position_and_the_problem() {
        let e = FaultConfig::parse("crash=0.1,bogus=0.2")
            .unwrap_err()
            .to_string();
        assert!(e.contains("at character 11"), "{e}");
        assert!(e.contains("unknown fault kind \"bogus\""), "{e}");
        let e = FaultConfig::parse("crash").unwrap_err().to_string();
        assert!(e.contains("no `=`"), "{e}");
        let e = FaultConfig::parse("anr=2").unwrap_err().to_string();
        assert!(e.contains("not in [0, 1]"), "{e}");
        let e = FaultConfig::parse("anr=x").unwrap_err().to_string();
        assert!(e.contains("not a number"), "{e}");
        let e = FaultConfig::parse("anr=0.1,,crash=1")
            .unwrap_err()
            .to_string();
        assert!(e.contains("empty item") && e.contains("character 9"), "{e}");
    }
}
