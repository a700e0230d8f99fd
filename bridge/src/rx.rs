//! The receive threads of one UAM: MAVLink messages from the autopilot (HEARTBEAT,
//! ATTITUDE_QUATERNION, LOCAL_POSITION_NED, COMMAND_ACK), joint state frames from the arm
//! adapter, wrench frames from the wrist sensor. Each screens what it receives (finite, sane
//! magnitudes, sequence numbers moving forward) and writes the newest value into its slot.

use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};

use mavlink::dialects::common::MavMessage;
use uam_rt::now_ns;

use crate::slots::{inc, lock, Ack, Shared};
use crate::wire::{self, JointFrame, WrenchFrame};

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// The mavlink-rx thread's handling of one message from the link.
pub(crate) fn handle_mavlink(sh: &Shared, ids: (u8, u8), h: mavlink::MavHeader, m: &MavMessage) {
    let c = &sh.counters;
    inc(&c.mavlink_rx);
    if h.system_id != ids.0 as u32 {
        inc(&c.mavlink_foreign);
        return;
    }
    let now = now_ns();
    match m {
        MavMessage::HEARTBEAT(d) => {
            if h.component_id != ids.1 {
                return;
            }
            inc(&c.heartbeats_rx);
            let mut t = lock(&sh.telem);
            t.hb_ns = now;
            t.custom_mode = d.custom_mode;
            t.base_mode = d.base_mode.bits();
            t.autopilot = d.autopilot as u8;
        }
        MavMessage::ATTITUDE_QUATERNION(d) => {
            let q = [d.q1 as f64, d.q2 as f64, d.q3 as f64, d.q4 as f64];
            let w = [d.rollspeed as f64, d.pitchspeed as f64, d.yawspeed as f64];
            let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
            if !finite(&q)
                || !finite(&w)
                || !(0.9..=1.1).contains(&n)
                || w.iter().any(|x| x.abs() > 1e3)
            {
                inc(&c.telemetry_rejected);
                return;
            }
            inc(&c.attitude_rx);
            let mut t = lock(&sh.telem);
            t.att_ns = now;
            t.q_ned_frd = [q[0] / n, q[1] / n, q[2] / n, q[3] / n];
            t.rates_frd = w;
        }
        MavMessage::LOCAL_POSITION_NED(d) => {
            let p = [d.x as f64, d.y as f64, d.z as f64];
            let v = [d.vx as f64, d.vy as f64, d.vz as f64];
            if !finite(&p)
                || !finite(&v)
                || p.iter().any(|x| x.abs() > 1e4)
                || v.iter().any(|x| x.abs() > 1e3)
            {
                inc(&c.telemetry_rejected);
                return;
            }
            inc(&c.position_rx);
            let mut t = lock(&sh.telem);
            t.pos_ns = now;
            t.pos_ned = p;
            t.vel_ned = v;
        }
        MavMessage::COMMAND_ACK(d) => {
            inc(&c.acks_rx);
            lock(&sh.acks).push(Ack {
                command: d.command as u32,
                result: d.result as u8,
                recv_ns: now,
            });
        }
        _ => {}
    }
}

pub(crate) fn arm_rx(sock: &UdpSocket, sh: &Shared, stop: &AtomicBool, n: usize) {
    let mut buf = [0u8; 512];
    let mut last: Option<u32> = None;
    while !stop.load(Ordering::Relaxed) {
        let Ok((len, _)) = sock.recv_from(&mut buf) else {
            continue;
        };
        match JointFrame::decode(&buf[..len]) {
            Ok(f) if f.header.n_joints as usize == n && wire::seq_after(f.header.seq, last) => {
                last = Some(f.header.seq);
                if f.q.iter().chain(&f.qd).any(|x| x.abs() > 1e3) {
                    inc(&sh.counters.joints_rejected);
                    continue;
                }
                inc(&sh.counters.joints_rx);
                let mut g = lock(&sh.joints);
                g.recv_ns = now_ns();
                g.q = f.q;
                g.qd = f.qd;
            }
            _ => inc(&sh.counters.joints_rejected),
        }
    }
}

pub(crate) fn wrench_rx(sock: &UdpSocket, sh: &Shared, stop: &AtomicBool) {
    let mut buf = [0u8; 512];
    let mut last: Option<u32> = None;
    while !stop.load(Ordering::Relaxed) {
        let Ok((len, _)) = sock.recv_from(&mut buf) else {
            continue;
        };
        match WrenchFrame::decode(&buf[..len]) {
            Ok(f) if wire::seq_after(f.header.seq, last) => {
                last = Some(f.header.seq);
                if f.wrench.iter().any(|x| x.abs() > 1e5) {
                    inc(&sh.counters.wrench_rejected);
                    continue;
                }
                inc(&sh.counters.wrench_rx);
                let mut g = lock(&sh.wrench);
                g.recv_ns = now_ns();
                g.wrench = f.wrench;
                g.fault = f.header.flags & wire::WRENCH_FLAG_FAULT != 0;
            }
            _ => inc(&sh.counters.wrench_rejected),
        }
    }
}
