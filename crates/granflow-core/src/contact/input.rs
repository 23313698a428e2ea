//! Turning user-facing law options (CLI flags, Python keywords, TOML keys)
//! into a validated [`Law`] and effective mass, with one set of names and one
//! set of error messages for every interface (DESIGN.md §2.1).
//!
//! | option | meaning |
//! |---|---|
//! | `law` | `linear`, `hertz` or `power` |
//! | `k` | stiffness K (N/m^alpha); for `hertz` it may come from `young`, `poisson`, `diameter` (Eq. 4) |
//! | `c` | damping C (N s/m^(1+beta)) |
//! | `a` | dissipative time A (s) of the beta = 1/2 law, `C = (3/2) A K` (Eq. 7) |
//! | `restitution` | target e: C is calibrated at impact velocity `v0` |
//! | `alpha`, `beta` | exponents (required for `power`; `beta` required for `hertz`) |
//! | `mass_eff` | effective mass (kg), or |
//! | `diameter`, `density` | two equal spheres: `m_eff = M/2` |

use super::{material, Law, NormalLaw, Tension};
use crate::calibrate::{calibrate, Calibration};
use crate::error::{positive, Error, Result};

/// Law options as the user gave them; `None` means "not given".
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LawInput {
    /// `linear`, `hertz` or `power`.
    pub law: Option<String>,
    /// Stiffness K.
    pub k: Option<f64>,
    /// Damping C.
    pub c: Option<f64>,
    /// Dissipative time A (s), beta = 1/2 only.
    pub a: Option<f64>,
    /// Target restitution (C is then calibrated).
    pub restitution: Option<f64>,
    /// Stiffness exponent.
    pub alpha: Option<f64>,
    /// Damping exponent.
    pub beta: Option<f64>,
    /// Young's modulus (Pa) for the Hertz stiffness.
    pub young: Option<f64>,
    /// Poisson ratio for the Hertz stiffness.
    pub poisson: Option<f64>,
    /// Effective mass (kg).
    pub mass_eff: Option<f64>,
    /// Diameter of the two equal spheres (m).
    pub diameter: Option<f64>,
    /// Density of the two equal spheres (kg/m^3).
    pub density: Option<f64>,
    /// Force reversal allowed (default) or clamped.
    pub tension: Tension,
}

/// A resolved two-body problem: the law, its effective mass, and the
/// calibration when the damping came from a target restitution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResolvedLaw {
    /// The law with its damping.
    pub law: Law,
    /// Effective mass (kg).
    pub m_eff: f64,
    /// Present when `restitution` was given.
    pub calibration: Option<Calibration<Law>>,
}

fn missing(name: &'static str, expected: &'static str) -> Error {
    Error::MissingParameter { name, expected }
}

impl LawInput {
    /// The law's name, `linear` when not given.
    pub fn law_name(&self) -> &str {
        self.law.as_deref().unwrap_or("linear")
    }

    /// Effective mass from `mass_eff`, or from `diameter` and `density` of two
    /// equal spheres (`m_eff = rho pi D^3 / 12`).
    pub fn mass_eff(&self) -> Result<f64> {
        match (self.mass_eff, self.diameter, self.density) {
            (Some(m), None, None) => positive("mass_eff", m),
            (Some(_), _, _) => Err(Error::ConflictingParameters {
                name: "mass_eff",
                allowed: "either mass_eff or diameter and density, not both",
            }),
            (None, Some(d), Some(rho)) => Ok(material::sphere_mass(
                positive("diameter", d)?,
                positive("density", rho)?,
            ) / 2.0),
            (None, Some(_), None) => {
                Err(missing("density", "a density (kg/m^3) > 0 with diameter"))
            }
            (None, None, Some(_)) => Err(missing("diameter", "a diameter (m) > 0 with density")),
            (None, None, None) => Err(missing(
                "mass_eff",
                "mass_eff (kg), or diameter (m) and density (kg/m^3)",
            )),
        }
    }

    /// Stiffness from `k`, or for `hertz` from `young`, `poisson` and
    /// `diameter` (paper Eq. 4).
    pub fn stiffness(&self) -> Result<f64> {
        match (self.k, self.young) {
            (Some(k), None) => positive("k", k),
            (Some(_), Some(_)) => Err(Error::ConflictingParameters {
                name: "k",
                allowed: "either k or young and poisson, not both",
            }),
            (None, Some(e)) => {
                if self.law_name() != "hertz" {
                    return Err(Error::InvalidParameter {
                        name: "young",
                        value: format!("{e}"),
                        allowed: "nothing unless law = hertz (Eq. 4 is the Hertz stiffness)",
                    });
                }
                let e = positive("young", e)?;
                let nu = self
                    .poisson
                    .ok_or(missing("poisson", "a Poisson ratio in [0, 0.5) with young"))?;
                if !(nu.is_finite() && (0.0..0.5).contains(&nu)) {
                    return Err(Error::invalid("poisson", nu, "a Poisson ratio in [0, 0.5)"));
                }
                let d = self
                    .diameter
                    .ok_or(missing("diameter", "a diameter (m) > 0 with young"))?;
                let r = positive("diameter", d)? / 2.0;
                Ok(material::hertz_stiffness(e, nu, r / 2.0))
            }
            (None, None) => Err(missing(
                "k",
                "a stiffness > 0 (or young, poisson, diameter for hertz)",
            )),
        }
    }

