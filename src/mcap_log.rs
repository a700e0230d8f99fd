//! DIR/trajectory.csv as DIR/run.mcap: one channel per message kind, JSON messages with JSON
//! schemas (Foxglove decodes them without plugins), log time = simulation time in ns.

use crate::figures::{read_summary, Trajectory};
use anyhow::{anyhow, Result};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// The channels written, in order.
pub const CHANNELS: [&str; 6] = [
    "/leader/state",
    "/follower/state",
    "/leader/command",
    "/follower/command",
    "/object",
    "/tf",
];

/// Frames on `/tf` (parent `world`), so Foxglove's 3D panel shows the pair moving.
pub const FRAMES: [&str; 3] = ["leader", "follower", "beam"];

/// Errors of the mcap crate and of I/O as one line naming the file.
trait At<T> {
    fn at(self, path: &Path) -> Result<T>;
}

impl<T, E: std::fmt::Display> At<T> for std::result::Result<T, E> {
    fn at(self, path: &Path) -> Result<T> {
        self.map_err(|e| anyhow!("{}: {e}", path.display()))
    }
}

fn vec3_schema(desc: &str, unit: &str) -> Value {
    json!({
        "type": "object",
        "description": format!("{desc} ({unit})"),
        "properties": { "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"} },
        "required": ["x", "y", "z"]
    })
}

fn state_schema() -> Value {
    json!({
        "title": "uam.UamState",
        "description": "One UAM's state in one control period (SI units, world frame unless noted)",
        "type": "object",
        "properties": {
            "t": {"type": "number", "description": "simulation time (s)"},
            "position": vec3_schema("UAV position, world", "m"),
            "rpy": {
                "type": "object",
                "description": "ZYX Euler angles (rad)",
                "properties": { "roll": {"type": "number"}, "pitch": {"type": "number"}, "yaw": {"type": "number"} },
                "required": ["roll", "pitch", "yaw"]
            },
            "velocity": vec3_schema("UAV velocity, world", "m/s"),
            "angular_velocity": vec3_schema("UAV angular velocity, body", "rad/s"),
            "q": {"type": "array", "items": {"type": "number"}, "description": "joint angles (rad)"},
            "qdot": {"type": "array", "items": {"type": "number"}, "description": "joint rates (rad/s)"},
            "force": vec3_schema("force on the gripper by the object, world", "N"),
            "torque": vec3_schema("torque on the gripper by the object, world", "N m"),
            "failsafe": {"type": "boolean"}
        },
        "required": ["t", "position", "rpy", "velocity", "angular_velocity", "q", "qdot", "force", "torque", "failsafe"]
    })
}

fn command_schema() -> Value {
    json!({
        "title": "uam.UamCommand",
        "description": "One UAM's reference and actuation in one control period",
        "type": "object",
        "properties": {
            "t": {"type": "number", "description": "simulation time (s)"},
            "reference_position": vec3_schema("reference position, world", "m"),
            "reference_yaw": {"type": "number", "description": "reference yaw (rad)"},
            "rotor_speeds": {"type": "array", "items": {"type": "number"}, "description": "rotor speeds 1-4 (rad/s)"},
            "saturated": {"type": "boolean", "description": "the mixer limited this command"}
        },
        "required": ["t", "reference_position", "reference_yaw", "rotor_speeds", "saturated"]
    })
}

fn object_schema() -> Value {
    json!({
        "title": "uam.Object",
        "description": "The carried beam in one control period",
        "type": "object",
        "properties": {
            "t": {"type": "number", "description": "simulation time (s)"},
            "beam_position": vec3_schema("beam centre, world", "m"),
            "internal_force": {"type": "number", "description": "internal force, tension positive (N)"},
            "force_sum_z": {"type": "number", "description": "F_z^l + F_z^f (N)"},
            "force_sum_expected_z": {"type": "number", "description": "expected F_z^l + F_z^f (N)"}
        },
        "required": ["t", "beam_position", "internal_force", "force_sum_z", "force_sum_expected_z"]
    })
}

/// Foxglove's well-known `foxglove.FrameTransforms` as a JSON schema: Foxglove recognises
/// the schema name and draws the frames in its 3D panel.
fn frame_transforms_schema() -> Value {
    let vec3 = json!({
        "type": "object",
        "properties": { "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"} }
    });
    json!({
        "title": "foxglove.FrameTransforms",
        "description": "An array of FrameTransform messages",
        "type": "object",
        "properties": {
            "transforms": {
                "type": "array",
                "items": {
                    "title": "foxglove.FrameTransform",
                    "type": "object",
                    "properties": {
                        "timestamp": {
                            "type": "object",
                            "properties": { "sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999} }
                        },
                        "parent_frame_id": {"type": "string"},
                        "child_frame_id": {"type": "string"},
                        "translation": vec3,
                        "rotation": {
                            "type": "object",
                            "properties": { "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"} }
                        }
                    }
                }
            }
        }
    })
}

