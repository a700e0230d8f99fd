//! `uam model --urdf` parsed back with an XML reader: every mass, centre of mass, inertia,
//! joint placement and axis equals the model's (`UamModel::new`), and the URDF's joint chain
//! puts the gripper where the model's kinematics does.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use quick_xml::events::Event;
use uam_model::params::Params;
use uam_model::{kinematics, UamData, UamModel, MAX_JOINTS};

#[derive(Debug, Default)]
struct Link {
    mass: Option<f64>,
    com: Vector3<f64>,
    /// ixx, ixy, ixz, iyy, iyz, izz.
    inertia: [f64; 6],
}

#[derive(Debug, Default)]
struct Joint {
    kind: String,
    parent: String,
    child: String,
    origin: Vector3<f64>,
    axis: Vector3<f64>,
}

fn attrs(e: &quick_xml::events::BytesStart) -> BTreeMap<String, String> {
    e.attributes()
        .map(|a| {
            let a = a.unwrap();
            (
                String::from_utf8(a.key.as_ref().to_vec()).unwrap(),
                String::from_utf8(a.value.to_vec()).unwrap(),
            )
        })
        .collect()
}

fn vec3(s: &str) -> Vector3<f64> {
    let v: Vec<f64> = s.split_whitespace().map(|x| x.parse().unwrap()).collect();
    Vector3::new(v[0], v[1], v[2])
}

fn parse(xml: &str) -> (BTreeMap<String, Link>, Vec<Joint>) {
    let mut r = quick_xml::Reader::from_str(xml);
    let (mut links, mut joints) = (BTreeMap::new(), Vec::new());
    let mut link: Option<String> = None;
    let (mut in_inertial, mut in_joint) = (false, false);
    loop {
        match r.read_event().unwrap() {
            Event::Eof => break,
            Event::Start(e) | Event::Empty(e) => {
                let a = attrs(&e);
                match e.name().as_ref() {
                    b"link" => {
                        let name = a["name"].clone();
                        links.insert(name.clone(), Link::default());
                        link = Some(name);
                    }
                    b"joint" => {
                        in_joint = true;
                        joints.push(Joint {
                            kind: a["type"].clone(),
                            ..Joint::default()
                        });
                    }
                    b"inertial" => in_inertial = true,
                    b"parent" if in_joint => joints.last_mut().unwrap().parent = a["link"].clone(),
                    b"child" if in_joint => joints.last_mut().unwrap().child = a["link"].clone(),
                    b"axis" if in_joint => joints.last_mut().unwrap().axis = vec3(&a["xyz"]),
                    b"origin" if in_joint => joints.last_mut().unwrap().origin = vec3(&a["xyz"]),
                    b"origin" if in_inertial => {
                        links.get_mut(link.as_ref().unwrap()).unwrap().com = vec3(&a["xyz"])
                    }
                    b"mass" if in_inertial => {
                        links.get_mut(link.as_ref().unwrap()).unwrap().mass =
                            Some(a["value"].parse().unwrap())
                    }
                    b"inertia" if in_inertial => {
                        let l = links.get_mut(link.as_ref().unwrap()).unwrap();
                        for (k, n) in ["ixx", "ixy", "ixz", "iyy", "iyz", "izz"]
                            .iter()
                            .enumerate()
                        {
                            l.inertia[k] = a[*n].parse().unwrap();
                        }
                    }
                    _ => {}
                }
            }
            Event::End(e) => match e.name().as_ref() {
                b"inertial" => in_inertial = false,
                b"joint" => in_joint = false,
                _ => {}
            },
            _ => {}
        }
    }
    (links, joints)
}

