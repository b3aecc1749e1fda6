//! The thin-shell pair potential of physics §1 and parameter validation.

use thiserror::Error;

/// A parameter that cannot be used, with the field it belongs to.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("parameter `{field}`: {problem}")]
pub struct ParamError {
    pub field: String,
    pub problem: String,
}

impl ParamError {
    pub fn new(field: impl Into<String>, problem: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            problem: problem.into(),
        }
    }
}

/// Checks that `value` is finite and strictly positive.
pub fn validate_positive(field: &str, value: f64) -> Result<(), ParamError> {
    if !value.is_finite() {
        return Err(ParamError::new(
            field,
            format!("must be finite, got {value}"),
        ));
    }
    if value <= 0.0 {
        return Err(ParamError::new(field, format!("must be > 0, got {value}")));
    }
    Ok(())
}

/// The largest R2 / R1.
pub(crate) const MAX_SHELL: f64 = 10.0;

/// The range of the model's parameters, in its own units.
pub(crate) const MODEL_MIN: f64 = 1e-6;
pub(crate) const MODEL_MAX: f64 = 1e6;

/// The frictional soft-shell sphere model.
///
/// V(r) = ∞ for r < r1; `v0_shell` (r − r2)² / (r − r1)² for r1 ≤ r < r2;
/// 0 beyond. Friction (coefficient `mu`) acts only inside the shell.
///
/// The one definition of the model's parameters: the pipeline file's
/// `model` section (serde, defaults from [`Default`]), the `grancool init`
/// flags (clap) and the cache key (its serialised fields) all come from it.
/// μ is not among them: it is the ensemble's axis (`ensemble.mu`, `--mu`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, clap::Args)]
#[serde(deny_unknown_fields, default)]
pub struct Model {
    /// Hard-core diameter R1 (the length unit).
    #[arg(long, default_value_t = Model::default().r1)]
    pub r1: f64,
    /// Pair distance R2 where the repulsive shell ends (> r1): centres
    /// closer than R2 interact. Also the smallest start distance.
    #[arg(long, default_value_t = Model::default().r2)]
    pub r2: f64,
    /// Shell amplitude V0 (the paper's 10).
    #[arg(long, default_value_t = Model::default().v0_shell)]
    pub v0_shell: f64,
    /// Particle mass m.
    #[arg(long, default_value_t = Model::default().mass)]
    pub mass: f64,
    /// Coefficient of solid friction μ (0 = elastic).
    #[serde(skip)]
    #[arg(skip)]
    pub mu: f64,
}

impl Default for Model {
    fn default() -> Self {
        Self {
            r1: 1.0,
            r2: 1.1,
            v0_shell: 10.0,
            mass: 1.0,
            mu: 0.0,
        }
    }
}

impl Model {
    pub fn validate(&self) -> Result<(), ParamError> {
        validate_positive("r1", self.r1)?;
        validate_positive("r2", self.r2)?;
        if self.r2 <= self.r1 {
            return Err(ParamError::new(
                "r2",
                format!("must be larger than r1 = {}, got {}", self.r1, self.r2),
            ));
        }
        // A thin shell about a hard core (the paper's R2 = 1.1 R1); one ten
        // times the core is another model, and would be blamed on the
        // density as soon as the particles are placed.
        if self.r2 > MAX_SHELL * self.r1 {
            return Err(ParamError::new(
                "r2",
                format!(
                    "{} is more than {MAX_SHELL} times r1 = {} (the shell is thin: the paper's \
                     R2 = 1.1 R1)",
                    self.r2, self.r1
                ),
            ));
        }
        validate_positive("v0_shell", self.v0_shell)?;
        validate_positive("mass", self.mass)?;
        // The model's own units are R1 = 1, V0 = 10, m = 1: a value twelve
        // orders away is a slip, and its energies and steps overflow later.
        for (field, v) in [
            ("r1", self.r1),
            ("r2", self.r2),
            ("v0_shell", self.v0_shell),
            ("mass", self.mass),
        ] {
            if !(MODEL_MIN..=MODEL_MAX).contains(&v) {
                return Err(ParamError::new(
                    field,
                    format!(
                        "{v} is outside {MODEL_MIN:e} to {MODEL_MAX:e} (the model's units: R1 = 1, \
                         V0 = 10, m = 1)"
                    ),
                ));
            }
        }
        if !self.mu.is_finite() || self.mu < 0.0 {
            return Err(ParamError::new(
                "mu",
                format!("must be finite and >= 0, got {}", self.mu),
            ));
        }
        Ok(())
    }

    /// Pair energy V(r); infinite inside the hard core.
    #[inline]
    pub fn energy(&self, r: f64) -> f64 {
        if r >= self.r2 {
            0.0
        } else if r < self.r1 {
            f64::INFINITY
        } else {
            let a = r - self.r2;
            let b = r - self.r1;
            self.v0_shell * a * a / (b * b)
        }
    }

    /// −dV/dr = 2 V0 (r2 − r)(r2 − r1) / (r − r1)³ inside the shell (> 0,
    /// repulsive), 0 outside. Meaningless for r < r1.
    #[inline]
    pub fn force(&self, r: f64) -> f64 {
        if r >= self.r2 {
            0.0
        } else {
            let b = r - self.r1;
            2.0 * self.v0_shell * (self.r2 - r) * (self.r2 - self.r1) / (b * b * b)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn force_is_minus_derivative_of_energy() {
        let m = Model::default();
        for i in 1..100 {
            let r = m.r1 + (m.r2 - m.r1) * i as f64 / 100.0;
            let h = 1e-7;
            let numeric = -(m.energy(r + h) - m.energy(r - h)) / (2.0 * h);
            let exact = m.force(r);
            assert!(
                (numeric - exact).abs() <= 1e-5 * exact.abs().max(1.0),
                "r = {r}: numeric {numeric}, exact {exact}"
            );
        }
    }

    #[test]
    fn energy_vanishes_at_and_beyond_r2_and_is_positive_inside() {
        let m = Model::default();
        assert_eq!(m.energy(m.r2), 0.0);
        assert_eq!(m.force(m.r2), 0.0);
        assert_eq!(m.energy(5.0), 0.0);
        assert!(m.energy(1.05) > 0.0 && m.force(1.05) > 0.0);
        assert!(m.energy(0.99).is_infinite());
    }

    #[test]
    fn validation_names_the_field() {
        let bad = Model {
            r2: 0.9,
            ..Model::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "r2");
        let bad = Model {
            mu: -0.1,
            ..Model::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "mu");
        let bad = Model {
            mass: f64::NAN,
            ..Model::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "mass");
        assert!(Model::default().validate().is_ok());
    }
}
