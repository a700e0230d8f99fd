//! The leader steered from ROS 2: each setpoint and timed path that arrived, screened
//! (`screen.rs`, `path.rs`); the good ones go to the leader, a refused one is counted and
//! named on the log, and the leader keeps the last good reference.

use anyhow::Result;
use uam_msg::Role;

use crate::{path, screen, Args, Bridge};

impl Bridge {
    /// Screens each setpoint that arrived; the good ones go to the leader.
    pub(crate) fn take_setpoints(&mut self, a: &Args) -> Result<()> {
        while let Ok(Some((m, _))) = self.setpoints.take() {
            let leader = self.vehicles[Role::Leader.index()]
                .1
                .state()
                .map(|s| s.position);
            let Some(from) = self.target.map(|t| t.0).or(leader) else {
                // No state yet: nowhere to measure the jump from; nothing is flying.
                self.counts.count(screen::Refusal::Stale);
                continue;
            };
            match self.screen.check(&m, self.now(a) as i64, from) {
                Ok((position, yaw)) => {
                    self.setpoint_out.send(position, yaw)?;
                    self.target = Some((position, yaw));
                    self.counts.accepted += 1;
                }
                Err(why) => {
                    self.counts.count(why);
                    uam_node::errln!(
                        "{}: setpoint refused ({why}); the leader holds the last good one",
                        a.name
                    );
                }
            }
        }
        Ok(())
    }

    /// Screens each timed path that arrived; the good ones go to the leader.
    pub(crate) fn take_paths(&mut self, a: &Args) -> Result<()> {
        while let Ok(Some((m, _))) = self.paths.take() {
            let Some(anchor) = self.anchor() else {
                // No command yet: nowhere the reference is known to rest.
                self.path_counts.count(screen::Refusal::Stale);
                continue;
            };
            match path::check(&self.screen, &m, self.now(a) as i64, anchor, &self.limits) {
                Ok(ok) => {
                    self.path_out.send(ok.message)?;
                    self.target = Some(ok.end);
                    self.path_counts.accepted += 1;
                }
                Err((why, line)) => {
                    self.path_counts.count(why);
                    uam_node::errln!(
                        "{}: path refused ({line}); the leader holds the last good reference",
                        a.name
                    );
                }
            }
        }
        Ok(())
    }

    /// Where the leader's reference will rest: the last good target, else the reference of
    /// its newest command (it holds its start pose until given one).
    fn anchor(&self) -> Option<screen::Target> {
        let leader = &self.vehicles[Role::Leader.index()].1;
        self.target
            .or_else(|| leader.command().map(|c| (c.ref_position, c.ref_yaw)))
    }
}
