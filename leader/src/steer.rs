//! `--scenario setpoint`: the leader's law, its reference flown to the newest setpoint on
//! `uam/<instance>/leader/setpoint` (`uam-ros2` publishes it) along [`Glide`]'s smoothed path.
//! The service is polled once a step without waiting (latest value); a setpoint that fails
//! validation is refused and counted, and the last good one stays the target.

use anyhow::Result;
use nalgebra::Vector3;
use uam_control::setpoint::Glide;
use uam_control::waypoints::FlightLimits;
use uam_control::{Actuation, Controller, Leader, Measured};
use uam_model::params::Params;
use uam_msg::SetpointV1;
use uam_node::{Ipc, Rx};

/// The iceoryx2 service the setpoints arrive on.
pub fn service(instance: &str) -> String {
    format!("uam/{instance}/leader/setpoint")
}

pub struct Steered {
    inner: Leader,
    rx: Rx<SetpointV1>,
    glide: Glide,
    last_seq: Option<u64>,
    pub accepted: u64,
    pub refused: u64,
}

impl Steered {
    pub fn new(
        inner: Leader,
        node: &iceoryx2::node::Node<Ipc>,
        instance: &str,
        p: &Params,
    ) -> Result<Steered> {
        let start = inner.reference(0.0);
        Ok(Steered {
            rx: Rx::new(node, &service(instance), false)?,
            glide: Glide::new(FlightLimits::from_params(p), start.position, start.yaw),
            inner,
            last_seq: None,
            accepted: 0,
            refused: 0,
        })
    }

    fn poll(&mut self) {
        let Ok(Some(sp)) = self.rx.latest() else {
            return;
        };
        match sp.validate(self.last_seq) {
            Ok(()) => {
                self.last_seq = Some(sp.seq);
                self.accepted += 1;
                self.glide.set_target(Vector3::from(sp.position), sp.yaw);
            }
            Err(why) => {
                if self.refused == 0 {
                    uam_node::errln!(
                        "uam-leader: setpoint {} refused ({why}); holding the last good one",
                        sp.seq
                    );
                }
                self.refused += 1;
            }
        }
    }
}

impl Controller for Steered {
    fn step(&mut self, m: &Measured) -> Actuation {
        self.poll();
        let r = self.glide.reference(m.t);
        self.inner.steer(r);
        self.inner.step(m)
    }
}
