//! One trajectory row as numbers: the columns of `trajectory.csv` found by header name once
//! ([`RowLayout`]), then each row decoded into a [`Sample`] the messages are built from. The
//! MCAP writer (whole file) and the live view (the file's tail while the run goes) share it.

use anyhow::{anyhow, Result};
use std::collections::HashMap;

use uam_msg::MAX_JOINTS;
use uam_plant::trajectory::col;

/// Column indices of one UAM.
#[derive(Debug, Clone)]
struct SideCols {
    pos: [usize; 3],
    rpy: [usize; 3],
    vel: [usize; 3],
    omega: [usize; 3],
    q: Vec<usize>,
    qd: Vec<usize>,
    force: [usize; 3],
    torque: [usize; 3],
    failsafe: usize,
    pos_ref: [usize; 3],
    yaw_ref: usize,
    rotors: [usize; 4],
    /// The rotors' own speeds (`Pw1..Pw4`), or the command's when they are not states.
    spin: [usize; 4],
    sat: usize,
}

/// Where each quantity sits in a row.
#[derive(Debug, Clone)]
pub struct RowLayout {
    pub n_joints: usize,
    width: usize,
    t: usize,
    sides: [SideCols; 2],
    beam: [usize; 3],
    internal: usize,
    fsum: usize,
    fexp: usize,
}

/// One UAM in one row.
#[derive(Debug, Clone, Copy, Default)]
pub struct SideSample {
    pub position: [f64; 3],
    pub rpy: [f64; 3],
    pub velocity: [f64; 3],
    pub omega: [f64; 3],
    pub q: [f64; MAX_JOINTS],
    pub qd: [f64; MAX_JOINTS],
    pub force: [f64; 3],
    pub torque: [f64; 3],
    pub failsafe: bool,
    pub position_ref: [f64; 3],
    pub yaw_ref: f64,
    pub rotors: [f64; 4],
    /// Speeds the rotors turn at, rad/s: they lag `rotors` with `[actuators]`.
    pub spin: [f64; 4],
    pub saturated: bool,
}

/// One row, decoded.
#[derive(Debug, Clone, Copy, Default)]
pub struct Sample {
    pub t: f64,
    pub n_joints: usize,
    /// Leader, follower.
    pub sides: [SideSample; 2],
    pub beam_position: [f64; 3],
    pub internal_force: f64,
    pub force_sum_z: f64,
    pub force_sum_expected_z: f64,
}

impl RowLayout {
    /// The layout of a header; a missing column is a one-line error naming `origin`.
    pub fn new(names: &[String], origin: &str) -> Result<RowLayout> {
        let index: HashMap<&str, usize> = names
            .iter()
            .enumerate()
            .map(|(i, n)| (n.as_str(), i))
            .collect();
        let at = |n: &str| {
            index
                .get(n)
                .copied()
                .ok_or_else(|| anyhow!("{origin}: no column `{n}`"))
        };
        let a3 = |p: &str, ns: [&str; 3]| -> Result<[usize; 3]> {
            Ok([
                at(&col::side(p, ns[0]))?,
                at(&col::side(p, ns[1]))?,
                at(&col::side(p, ns[2]))?,
            ])
        };
        let a4 = |p: &str, ns: [&str; 4]| -> Result<[usize; 4]> {
            let [a, b, c, d] = ns.map(|n| at(&col::side(p, n)));
            Ok([a?, b?, c?, d?])
        };
        let n_joints = (1..)
            .take_while(|&k| index.contains_key(col::joint(col::SIDES[0], col::JOINT, k).as_str()))
            .count();
        if n_joints > MAX_JOINTS {
            return Err(anyhow!(
                "{origin}: {n_joints} joints, at most {MAX_JOINTS} are supported"
            ));
        }
        let side = |p: &str| -> Result<SideCols> {
            let joints = |group: &str| -> Result<Vec<usize>> {
                (1..=n_joints)
                    .map(|k| at(&col::joint(p, group, k)))
                    .collect()
            };
            let rotors = a4(p, col::ROTORS)?;
            let speeds = [1, 2, 3, 4].map(|k| col::rotor_speed(p, k));
            let spin = if index.contains_key(speeds[0].as_str()) {
                let [a, b, c, d] = speeds.map(|n| at(&n));
                [a?, b?, c?, d?]
            } else {
                rotors
            };
            Ok(SideCols {
                pos: a3(p, col::POSITION)?,
                rpy: a3(p, col::RPY)?,
                vel: a3(p, col::VELOCITY)?,
                omega: a3(p, col::OMEGA)?,
                q: joints(col::JOINT)?,
                qd: joints(col::JOINT_RATE)?,
                force: a3(p, col::FORCE)?,
                torque: a3(p, col::TORQUE)?,
                failsafe: at(&col::side(p, col::FAILSAFE))?,
                pos_ref: a3(p, col::POSITION_REF)?,
                yaw_ref: at(&col::side(p, col::YAW_REF))?,
                rotors,
                spin,
                sat: at(&col::side(p, col::SATURATED))?,
            })
        };
        let [l, f] = col::SIDES;
        Ok(RowLayout {
            n_joints,
            width: names.len(),
            t: at(col::T)?,
            sides: [side(l)?, side(f)?],
            beam: a3("", col::BEAM)?,
            internal: at(col::INTERNAL_FORCE)?,
            fsum: at(col::FORCE_SUM_Z)?,
            fexp: at(col::FORCE_SUM_EXPECTED_Z)?,
        })
    }

    /// Where the simulation time sits in a row.
    pub fn t_index(&self) -> usize {
        self.t
    }

    /// Values a row must have.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Decodes one row (`row.len() >= self.width()`).
    pub fn sample(&self, row: &[f64]) -> Sample {
        let g3 = |c: [usize; 3]| [row[c[0]], row[c[1]], row[c[2]]];
        let side = |s: &SideCols| {
            let mut o = SideSample {
                position: g3(s.pos),
                rpy: g3(s.rpy),
                velocity: g3(s.vel),
                omega: g3(s.omega),
                force: g3(s.force),
                torque: g3(s.torque),
                failsafe: row[s.failsafe] > 0.5,
                position_ref: g3(s.pos_ref),
                yaw_ref: row[s.yaw_ref],
                rotors: s.rotors.map(|c| row[c]),
                spin: s.spin.map(|c| row[c]),
                saturated: row[s.sat] > 0.5,
                ..SideSample::default()
            };
            for (k, (&a, &b)) in s.q.iter().zip(&s.qd).enumerate() {
                o.q[k] = row[a];
                o.qd[k] = row[b];
            }
            o
        };
        Sample {
            t: row[self.t],
            n_joints: self.n_joints,
            sides: [side(&self.sides[0]), side(&self.sides[1])],
            beam_position: g3(self.beam),
            internal_force: row[self.internal],
            force_sum_z: row[self.fsum],
            force_sum_expected_z: row[self.fexp],
        }
    }
}
