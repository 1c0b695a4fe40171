//! The mixture weights w_0..w_5 of D_Pi.

use std::str::FromStr;

use crate::error::{PerturbError, Result};

/// Non-negative weights of the six operators, not all zero (they need not sum to 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Weights([f64; 6]);

impl Default for Weights {
    /// Equal weights.
    fn default() -> Self {
        Weights([1.0; 6])
    }
}

impl Weights {
    /// Checks and wraps six weights.
    pub fn new(w: [f64; 6]) -> Result<Self> {
        let given = w.iter().map(f64::to_string).collect::<Vec<_>>().join(",");
        if let Some((k, v)) = w
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite() || **v < 0.0)
        {
            return Err(PerturbError::Weights {
                given,
                message: format!("w{k} = {v} is not a finite non-negative number"),
            });
        }
        let sum = w.iter().sum::<f64>();
        if !sum.is_finite() {
            // 1e308 + 1e308 overflows: every draw would go to the last operator.
            return Err(PerturbError::Weights {
                given,
                message: format!(
                    "the weights sum to {sum} (overflow): give weights whose sum is a finite number"
                ),
            });
        }
        if sum <= 0.0 {
            return Err(PerturbError::Weights {
                given,
                message: "all weights are zero".into(),
            });
        }
        Ok(Weights(w))
    }

    /// The weights, by k.
    pub fn as_array(&self) -> &[f64; 6] {
        &self.0
    }

    /// The weights scaled to sum to 1.
    pub fn normalized(&self) -> [f64; 6] {
        let s: f64 = self.0.iter().sum();
        self.0.map(|w| w / s)
    }
}

impl FromStr for Weights {
    type Err = PerturbError;

    /// Parses `w0,w1,w2,w3,w4,w5`.
    fn from_str(s: &str) -> Result<Self> {
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        if parts.len() != 6 {
            return Err(PerturbError::Weights {
                given: s.to_string(),
                message: format!("expected 6 comma-separated numbers, found {}", parts.len()),
            });
        }
        let mut w = [0.0; 6];
        for (k, p) in parts.iter().enumerate() {
            w[k] = p.parse().map_err(|_| PerturbError::Weights {
                given: s.to_string(),
                message: format!("w{k} = {p:?} is not a number"),
            })?;
        }
        // Named as given (`1e308`), not as the 309 digits `{}` prints for it.
        Weights::new(w).map_err(|e| match e {
            PerturbError::Weights { message, .. } => PerturbError::Weights {
                given: s.to_string(),
                message,
            },
            other => other,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_rejects_precisely() {
        let w: Weights = "1,1,2,0,0,0".parse().unwrap();
        assert_eq!(w.normalized()[2], 0.5);
        let e = "1,1".parse::<Weights>().unwrap_err().to_string();
        assert!(e.contains("found 2"), "{e}");
        let e = "1,1,x,1,1,1".parse::<Weights>().unwrap_err().to_string();
        assert!(e.contains("w2"), "{e}");
        assert!("0,0,0,0,0,0".parse::<Weights>().is_err());
        assert!("1,-1,0,0,0,0".parse::<Weights>().is_err());
    }

    // Issue 20, case 12: weights whose sum overflows are refused, not sent to T5.
    #[test]
    fn weights_whose_sum_overflows_are_refused() {
        let e = "1e308,1e308,1,1,1,1"
            .parse::<Weights>()
            .unwrap_err()
            .to_string();
        assert!(e.contains("overflow") && e.contains("inf"), "{e}");
        assert!("1e308,1,1,1,1,1".parse::<Weights>().is_ok());
        assert!("NaN,1,1,1,1,1".parse::<Weights>().is_err());
        assert!("inf,1,1,1,1,1".parse::<Weights>().is_err());
    }
}
