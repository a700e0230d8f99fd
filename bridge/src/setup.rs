//! Opening the MAVLink backend: the configuration and parameters checked, every socket bound
//! (autopilot link, arm adapter, wrist sensor per served UAM) and the I/O threads started.

use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use nalgebra::UnitQuaternion;

use uam_model::params::Params;
use uam_model::{UamData, UamModel};
use uam_msg::{Role, MAX_JOINTS};
use uam_node::PortStats;
use uam_rt::now_ns;

use crate::backend::{Cache, MavlinkBackend, Uam, READ_TIMEOUT};
use crate::config::{resolve, BridgeConfig, Endpoint};
use crate::error::{io_err, BridgeError};
use crate::link::Link;
use crate::mavframe::Parsed;
use crate::rx::{arm_rx, handle_mavlink, wrench_rx};
use crate::signing::Signing;
use crate::slots::{inc, Confirm, Shared};
use crate::tx::Sender;

impl MavlinkBackend {
    /// Binds every socket and starts the I/O threads (our HEARTBEAT and the zero setpoint
    /// stream begin at once); `start` then does the bring-up.
    pub fn new(cfg: BridgeConfig, params: &Params) -> Result<MavlinkBackend, BridgeError> {
        cfg.validate().map_err(BridgeError::Config)?;
        let n_joints = params.n_joints();
        if n_joints > MAX_JOINTS {
            return Err(BridgeError::Config(format!(
                "{n_joints} joints (at most {MAX_JOINTS})"
            )));
        }
        let model = UamModel::new(params);
        let stop = Arc::new(AtomicBool::new(false));
        let key = match &cfg.signing {
            Some(sc) => Some(sc.load_key().map_err(BridgeError::Config)?),
            None => None,
        };
        let mut uam: [Option<Uam>; 2] = [None, None];
        for (i, c) in cfg.served().into_iter().enumerate() {
            // A vehicle this process does not serve (`vehicle`): nothing of it is opened.
            let Some(c) = c else {
                continue;
            };
            let r = Role::ALL[i].name();
            let ep = Endpoint::parse(&c.mavlink).map_err(BridgeError::Config)?;
            let link = Link::open(
                ep,
                c.own_system_id.unwrap_or(c.system_id),
                c.own_component_id,
            )
            .map_err(io_err(format!("{r}: {}", c.mavlink)))?
            // One signing state per link: its own timestamps and streams.
            .with_signing(key.map(|k| {
                let sc = cfg.signing.as_ref().expect("key from it");
                Arc::new(Signing::new(k, sc.link_id, sc.accept_unsigned))
            }));
            let bind = |a: &str| -> Result<UdpSocket, BridgeError> {
                let addr = resolve(a).map_err(BridgeError::Config)?;
                let s = UdpSocket::bind(addr).map_err(io_err(format!("{r}: bind {a}")))?;
                s.set_read_timeout(Some(READ_TIMEOUT))
                    .map_err(io_err(format!("{r}: {a}")))?;
                Ok(s)
            };
            let arm = bind(&c.arm.listen)?;
            let wrench = bind(&c.wrench.listen)?;
            let arm_dest = resolve(&c.arm.send_to).map_err(BridgeError::Config)?;
            let d = c.wrench.sensor_rpy_deg;
            let sensor_rot = UnitQuaternion::from_euler_angles(
                d[0].to_radians(),
                d[1].to_radians(),
                d[2].to_radians(),
            )
            .to_rotation_matrix()
            .into_inner();
            uam[i] = Some(Uam {
                cfg: c.clone(),
                endpoint: c.mavlink.clone(),
                link: Arc::new(link),
                arm: Arc::new(arm),
                arm_dest,
                wrench: Arc::new(wrench),
                sh: Arc::new(Shared::default()),
                cache: Cache::default(),
                sensor_rot,
                stale: 0,
                failsafe_tick: None,
                data: Box::new(UamData::new(&model)),
                confirm: Confirm::default(),
            });
        }
        let mut b = MavlinkBackend {
            period_ns: params.control_period_ns(),
            n_joints,
            arm_length: params.uav.arm_length,
            stale_periods: cfg
                .stale_periods
                .unwrap_or(params.timing.stale_periods)
                .max(1) as u64,
            model,
            uam,
            stop,
            threads: Vec::new(),
            stats: [PortStats::default(); 2],
            tick: 0,
            t0_ns: now_ns(),
            started: false,
            last_tick_ns: 0,
            log: Vec::new(),
            t_bringup_ns: 0,
            bringup_ms: None,
            commands: [Vec::new(), Vec::new()],
            cfg,
        };
        b.spawn()?;
        Ok(b)
    }