fn urdf(args: &[&str]) -> String {
    let out = std::process::Command::new(crate::support::uam_exe())
        .args(["model", "--urdf"])
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Well-formed as XML 1.0 says, which lenient readers do not check: no `--` inside a comment;
/// and Python's xml.etree parses it (when there is a python3; CI installs one).
fn well_formed(xml: &str) {
    for c in xml.split("<!--").skip(1) {
        let body = c.split("-->").next().unwrap();
        assert!(
            !body.contains("--") && !body.ends_with('-'),
            "a comment holds `--`: {body}"
        );
    }
    use std::io::Write;
    let py = "import sys, xml.etree.ElementTree as E; E.fromstring(sys.stdin.read())";
    let Ok(mut child) = std::process::Command::new("python3")
        .args(["-c", py])
        .stdin(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
    else {
        return;
    };
    child
        .stdin
        .take()
        .unwrap()
        .write_all(xml.as_bytes())
        .unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(
        o.status.success(),
        "xml.etree refuses the URDF: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn check(xml: &str, p: &Params, role: &str) {
    well_formed(xml);
    let m = UamModel::new(p);
    let (links, joints) = parse(xml);
    // Body, n links and the gripper; n revolute joints and the fixed gripper joint.
    assert_eq!(links.len(), m.n + 2, "{:?}", links.keys());
    assert_eq!(joints.len(), m.n + 1);
    let body = &links[role];
    assert_eq!(body.mass, Some(m.uav_mass));
    let diag = |i: &[f64; 6]| [i[0], i[3], i[5]];
    let off = |i: &[f64; 6]| [i[1], i[2], i[4]];
    assert_eq!(
        diag(&body.inertia),
        [0, 1, 2].map(|k| m.uav_inertia[(k, k)])
    );
    assert_eq!(off(&body.inertia), [0.0; 3]);
    let mut total = body.mass.unwrap();
    let mut parent = role.to_string();
    for (k, (j, ml)) in joints.iter().zip(&m.links[..m.n]).enumerate() {
        let name = format!("{role}/link{}", k + 1);
        let l = &links[&name];
        assert_eq!(l.mass, Some(ml.mass), "{name}");
        assert_eq!(l.com, ml.com, "{name}");
        assert_eq!(
            diag(&l.inertia),
            [0, 1, 2].map(|i| ml.inertia[(i, i)]),
            "{name}"
        );
        assert_eq!(off(&l.inertia), [0.0; 3], "{name}");
        assert_eq!(
            (j.parent.as_str(), j.child.as_str()),
            (parent.as_str(), name.as_str())
        );
        assert_eq!(j.kind, "continuous");
        assert_eq!(j.origin, ml.offset, "{name}");
        assert!((j.axis - ml.axis).norm() < 1e-15, "{name}");
        total += l.mass.unwrap();
        parent = name;
    }
    let g = &joints[m.n];
    assert_eq!(
        (g.kind.as_str(), g.parent.as_str()),
        ("fixed", parent.as_str())
    );
    assert_eq!(g.child, format!("{role}/gripper"));
    assert_eq!(g.origin, m.tool);
    assert!((total - m.total_mass).abs() < 1e-12);

    // The URDF chain at a bent pose puts the gripper where the model's kinematics does.
    let mut q = [0.0; MAX_JOINTS];
    q[..m.n].copy_from_slice(&[0.9, -0.4, 0.3, 0.2, 0.1, 0.05][..m.n]);
    let (pos, att) = (
        Vector3::new(0.3, -1.0, 2.0),
        UnitQuaternion::from_euler_angles(0.1, -0.2, 0.7),
    );
    let mut data = UamData::new(&m);
    kinematics(&m, &mut data, &pos, &att, &q);
    let mut pose = Isometry3::from_parts(Translation3::from(pos), att);
    for (k, j) in joints.iter().enumerate() {
        let rot = if j.kind == "fixed" {
            UnitQuaternion::identity()
        } else {
            UnitQuaternion::from_axis_angle(&Unit::new_normalize(j.axis), q[k])
        };
        pose *= Isometry3::from_parts(Translation3::from(j.origin), rot);
    }
    assert!(
        (pose.translation.vector - data.tool_position).norm() < 1e-12,
        "{} vs {}",
        pose.translation.vector,
        data.tool_position
    );
}

#[test]
fn the_urdf_has_the_models_masses_inertias_and_joints() {
    let p = Params::paper();
    check(&urdf(&[]), &p, "leader");
    check(&urdf(&["--role", "follower"]), &p, "follower");
    let rod = Params::load("rod", None).unwrap();
    check(&urdf(&["--preset", "rod"]), &rod, "leader");
}

/// A URDF parser (urdf-rs) reads the same masses, inertias and joints, and what
/// robot_state_publisher and RViz2 need holds: names unique, every link reachable from one
/// root (the body: a floating base, placed in `world` by /tf).
fn parses_as_urdf(xml: &str, p: &Params, role: &str) {
    let robot = urdf_rs::read_from_string(xml).unwrap_or_else(|e| panic!("urdf-rs: {e}"));
    let m = UamModel::new(p);
    let names: std::collections::BTreeSet<&str> =
        robot.links.iter().map(|l| l.name.as_str()).collect();
    assert_eq!(names.len(), robot.links.len(), "link names repeat");
    let joints: std::collections::BTreeSet<&str> =
        robot.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(joints.len(), robot.joints.len(), "joint names repeat");
    let children: Vec<&str> = robot.joints.iter().map(|j| j.child.link.as_str()).collect();
    let roots: Vec<&str> = names
        .iter()
        .copied()
        .filter(|n| !children.contains(n))
        .collect();
    assert_eq!(roots, [role], "one root, the body");
    for j in &robot.joints {
        assert!(
            names.contains(j.parent.link.as_str()),
            "{}: no parent",
            j.name
        );
    }
    let body = robot.links.iter().find(|l| l.name == role).unwrap();
    assert_eq!(body.inertial.mass.value, m.uav_mass);
    assert_eq!(body.inertial.inertia.iyy, m.uav_inertia[(1, 1)]);
    for k in 0..m.n {
        let l = &robot.links[k + 1];
        assert_eq!(l.name, format!("{role}/link{}", k + 1));
        assert_eq!(l.inertial.mass.value, m.links[k].mass);
        assert_eq!(l.inertial.inertia.ixx, m.links[k].inertia[(0, 0)]);
        assert_eq!(l.inertial.inertia.izz, m.links[k].inertia[(2, 2)]);
        assert_eq!(*l.inertial.origin.xyz, <[f64; 3]>::from(m.links[k].com));
        let j = &robot.joints[k];
        assert_eq!(j.name, format!("{role}/joint{}", k + 1));
        assert_eq!(j.joint_type, urdf_rs::JointType::Continuous);
        assert_eq!(*j.origin.xyz, <[f64; 3]>::from(m.links[k].offset));
        assert_eq!(*j.axis.xyz, <[f64; 3]>::from(m.links[k].axis));
    }
    let g = robot.joints.last().unwrap();
    assert_eq!(g.joint_type, urdf_rs::JointType::Fixed);
    assert_eq!(*g.origin.xyz, <[f64; 3]>::from(m.tool));
}

#[test]
fn a_urdf_parser_reads_the_model_and_one_root() {
    let p = Params::paper();
    parses_as_urdf(&urdf(&[]), &p, "leader");
    parses_as_urdf(&urdf(&["--role", "follower"]), &p, "follower");
    let rod = Params::load("rod", None).unwrap();
    parses_as_urdf(&urdf(&["--preset", "rod"]), &rod, "leader");
}

#[test]
fn urdf_flags_are_checked() {
    let out = std::process::Command::new(crate::support::uam_exe())
        .args(["model", "--urdf", "--role", "pilot"])
        .output()
        .unwrap();
    assert!(!out.status.success());
}
