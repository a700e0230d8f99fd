//! Interpolation and validation of [`super::WaypointPath`] (waypoint files).

use super::*;

fn limits() -> FlightLimits {
    FlightLimits::from_params(&Params::paper())
}

fn csv(text: &str) -> Result<WaypointPath, TrajectoryError> {
    let rows = parse_csv(text, "test.csv")?;
    WaypointPath::new("test.csv", rows, &limits())
}

const SQUARE: &str =
    "t,x,y,z,yaw\n0,0,0,0,0\n3,1,0,0.2,10\n6,1,1,0.4,20\n9,0,1,0.2,0\n12,0,0,0,0\n";

#[test]
fn passes_through_every_waypoint() {
    let tr = csv(SQUARE).unwrap();
    for w in &tr.waypoints {
        let r = tr.sample(w.t);
        for k in 0..3 {
            assert!(
                (r.position[k] - w.position[k]).abs() < 1e-12,
                "{w:?}: {r:?}"
            );
        }
        assert!((r.yaw - w.yaw).abs() < 1e-12);
    }
}

#[test]
fn velocity_and_acceleration_are_continuous_at_the_knots() {
    let tr = csv(SQUARE).unwrap();
    let e = 1e-7;
    for w in &tr.waypoints[1..tr.waypoints.len() - 1] {
        let (a, b) = (tr.sample(w.t - e), tr.sample(w.t + e));
        assert!(
            (a.velocity - b.velocity).norm() < 1e-5,
            "v jumps at {}",
            w.t
        );
        assert!(
            (a.acceleration - b.acceleration).norm() < 1e-4,
            "a jumps at {}: {} vs {}",
            w.t,
            a.acceleration,
            b.acceleration
        );
        assert!((a.yaw_rate - b.yaw_rate).abs() < 1e-5);
    }
    // And the path really moves through the inner knots (not stop-and-go).
    assert!(tr.sample(6.0).velocity.norm() > 0.05);
}

#[test]
fn starts_and_ends_at_rest() {
    let tr = csv(SQUARE).unwrap();
    for t in [1e-9, tr.end_time() - 1e-9] {
        let r = tr.sample(t);
        assert!(r.velocity.norm() < 1e-6, "v({t}) = {}", r.velocity);
        assert!(r.acceleration.norm() < 1e-4, "a({t}) = {}", r.acceleration);
        assert!(r.yaw_rate.abs() < 1e-6);
    }
    let after = tr.sample(100.0);
    assert_eq!(after.position, Vector3::zeros());
    assert_eq!(after.velocity, Vector3::zeros());
}

#[test]
fn the_velocity_is_the_derivative_of_the_position() {
    let tr = csv(SQUARE).unwrap();
    let h = 1e-6;
    for k in 1..120 {
        let t = k as f64 * 0.1 + 0.013;
        let (a, b, c) = (tr.sample(t - h), tr.sample(t), tr.sample(t + h));
        let v = (c.position - a.position) / (2.0 * h);
        let acc = (c.velocity - a.velocity) / (2.0 * h);
        assert!((v - b.velocity).norm() < 1e-6, "t = {t}");
        assert!((acc - b.acceleration).norm() < 1e-5, "t = {t}");
        assert!(((c.yaw - a.yaw) / (2.0 * h) - b.yaw_rate).abs() < 1e-6);
    }
}

#[test]
fn two_waypoints_are_a_minimum_jerk_move() {
    let tr = csv("t,x,y,z,yaw\n0,0,0,0,0\n4,1,0,0,0\n").unwrap();
    // Minimum jerk: 10 s^3 - 15 s^4 + 6 s^5; half way at half time, peak speed 1.875 L/T.
    assert!((tr.sample(2.0).position.x - 0.5).abs() < 1e-12);
    assert!((tr.sample(2.0).velocity.x - 1.875 / 4.0).abs() < 1e-12);
    assert!(
        (tr.sample(1.0).position.x - (10.0 / 64.0 - 15.0 / 256.0 + 6.0 / 1024.0)).abs() < 1e-12
    );
}

#[test]
fn reference_is_anchored_at_the_start_pose() {
    let tr = csv(SQUARE).unwrap();
    let o = Vector3::new(0.0, 0.5, 2.0);
    let r = tr.reference(&o, 0.3, 3.0);
    assert!((r.position - Vector3::new(1.0, 0.5, 2.2)).norm() < 1e-12);
    assert!((r.yaw - 0.3 - 10f64.to_radians()).abs() < 1e-12);
}

fn message(r: Result<WaypointPath, TrajectoryError>) -> String {
    let m = r.expect_err("should be rejected").to_string();
    assert!(!m.contains('\n'), "one line: {m}");
    m
}