    /// Build the law with damping `c`.
    pub fn law_with_damping(&self, c: f64) -> Result<Law> {
        Law::from_parts(self.law_name(), self.stiffness()?, c, self.alpha, self.beta)
    }

    /// The law without any damping given (for calibration): C = 0.
    pub fn undamped_law(&self) -> Result<Law> {
        self.law_with_damping(0.0)
    }

    /// Resolve for a collision at impact velocity `v0` (m/s): exactly one of
    /// `c`, `a` or `restitution` gives the damping (none means C = 0).
    pub fn resolve(&self, v0: f64) -> Result<ResolvedLaw> {
        let m_eff = self.mass_eff()?;
        let given = [
            self.c.is_some(),
            self.a.is_some(),
            self.restitution.is_some(),
        ];
        if given.iter().filter(|g| **g).count() > 1 {
            return Err(Error::ConflictingParameters {
                name: "c",
                allowed: "at most one of c, a, restitution",
            });
        }
        if let Some(e) = self.restitution {
            let cal = calibrate(self.undamped_law()?, m_eff, v0, self.tension, e)?;
            return Ok(ResolvedLaw {
                law: cal.law,
                m_eff,
                calibration: Some(cal),
            });
        }
        let c = match self.a {
            Some(a) => {
                let law = self.undamped_law()?;
                if law.alpha() != 1.5 || law.beta() != 0.5 {
                    return Err(Error::InvalidParameter {
                        name: "a",
                        value: format!("{a}"),
                        allowed: "nothing unless the law is hertz with beta = 0.5 (Eq. 7)",
                    });
                }
                material::damping_from_a(positive("a", a)?, law.stiffness())
            }
            None => self.c.unwrap_or(0.0),
        };
        Ok(ResolvedLaw {
            law: self.law_with_damping(c)?,
            m_eff,
            calibration: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper(law: &str, k: f64, beta: Option<f64>) -> LawInput {
        LawInput {
            law: Some(law.into()),
            k: Some(k),
            beta,
            diameter: Some(0.01),
            density: Some(1000.0),
            ..Default::default()
        }
    }

    #[test]
    fn restitution_calibrates_and_c_is_taken_as_given() {
        let r = LawInput {
            restitution: Some(0.6),
            ..paper("linear", 1e4, None)
        }
        .resolve(0.6)
        .unwrap();
        assert!((r.law.damping() - 0.519_362).abs() < 1e-6);
        let r = LawInput {
            c: Some(75.26),
            ..paper("hertz", 1e6, Some(0.5))
        }
        .resolve(0.6)
        .unwrap();
        assert_eq!(r.law.damping(), 75.26);
        assert!(r.calibration.is_none());
    }

    #[test]
    fn ice_from_material_data_and_a() {
        let input = LawInput {
            law: Some("hertz".into()),
            beta: Some(0.5),
            young: Some(9.1e9),
            poisson: Some(0.28),
            diameter: Some(0.01),
            density: Some(920.0),
            a: Some(2.35e-5),
            ..Default::default()
        };
        let r = input.resolve(0.01).unwrap();
        let k = 2f64.sqrt() / 3.0 * 9.1e9 * 0.005f64.sqrt() / (1.0 - 0.28 * 0.28);
        assert!((r.law.stiffness() - k).abs() < 1e-9 * k);
        assert!((r.law.damping() - 1.5 * 2.35e-5 * k).abs() < 1e-9 * k);
    }

    #[test]
    fn conflicting_or_missing_options_name_the_option() {
        let e = LawInput {
            c: Some(1.0),
            restitution: Some(0.5),
            ..paper("linear", 1e4, None)
        }
        .resolve(0.6)
        .unwrap_err();
        assert!(
            e.to_string().contains("at most one of c, a, restitution"),
            "{e}"
        );
        let e = LawInput {
            density: None,
            ..paper("linear", 1e4, None)
        }
        .resolve(0.6)
        .unwrap_err();
        assert!(e.to_string().contains("`density`"), "{e}");
        let e = LawInput {
            a: Some(1e-5),
            ..paper("hertz", 1e6, Some(0.25))
        }
        .resolve(0.6)
        .unwrap_err();
        assert!(e.to_string().contains("`a`"), "{e}");
        let e = LawInput {
            restitution: Some(1.5),
            ..paper("hertz", 1e6, Some(0.25))
        }
        .resolve(0.6)
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid value 1.5 for `restitution`: expected a restitution in (0, 1]"
        );
    }
}
