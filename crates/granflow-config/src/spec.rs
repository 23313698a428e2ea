//! Turning a validated [`Case`] into the engine's [`SimulationSpec`].

use crate::schema::{Diameter, Dt};
use crate::{core_invalid, key_position, law_input, Case, CaseError};
use granflow_core::engine::{RunParameters, SimulationSpec, TimeStep, REFERENCE_IMPACT_VELOCITY};
use granflow_core::scene::SizeDistribution;

/// Default strain between samples of the time series.
pub const DEFAULT_SAMPLE_STRAIN: f64 = 0.01;
/// Default reference stiffness K_ref of the dimensionless shear rate (N/m).
pub const DEFAULT_REFERENCE_STIFFNESS: f64 = 1.0e4;

impl Case {
    fn error(&self, (key, message): (String, String)) -> CaseError {
        CaseError {
            source: self.source.clone(),
            position: key_position(&self.text, &key),
            key: Some(key),
            message,
        }
    }

    /// The engine spec of this case and its derived run parameters. The
    /// damping comes from `contact.c`, `contact.a` (Eq. 7) or
    /// `contact.restitution` (calibrated for the mean pair at
    /// `contact.calibration_velocity`, default 0.6 m/s as in the paper's
    /// Table 1); the sampling interval from `run.sample_strain`.
    pub fn to_spec(&self) -> Result<(SimulationSpec, RunParameters), CaseError> {
        let f = &self.file;
        let input = law_input(f).map_err(|e| self.error(e))?;
        let v0 = f
            .contact
            .calibration_velocity
            .unwrap_or(REFERENCE_IMPACT_VELOCITY);
        let resolved = input.resolve(v0).map_err(|e| self.error(core_invalid(e)))?;
        let diameter = match &f.particles.diameter {
            Diameter::Fixed(d) => SizeDistribution::Monodisperse { diameter: *d },
            Diameter::Distribution(u) => SizeDistribution::Uniform {
                min: u.min,
                max: u.max,
            },
        };
        let dt = match &f.run.dt {
            Dt::Seconds(s) => TimeStep::Seconds(*s),
            Dt::Fraction(fr) => match fr.of.as_deref().unwrap_or("linear_equivalent") {
                "law" => TimeStep::LawContactFraction {
                    fraction: fr.contact_time_fraction,
                    impact_velocity: None,
                },
                _ => TimeStep::LinearContactFraction {
                    fraction: fr.contact_time_fraction,
                    restitution: None,
                },
            },
        };
        let mut spec = SimulationSpec {
            diameter,
            density: f.particles.density,
            law: resolved.law,
            tension: input.tension,
            box_size: f.box_.size_in_diameters,
            solid_fraction: f.flow.solid_fraction,
            shear_rate: f.flow.shear_rate,
            reference_stiffness: f
                .flow
                .reference_stiffness
                .unwrap_or(DEFAULT_REFERENCE_STIFFNESS),
            dt,
            strain: f.run.strain,
            seed: f.run.seed,
            sample_interval: 1,
            track_contact_durations: f.output.contact_durations.unwrap_or(true),
            max_overlap_over_radius: f
                .run
                .max_overlap_over_radius
                .unwrap_or(granflow_core::engine::MAX_OVERLAP_OVER_RADIUS),
            ..SimulationSpec::paper(resolved.law)
        };
        if let Some(crate::schema::Skin::Fixed(x)) = f.run.skin {
            spec.skin = x;
            spec.adaptive_skin = false;
        }
        match f.run.inner_skin {
            Some(crate::schema::Skin::Fixed(x)) => spec.inner_skin = Some(x),
            Some(crate::schema::Skin::Named(_)) => spec.inner_skin = None, // "off" (validated)
            None => {}
        }
        let run = spec.validate().map_err(|e| {
            let (key, message) = core_invalid(e);
            // The engine names the box and the time step by its own field names.
            let key = match key.as_str() {
                "box_size" => "box.size_in_diameters".to_string(),
                "contact.restitution" | "c" => "contact".to_string(),
                _ => key,
            };
            self.error((key, message))
        })?;
        let sample_strain = f.run.sample_strain.unwrap_or(DEFAULT_SAMPLE_STRAIN);
        let strain_per_step = run.shear_rate_per_s * run.dt;
        spec.sample_interval = if strain_per_step > 0.0 {
            ((sample_strain / strain_per_step).round() as u64).max(1)
        } else {
            100
        };
        Ok((spec, run))
    }
}

#[cfg(test)]
mod tests {
    use crate::load_case;

    const CASE: &str = r#"name = "t"
[particles]
diameter = { distribution = "uniform", min = 0.009, max = 0.011 }
density = 1000.0
[contact]
law = "hertz"
k = 1.0e6
beta = 0.25
restitution = 0.6
[box]
size_in_diameters = [6, 6, 6]
[flow]
kind = "simple_shear"
solid_fraction = 0.5
shear_rate = 0.1
[run]
strain = 1.0
dt = { contact_time_fraction = 50 }
seed = 7
"#;

    #[test]
    fn restitution_is_calibrated_for_the_mean_pair() {
        let case = load_case(CASE, "c.toml", &[]).unwrap();
        let (spec, run) = case.to_spec().unwrap();
        use granflow_core::contact::NormalLaw;
        assert!(
            (spec.law.damping() - 5.8066).abs() < 1e-3,
            "{}",
            spec.law.damping()
        );
        // S = 0.1 -> gdot = 0.1 sqrt(1e4 / (1000 * 1e-6)) = 316.2 /s.
        assert!((run.shear_rate_per_s - 316.227_766).abs() < 1e-3);
        // One sample per 0.01 strain.
        let per_sample = spec.sample_interval as f64 * run.dt * run.shear_rate_per_s;
        assert!((per_sample - 0.01).abs() < 0.001, "{per_sample}");
    }

    #[test]
    fn too_large_dt_names_run_dt() {
        let case = load_case(CASE, "c.toml", &["run.dt=1e-3".into()]).unwrap();
        let e = case.to_spec().unwrap_err();
        assert!(
            e.to_string()
                .starts_with("c.toml:18:1: `run.dt`: invalid value 1e-3 s"),
            "{e}"
        );
    }
}
