//! The change detector's ports: `ads/shape` in; `config/state` and the
//! `config/change` event out.

use crate::detection::{Detection, Inputs, Outputs};
use detect::Event;
use iceoryx2::port::{notifier::Notifier, publisher::Publisher, subscriber::Subscriber};
use iceoryx2::prelude::*;
use msgs::service;

type Ipc = ipc::Service;

pub struct Ports {
    shapes: Subscriber<Ipc, msgs::AdsShape, ()>,
    states: Publisher<Ipc, msgs::ConfigState, ()>,
    changes: Notifier<Ipc>,
}

impl Ports {
    pub fn open(node: &Node<Ipc>) -> Result<Self, msgs::PortError> {
        Ok(Self {
            shapes: msgs::subscriber(node, service::ADS_SHAPE)?,
            states: msgs::publisher(node, service::CONFIG_STATE)?,
            changes: msgs::notifier(node, service::CONFIG_CHANGE)?,
        })
    }
}

impl node::Ports<Detection> for Ports {
    fn read(&mut self, shapes: &mut Inputs) {
        shapes.clear();
        while let Ok(Some(shape)) = self.shapes.receive() {
            shapes.push(*shape);
        }
    }

    fn write(&mut self, out: &Outputs) {
        for (state, event) in out {
            let _ = self.states.send_copy(*state);
            if let Some(e) = event {
                log(e);
                let id = match e {
                    Event::Onset { .. } => msgs::config_change::ONSET,
                    Event::Settled { .. } => msgs::config_change::SETTLED,
                };
                let _ = self.changes.notify_with_custom_event_id(EventId::new(id));
            }
        }
    }
}

fn log(e: &Event) {
    match *e {
        Event::Onset { onset_s, from_rad } => tracing::info!(
            onset_s,
            from_deg = from_rad.to_degrees(),
            "configuration change began"
        ),
        Event::Settled {
            phi_l_rad,
            magnitude_rad,
            ..
        } => tracing::info!(
            phi_l_deg = phi_l_rad.to_degrees(),
            magnitude_deg = magnitude_rad.to_degrees(),
            "configuration settled"
        ),
    }
}
