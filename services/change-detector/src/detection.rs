//! The change detector's core: healthy `Phi_L` samples in, `config/state`
//! samples and change events out.

use detect::{ChangeDetector, Event, Phase};

/// Modules 2 and 3 measure `Phi_L`.
const PHI_L_MODULES: u8 = 0b110;

/// One cycle's `ads/shape` samples, oldest first.
pub type Inputs = Vec<msgs::AdsShape>;

/// One cycle's `config/state` samples, each with the event it raised.
pub type Outputs = Vec<(msgs::ConfigState, Option<Event>)>;

pub struct Detection {
    detector: ChangeDetector,
    state: Published,
}

impl Detection {
    pub fn new(detector: ChangeDetector) -> Self {
        Self {
            detector,
            state: Published::default(),
        }
    }

    /// Samples taken so far.
    pub fn samples(&self) -> u64 {
        self.state.seq
    }
}

impl node::Core for Detection {
    type Inputs = Inputs;
    type Outputs = Outputs;

    fn step(&mut self, _now_ns: u64, shapes: &Inputs, out: &mut Outputs) {
        out.clear();
        for shape in shapes {
            if shape.failed_modules & PHI_L_MODULES != 0 || !shape.phi_l_rad.is_finite() {
                continue;
            }
            let event = self.state.observe(&mut self.detector, shape);
            out.push((self.state.message(), event));
        }
    }
}

/// What `config/state` says, kept between samples.
#[derive(Default)]
struct Published {
    seq: u64,
    sample_time_ns: u64,
    phi_l_rad: f64,
    settled: bool,
    onset_time_ns: u64,
    from_rad: f64,
    magnitude_rad: f64,
}

impl Published {
    fn observe(&mut self, detector: &mut ChangeDetector, shape: &msgs::AdsShape) -> Option<Event> {
        let t_ns = shape.header.sample_time_ns;
        let event = detector.update(t_ns as f64 * 1e-9, shape.phi_l_rad);
        match event {
            Some(Event::Onset { onset_s, from_rad }) => {
                self.onset_time_ns = (onset_s.max(0.0) * 1e9) as u64;
                self.from_rad = from_rad;
            }
            Some(Event::Settled { magnitude_rad, .. }) => self.magnitude_rad = magnitude_rad,
            None => {}
        }
        self.settled = detector.phase() == Phase::Settled;
        self.phi_l_rad = detector.current_rad(shape.phi_l_rad);
        if !self.settled && self.onset_time_ns != 0 {
            self.magnitude_rad = self.phi_l_rad - self.from_rad;
        }
        self.seq += 1;
        self.sample_time_ns = t_ns;
        event
    }

    fn message(&self) -> msgs::ConfigState {
        msgs::ConfigState {
            header: msgs::Header {
                seq: self.seq,
                sample_time_ns: self.sample_time_ns,
            },
            phi_l_rad: self.phi_l_rad,
            settled: u8::from(self.settled),
            onset_time_ns: self.onset_time_ns,
            magnitude_rad: self.magnitude_rad,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use detect::DetectorParams;
    use node::Core;

    fn shape(t_s: f64, phi_l_deg: f64, failed_modules: u8) -> msgs::AdsShape {
        msgs::AdsShape {
            header: msgs::Header {
                seq: 0,
                sample_time_ns: (t_s * 1e9) as u64,
            },
            phi_l_rad: phi_l_deg.to_radians(),
            failed_modules,
            ..Default::default()
        }
    }

    #[test]
    fn a_step_of_phi_l_is_an_onset_then_a_settling_and_failed_samples_are_skipped() {
        let mut core = Detection::new(ChangeDetector::new(DetectorParams::for_fused_ads()));
        let mut out = vec![];
        let mut events = vec![];
        let mut states = 0;
        for k in 0..2000 {
            let t_s = f64::from(k) * 5e-3;
            let phi = if t_s < 3.0 { 160.0 } else { 90.0 };
            let inputs = vec![
                shape(t_s, phi, 0),
                shape(t_s, f64::NAN, 0),
                shape(t_s, 0.0, 0b100),
            ];
            core.step(0, &inputs, &mut out);
            states += out.len();
            events.extend(out.iter().filter_map(|(_, e)| *e));
        }
        assert_eq!(states, 2000, "one state per healthy sample");
        assert!(
            matches!(events.first(), Some(Event::Onset { .. })),
            "{events:?}"
        );
        assert!(
            matches!(events.last(), Some(Event::Settled { .. })),
            "{events:?}"
        );
        let last = out.last().unwrap().0;
        assert_eq!(last.settled, 1);
        assert!((last.phi_l_rad.to_degrees() - 90.0).abs() < 2.0, "{last:?}");
        assert!(
            (last.magnitude_rad.to_degrees() + 70.0).abs() < 5.0,
            "{last:?}"
        );
    }
}