    /// Starts each served UAM's threads: `mavlink-rx`, `arm-rx`, `wrench-rx` and `tx`.
    fn spawn(&mut self) -> Result<(), BridgeError> {
        for i in 0..2 {
            let r = Role::ALL[i].name();
            let Some(u) = &self.uam[i] else {
                continue;
            };
            let spawn = |name: String, f: Box<dyn FnOnce() + Send>| {
                std::thread::Builder::new()
                    .name(name.clone())
                    .spawn(f)
                    .map_err(io_err(format!("spawn {name}")))
            };
            // mavlink rx
            let mut reader = u
                .link
                .reader(READ_TIMEOUT)
                .map_err(io_err(format!("{r}: {}", u.endpoint)))?;
            let (sh, stop) = (u.sh.clone(), self.stop.clone());
            let ids = (u.cfg.system_id, u.cfg.component_id);
            self.threads.push(spawn(
                format!("{r}-mav-rx"),
                Box::new(move || {
                    let c = &sh.counters;
                    while !stop.load(Ordering::Relaxed) {
                        reader.recv(|p| match p {
                            Parsed::Message(h, m) => handle_mavlink(&sh, ids, h, &m),
                            Parsed::BadCrc => inc(&c.mavlink_bad_crc),
                            Parsed::Malformed => inc(&c.mavlink_malformed),
                            Parsed::Unsigned => inc(&c.mavlink_unsigned),
                            Parsed::BadSignature => inc(&c.mavlink_bad_signature),
                        });
                    }
                }),
            )?);
            // arm rx
            let (sock, sh, stop, n) = (
                u.arm.clone(),
                u.sh.clone(),
                self.stop.clone(),
                self.n_joints,
            );
            self.threads.push(spawn(
                format!("{r}-arm-rx"),
                Box::new(move || arm_rx(&sock, &sh, &stop, n)),
            )?);
            // wrench rx
            let (sock, sh, stop) = (u.wrench.clone(), u.sh.clone(), self.stop.clone());
            self.threads.push(spawn(
                format!("{r}-wrench-rx"),
                Box::new(move || wrench_rx(&sock, &sh, &stop)),
            )?);
            // tx
            let tx = Sender {
                link: u.link.clone(),
                arm: u.arm.clone(),
                arm_dest: u.arm_dest,
                sh: u.sh.clone(),
                stop: self.stop.clone(),
                target: (u.cfg.system_id, u.cfg.component_id),
                n_joints: self.n_joints as u16,
                setpoint_ns: (1e9 / self.cfg.setpoint_hz) as u64,
                heartbeat_ns: (1e9 / self.cfg.heartbeat_hz) as u64,
                watchdog_ns: self.cfg.timeouts.watchdog_ms * 1_000_000,
                retry_ns: self.cfg.bringup.ack_timeout_ms * 1_000_000,
                failsafe: self.cfg.failsafe.clone(),
                autopilot: self.cfg.autopilot,
            };
            self.threads
                .push(spawn(format!("{r}-tx"), Box::new(move || tx.run()))?);
        }
        Ok(())
    }
}