#[test]
fn unsorted_times_name_the_row() {
    let m = message(csv("t,x,y,z,yaw\n0,0,0,0,0\n5,1,0,0,0\n4,1,1,0,0\n"));
    assert!(m.contains("row 4") && m.contains("not after"), "{m}");
    let m = message(csv("t,x,y,z,yaw\n0,0,0,0,0\n5,1,0,0,0\n5,1,1,0,0\n"));
    assert!(m.contains("row 4"), "{m}");
}

#[test]
fn non_finite_values_name_the_row_and_column() {
    let m = message(csv("t,x,y,z,yaw\n0,0,0,0,0\n5,1,NaN,0,0\n"));
    assert!(
        m.contains("row 3") && m.contains("y is not a finite"),
        "{m}"
    );
    let m = message(csv("t,x,y,z,yaw\n0,0,0,0,0\n5,1,0,inf,0\n"));
    assert!(m.contains("row 3") && m.contains('z'), "{m}");
}

#[test]
fn an_unflyable_jump_names_the_row() {
    // 5 m in 0.5 s: about 19 m/s peak.
    let m = message(csv(
        "t,x,y,z,yaw\n0,0,0,0,0\n4,0.5,0,0,0\n4.5,5.5,0,0,0\n10,5.5,0,0,0\n",
    ));
    assert!(m.contains("row 4") && m.contains("peak speed"), "{m}");
    // Slow but jerky: 0.3 m there and back in 0.6 s stays under 2 m/s, not under the tilt.
    let m = message(csv("t,x,y,z,yaw\n0,0,0,0,0\n0.6,0.3,0,0,0\n1.2,0,0,0,0\n"));
    assert!(m.contains("horizontal acceleration"), "{m}");
    let m = message(csv("t,x,y,z,yaw\n0,0,0,0,0\n0.8,0,0,0.5,0\n"));
    assert!(m.contains("vertical acceleration"), "{m}");
    let m = message(csv("t,x,y,z,yaw\n0,0,0,0,0\n2,0,0,0,90\n"));
    assert!(m.contains("yaw rate"), "{m}");
}

#[test]
fn malformed_rows_are_one_line_errors() {
    let m = message(csv("t,x,y\n0,0,0\n"));
    assert!(m.contains("row 1") && m.contains("header"), "{m}");
    let m = message(csv("t,x,y,z,yaw\n0,0,0,0,0\n# a comment\n\n5,1,0\n"));
    assert!(m.contains("row 5") && m.contains("3 columns"), "{m}");
    let m = message(csv("t,x,y,z,yaw\n0,0,0,0,0\n5,one,0,0,0\n"));
    assert!(m.contains("row 3") && m.contains("`one`"), "{m}");
    let m = message(csv("t,x,y,z,yaw\n0,0,0,0,0\n"));
    assert!(m.contains("at least two"), "{m}");
    let m = message(csv("t,x,y,z,yaw\n1,0,0,0,0\n5,1,0,0,0\n"));
    assert!(m.contains("row 2") && m.contains("first waypoint"), "{m}");
    let m = message(csv(""));
    assert!(m.contains("header"), "{m}");
}

#[test]
fn toml_waypoints() {
    let text = "[[waypoint]]\nt = 0\nx = 0\ny = 0\nz = 0\n\n[[waypoint]]\nt = 5.0\nx = 1.0\ny = 0.0\nz = 0.5\nyaw = 30\n";
    let rows = parse_toml(text, "a.toml").unwrap();
    let tr = WaypointPath::new("a.toml", rows, &limits()).unwrap();
    assert!((tr.sample(5.0).yaw - 30f64.to_radians()).abs() < 1e-12);
    let bad = text.replace("x = 1.0", "x = nan");
    let m = message(WaypointPath::new(
        "a.toml",
        parse_toml(&bad, "a.toml").unwrap(),
        &limits(),
    ));
    assert!(m.contains("waypoint 2") && m.contains("x is not"), "{m}");
    let m = parse_toml(
        "[[waypoint]]\nt = 0\nx = 0\ny = 0\nz = 0\nw = 1\n",
        "a.toml",
    )
    .unwrap_err()
    .to_string();
    assert!(m.contains("unknown field") && !m.contains('\n'), "{m}");
}

#[test]
fn shipped_examples_are_flyable() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/trajectories");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let path = e.unwrap().path();
        if matches!(
            path.extension().and_then(|e| e.to_str()),
            Some("csv" | "toml")
        ) {
            let tr = WaypointPath::load(&path, &limits()).unwrap_or_else(|e| panic!("{e}"));
            assert!(tr.end_time() > 5.0);
            n += 1;
        }
    }
    assert!(n >= 3, "{n} example trajectories");
}