/// Quaternion (x, y, z, w) of the ZYX Euler angles, `R = Rz(yaw) Ry(pitch) Rx(roll)`.
fn quat_zyx(roll: f64, pitch: f64, yaw: f64) -> [f64; 4] {
    let (sr, cr) = (roll / 2.0).sin_cos();
    let (sp, cp) = (pitch / 2.0).sin_cos();
    let (sy, cy) = (yaw / 2.0).sin_cos();
    [
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ]
}

fn transform(ns: u64, child: &str, p: [f64; 3], q: [f64; 4]) -> Value {
    json!({
        "timestamp": {"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000},
        "parent_frame_id": "world",
        "child_frame_id": child,
        "translation": {"x": p[0], "y": p[1], "z": p[2]},
        "rotation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]},
    })
}

/// Column slices for one UAM, looked up once.
struct Side<'a> {
    pos: [&'a [f64]; 3],
    rpy: [&'a [f64]; 3],
    vel: [&'a [f64]; 3],
    omega: [&'a [f64]; 3],
    q: Vec<&'a [f64]>,
    qd: Vec<&'a [f64]>,
    force: [&'a [f64]; 3],
    torque: [&'a [f64]; 3],
    failsafe: &'a [f64],
    pos_ref: [&'a [f64]; 3],
    yaw_ref: &'a [f64],
    rotors: [&'a [f64]; 4],
    sat: &'a [f64],
}

fn cols<'a, const N: usize>(
    tr: &'a Trajectory,
    p: &str,
    names: [&str; N],
) -> Result<[&'a [f64]; N]> {
    let v = names
        .iter()
        .map(|n| tr.col(&format!("{p}{n}")))
        .collect::<Result<Vec<_>>>()?;
    Ok(v.try_into()
        .unwrap_or_else(|_| unreachable!("N names give N columns")))
}

impl<'a> Side<'a> {
    fn new(tr: &'a Trajectory, p: &str) -> Result<Self> {
        let n = tr.joints(p);
        Ok(Self {
            pos: cols(tr, p, ["x", "y", "z"])?,
            rpy: cols(tr, p, ["roll", "pitch", "yaw"])?,
            vel: cols(tr, p, ["vx", "vy", "vz"])?,
            omega: cols(tr, p, ["wx", "wy", "wz"])?,
            q: (1..=n)
                .map(|i| tr.col(&format!("{p}q{i}")))
                .collect::<Result<_>>()?,
            qd: (1..=n)
                .map(|i| tr.col(&format!("{p}qd{i}")))
                .collect::<Result<_>>()?,
            force: cols(tr, p, ["fx", "fy", "fz"])?,
            torque: cols(tr, p, ["tx", "ty", "tz"])?,
            failsafe: tr.col(&format!("{p}failsafe"))?,
            pos_ref: cols(tr, p, ["xr", "yr", "zr"])?,
            yaw_ref: tr.col(&format!("{p}yawr"))?,
            rotors: cols(tr, p, ["rotor1", "rotor2", "rotor3", "rotor4"])?,
            sat: tr.col(&format!("{p}sat"))?,
        })
    }

    fn state(&self, i: usize, t: f64) -> Value {
        json!({
            "t": t,
            "position": v3(self.pos, i),
            "rpy": {"roll": self.rpy[0][i], "pitch": self.rpy[1][i], "yaw": self.rpy[2][i]},
            "velocity": v3(self.vel, i),
            "angular_velocity": v3(self.omega, i),
            "q": self.q.iter().map(|c| c[i]).collect::<Vec<_>>(),
            "qdot": self.qd.iter().map(|c| c[i]).collect::<Vec<_>>(),
            "force": v3(self.force, i),
            "torque": v3(self.torque, i),
            "failsafe": self.failsafe[i] > 0.5,
        })
    }

    fn quat(&self, i: usize) -> [f64; 4] {
        quat_zyx(self.rpy[0][i], self.rpy[1][i], self.rpy[2][i])
    }

    fn command(&self, i: usize, t: f64) -> Value {
        json!({
            "t": t,
            "reference_position": v3(self.pos_ref, i),
            "reference_yaw": self.yaw_ref[i],
            "rotor_speeds": self.rotors.iter().map(|c| c[i]).collect::<Vec<_>>(),
            "saturated": self.sat[i] > 0.5,
        })
    }
}

fn at(c: [&[f64]; 3], i: usize) -> [f64; 3] {
    [c[0][i], c[1][i], c[2][i]]
}

fn v3(c: [&[f64]; 3], i: usize) -> Value {
    json!({"x": c[0][i], "y": c[1][i], "z": c[2][i]})
}

/// Converts DIR/trajectory.csv into DIR/run.mcap and returns its path. summary.json, if
/// present, goes in as a metadata record named `summary`.
pub fn write_mcap(dir: &Path) -> Result<PathBuf> {
    let tr = Trajectory::read(&dir.join("trajectory.csv"))?;
    let t = tr.col("t")?;
    let sides = [Side::new(&tr, "l_")?, Side::new(&tr, "f_")?];
    let beam = cols(&tr, "", ["beam_x", "beam_y", "beam_z"])?;
    let internal = tr.col("internal_force")?;
    let fsum = tr.col("force_sum_z")?;
    let fexp = tr.col("force_sum_expected_z")?;
    let summary = read_summary(dir)?;

    let path = dir.join("run.mcap");
    let file = std::fs::File::create(&path).at(&path)?;
    let mut w = mcap::WriteOptions::new()
        .library("uam")
        .create(BufWriter::new(file))
        .at(&path)?;

    let schema = |w: &mut mcap::Writer<_>, name: &str, s: Value| -> Result<u16> {
        w.add_schema(name, "jsonschema", s.to_string().as_bytes())
            .at(&path)
    };
    let state_id = schema(&mut w, "uam.UamState", state_schema())?;
    let cmd_id = schema(&mut w, "uam.UamCommand", command_schema())?;
    let obj_id = schema(&mut w, "uam.Object", object_schema())?;
    let tf_id = schema(
        &mut w,
        "foxglove.FrameTransforms",
        frame_transforms_schema(),
    )?;
    let meta = BTreeMap::new();
    let mut chan =
        |schema_id: u16, topic: &str| w.add_channel(schema_id, topic, "json", &meta).at(&path);
    let ch = [
        chan(state_id, CHANNELS[0])?,
        chan(state_id, CHANNELS[1])?,
        chan(cmd_id, CHANNELS[2])?,
        chan(cmd_id, CHANNELS[3])?,
        chan(obj_id, CHANNELS[4])?,
        chan(tf_id, CHANNELS[5])?,
    ];

    let mut buf = Vec::with_capacity(1024);
    for (i, &ti) in t.iter().enumerate() {
        // Simulation time, ns; a NaN/negative time (corrupt row) is clamped to 0 rather than wrapping.
        let ns = (ti * 1e9).round().max(0.0) as u64;
        let msgs = [
            sides[0].state(i, ti),
            sides[1].state(i, ti),
            sides[0].command(i, ti),
            sides[1].command(i, ti),
            json!({
                "t": ti,
                "beam_position": v3(beam, i),
                "internal_force": internal[i],
                "force_sum_z": fsum[i],
                "force_sum_expected_z": fexp[i],
            }),
            json!({ "transforms": [
                transform(ns, FRAMES[0], at(sides[0].pos, i), sides[0].quat(i)),
                transform(ns, FRAMES[1], at(sides[1].pos, i), sides[1].quat(i)),
                // The CSV has the beam's position only; its frame keeps the world orientation.
                transform(ns, FRAMES[2], at(beam, i), [0.0, 0.0, 0.0, 1.0]),
            ]}),
        ];
        for (&channel_id, m) in ch.iter().zip(&msgs) {
            buf.clear();
            serde_json::to_writer(&mut buf, m)?;
            let header = mcap::records::MessageHeader {
                channel_id,
                sequence: i as u32,
                log_time: ns,
                publish_time: ns,
            };
            w.write_to_known_channel(&header, &buf).at(&path)?;
        }
    }

    if let Some(Value::Object(obj)) = summary {
        let metadata: BTreeMap<String, String> = obj
            .into_iter()
            .map(|(k, v)| {
                (
                    k,
                    if let Value::String(s) = v {
                        s
                    } else {
                        v.to_string()
                    },
                )
            })
            .collect();
        w.write_metadata(&mcap::records::Metadata {
            name: "summary".into(),
            metadata,
        })
        .at(&path)?;
    }
    w.finish().at(&path)?;
    Ok(path)
}

/// Messages per topic in an MCAP file, read back with the mcap crate (used by tests and checks).
pub fn count_messages(path: &Path) -> Result<BTreeMap<String, usize>> {
    let buf = std::fs::read(path).at(path)?;
    let mut counts = BTreeMap::new();
    for m in mcap::MessageStream::new(&buf).at(path)? {
        let m = m.at(path)?;
        *counts.entry(m.channel.topic.clone()).or_insert(0) += 1;
    }
    Ok(counts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_matches_zyx_euler() {
        // Pure yaw of 90 deg: rotation about z by pi/2.
        let q = quat_zyx(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((q[2] - h).abs() < 1e-12 && (q[3] - h).abs() < 1e-12 && q[0].abs() < 1e-12);
        // A general attitude: the quaternion's matrix equals Rz(yaw) Ry(pitch) Rx(roll).
        let (r, p, y) = (0.3_f64, -0.2_f64, 1.1_f64);
        let [x, yq, z, w] = quat_zyx(r, p, y);
        let from_q = [
            [
                1.0 - 2.0 * (yq * yq + z * z),
                2.0 * (x * yq - z * w),
                2.0 * (x * z + yq * w),
            ],
            [
                2.0 * (x * yq + z * w),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (yq * z - x * w),
            ],
            [
                2.0 * (x * z - yq * w),
                2.0 * (yq * z + x * w),
                1.0 - 2.0 * (x * x + yq * yq),
            ],
        ];
        let (sr, cr) = r.sin_cos();
        let (sp, cp) = p.sin_cos();
        let (sy, cy) = y.sin_cos();
        let zyx = [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ];
        for i in 0..3 {
            for j in 0..3 {
                assert!((from_q[i][j] - zyx[i][j]).abs() < 1e-12, "{i}{j}");
            }
        }
    }
}
