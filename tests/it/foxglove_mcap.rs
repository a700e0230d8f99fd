//! A real Study I run's MCAP read back with the mcap reader: the well-known Foxglove channels
//! decode, the beam's frame rotates over the run, log times are wall-clock epoch ns, and the
//! typed channels' schemas name the fields the Plot panel reads.

use std::collections::{BTreeMap, BTreeSet};
use std::time::{SystemTime, UNIX_EPOCH};

use foxglove::messages::{FrameTransforms, SceneUpdate};
use prost::Message;

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

#[test]
fn a_study1_mcap_has_foxglove_frames_a_turning_beam_and_epoch_log_times() {
    let d = crate::support::out_dir("fox-mcap");
    let before = now_ns();
    let status = std::process::Command::new(crate::support::uam_exe())
        .args(["sim", "--no-plot", "--out"])
        .arg(&d)
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success(), "uam sim failed: {status}");
    let after = now_ns();
    let buf = std::fs::read(d.join("run.mcap")).unwrap();
    let fields_of = channel_fields(&buf);
    let seen = read_messages(&buf, before, after);
    // 15 s of Study I: /tf and /scene at the file's scene rate.
    let want = (15.0 * uam::mcap_log::SCENE_HZ) as usize;
    assert!(
        seen.tfs >= want && seen.scenes >= want,
        "{} /tf, {} /scene",
        seen.tfs,
        seen.scenes
    );
    // The fixed geometry once a second of the file.
    assert_eq!(
        seen.fixed,
        seen.scenes.div_ceil(uam::viz::FIXED_EVERY as usize),
        "{} /scene/fixed",
        seen.fixed
    );
    assert!(
        (seen.last_log - seen.first_log) as f64 > 14.9e9,
        "log times span the run"
    );
    // The beam lies along the line from the follower's gripper to the leader's: +y at the
    // start (the follower starts one beam length along -y), not the world's orientation.
    let x0 = seen.first_beam.unwrap() * nalgebra::Vector3::x();
    assert!(
        x0.angle(&nalgebra::Vector3::y()).to_degrees() < 2.0,
        "beam axis at start {x0}"
    );
    // The pair's steps tilt and turn that line (a few tenths of a degree in Study I, as the
    // grasps drag the follower along): the beam's frame rotates over the run.
    assert!(
        seen.max_turn.to_degrees() > 0.05,
        "beam turned only {:.3} deg",
        seen.max_turn.to_degrees()
    );
    eprintln!("beam turned up to {:.2} deg", seen.max_turn.to_degrees());
    layout_plots_existing_fields(&fields_of);
    let _ = std::fs::remove_dir_all(&d);
}

/// Each channel's schema is a protobuf FileDescriptorSet: the field names it declares, by
/// topic; the command channel has the fields the Plot panel reads.
fn channel_fields(buf: &[u8]) -> BTreeMap<String, BTreeSet<String>> {
    let summary = mcap::Summary::read(buf).unwrap().expect("summary section");
    fn names(m: &prost_types::DescriptorProto, out: &mut BTreeSet<String>) {
        out.extend(m.field.iter().filter_map(|f| f.name.clone()));
        m.nested_type.iter().for_each(|n| names(n, out));
    }
    let mut fields_of = BTreeMap::new();
    for c in summary.channels.values() {
        let schema = c.schema.as_ref().unwrap();
        let fds = prost_types::FileDescriptorSet::decode(&schema.data[..]).unwrap();
        let mut fields = BTreeSet::new();
        for m in fds.file.iter().flat_map(|f| &f.message_type) {
            names(m, &mut fields);
        }
        fields_of.insert(c.topic.clone(), fields.clone());
        if c.topic == "/leader/command" {
            for f in [
                "t",
                "reference_position",
                "tracking_error",
                "tracking_error_norm",
                "rotor_speeds",
                "x",
                "y",
                "z",
            ] {
                assert!(fields.contains(f), "no field `{f}` in {fields:?}");
            }
        }
    }
    fields_of
}

/// What the messages of the file showed.
struct Seen {
    first_beam: Option<nalgebra::UnitQuaternion<f64>>,
    /// Largest rotation of the beam's frame from its first, rad.
    max_turn: f64,
    tfs: usize,
    scenes: usize,
    fixed: usize,
    first_log: u64,
    last_log: u64,
}

