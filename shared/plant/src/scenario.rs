//! The rig a scenario describes: its endoscope, its configuration schedule
//! and its ADS, in the plant's terms.

use crate::{AdsParams, ConfigChange, ConfigSchedule, Endoscope};
use setup::Scenario;

/// The plant's reading of a [`Scenario`].
pub trait RigScenario {
    /// The endoscope the scenario runs on.
    fn endoscope(&self) -> Endoscope;
    fn schedule(&self) -> ConfigSchedule;
    fn ads_params(&self) -> AdsParams;
}

impl RigScenario for Scenario {
    fn endoscope(&self) -> Endoscope {
        match self.batch_seed {
            Some(b) => Endoscope::from_batch(self.endoscope, self.tool, b),
            None => Endoscope::nominal(self.endoscope, self.tool),
        }
    }

    fn schedule(&self) -> ConfigSchedule {
        ConfigSchedule {
            initial_phi_l_deg: self.configuration.initial_phi_l_deg,
            changes: self
                .configuration
                .changes
                .iter()
                .map(|c| ConfigChange {
                    at_s: c.at_s,
                    to_phi_l_deg: c.to_phi_l_deg,
                })
                .collect(),
            transition_s: self.configuration.transition_s,
        }
    }

    fn ads_params(&self) -> AdsParams {
        AdsParams {
            rate_hz: self.ads.rate_hz,
            delay_s: self.ads.delay_s,
            theta_noise_rad: self.ads.theta_noise_deg.to_radians(),
            phi_l_noise_rad: self.ads.phi_l_noise_deg.to_radians(),
            ..AdsParams::default()
        }
    }
}