/// Reads every message: log times inside the run's wall-clock window, nine transforms per
/// `/tf`, the moving entities in each `/scene` and the fixed ones in each `/scene/fixed`.
fn read_messages(buf: &[u8], before: u64, after: u64) -> Seen {
    let mut seen = Seen {
        first_beam: None,
        max_turn: 0.0,
        tfs: 0,
        scenes: 0,
        fixed: 0,
        first_log: u64::MAX,
        last_log: 0,
    };
    for m in mcap::MessageStream::new(buf).unwrap() {
        let m = m.unwrap();
        // The run's wall-clock start + sim time: inside [before, after + 15 s of sim time].
        assert!(
            m.log_time >= before && m.log_time <= after + 15_000_000_000,
            "log time {} outside [{before}, {after} + 15 s]",
            m.log_time
        );
        seen.first_log = seen.first_log.min(m.log_time);
        seen.last_log = seen.last_log.max(m.log_time);
        match m.channel.topic.as_str() {
            "/tf" => {
                seen.tfs += 1;
                let tf = FrameTransforms::decode(&m.data[..]).unwrap();
                assert_eq!(
                    tf.transforms.len(),
                    9,
                    "2 x (body, 2 links, gripper) + beam"
                );
                let b = tf
                    .transforms
                    .iter()
                    .find(|t| t.child_frame_id == "beam")
                    .unwrap();
                assert_eq!(b.parent_frame_id, "world");
                let q = b.rotation.unwrap();
                let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    q.w, q.x, q.y, q.z,
                ));
                let q0 = *seen.first_beam.get_or_insert(q);
                seen.max_turn = seen.max_turn.max(q0.angle_to(&q));
            }
            "/scene" => {
                seen.scenes += 1;
                let s = SceneUpdate::decode(&m.data[..]).unwrap();
                let ids: BTreeSet<&str> = s.entities.iter().map(|e| e.id.as_str()).collect();
                for id in [
                    "leader/rotors",
                    "leader/wrench",
                    "follower/rotors",
                    "follower/wrench",
                ] {
                    assert!(ids.contains(id), "no entity {id} in {ids:?}");
                }
            }
            "/scene/fixed" => {
                // The geometry is there before the first moving part is drawn.
                assert_eq!(seen.fixed == 0, seen.scenes == 0, "/scene/fixed first");
                seen.fixed += 1;
                let s = SceneUpdate::decode(&m.data[..]).unwrap();
                let ids: BTreeSet<&str> = s.entities.iter().map(|e| e.id.as_str()).collect();
                for id in [
                    "leader/body",
                    "leader/link1",
                    "leader/link2",
                    "leader/gripper",
                    "follower/body",
                    "follower/gripper",
                    "beam",
                ] {
                    assert!(ids.contains(id), "no entity {id} in {ids:?}");
                }
            }
            _ => {}
        }
    }
    seen
}

/// Every plot of the shipped layout names a channel of the file and fields its schema has.
fn layout_plots_existing_fields(fields_of: &BTreeMap<String, BTreeSet<String>>) {
    let layout: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/docs/foxglove/uam-layout.json"
        ))
        .unwrap(),
    )
    .unwrap();
    let mut plotted = 0;
    for (id, panel) in layout["configById"].as_object().unwrap() {
        for p in panel["paths"].as_array().into_iter().flatten() {
            let path = p["value"].as_str().unwrap();
            let (topic, rest) = path.split_once('.').unwrap();
            let fields = fields_of
                .get(topic)
                .unwrap_or_else(|| panic!("{id}: no channel {topic}"));
            for f in rest.split('.') {
                let f = f.split('[').next().unwrap();
                assert!(fields.contains(f), "{id}: {path}: no field `{f}`");
            }
            plotted += 1;
        }
    }
    assert!(plotted >= 10, "{plotted} plotted paths");
    let topics = layout["configById"]["3D!pair"]["topics"]
        .as_object()
        .unwrap();
    assert!(
        ["/scene", "/scene/fixed", "/tf"]
            .iter()
            .all(|t| topics.contains_key(*t)),
        "the 3D panel shows every scene topic"
    );
}
