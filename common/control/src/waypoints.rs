//! A leader reference read from a file: timed waypoints, interpolated with continuous
//! velocity and acceleration, validated against what the vehicles can fly.
//!
//! Files hold offsets from the leader's start pose (world axes, metres; yaw in degrees about
//! the start heading, taken literally: 0 then 350 is a 350 deg turn, not -10 deg). Two forms:
//!
//! - CSV: a header `t,x,y,z,yaw`, then one waypoint per line; `#` starts a comment.
//! - TOML: `[[waypoint]]` tables with `t`, `x`, `y`, `z` and optional `yaw` (default 0).
//!
//! The first waypoint is `t = 0` at the start pose (all zeros): the pair starts hovering
//! there, so anything else would be a step at take-over. After the last waypoint the
//! reference holds it.
//!
//! Interpolation ([`crate::spline`]), per axis (x, y, z, yaw): a clamped C2 cubic spline through the waypoints
//! (zero velocity at both ends) gives each knot a velocity and an acceleration; each segment
//! is then the quintic Hermite polynomial matching position, velocity and acceleration at its
//! two knots, with the acceleration at the first and last knot set to zero. Inside the path
//! this reproduces the cubic spline exactly (a quintic with cubic data is that cubic); at the
//! ends it blends from and to rest without the acceleration step a bare cubic would have. The
//! result passes through every waypoint and is C2: the leader's eq. (18) feed-forward
//! (velocity, acceleration, yaw rate) is continuous.
//!
//! [`WaypointPath::reference`] allocates nothing (a binary search over the knots).

use std::path::Path;

use nalgebra::Vector3;

use crate::reference::Reference;
use crate::spline::{self, Quintic};
use uam_model::params::Params;
use uam_model::G;

/// Largest speed a file may ask of the leader, m/s. The follower moves only where the beam
/// pushes it (eq. 21: v = beta F), so at speed v it lags behind a tared force of v / beta;
/// with the presets' beta = 1 m/s per N, 2 m/s is a 2 N pull, half the weight of the
/// follower's share of the beam: beyond that the grasp, not the rotors, is the limit.
pub const MAX_SPEED_M_S: f64 = 2.0;

/// Fraction of the tilt-limited acceleration a reference may use; the rest is left to the
/// feedback that corrects tracking errors and carries the beam.
pub const ACCELERATION_MARGIN: f64 = 0.5;

/// Samples per segment when the peak speed and acceleration are checked.
const CHECK_SAMPLES: usize = 64;

#[derive(Debug, thiserror::Error)]
pub enum TrajectoryError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    /// One line, naming the file and the row (CSV: the line number; TOML: the waypoint's
    /// index, 1-based).
    #[error("{path}: {row}: {message}")]
    Row {
        path: String,
        row: String,
        message: String,
    },
    #[error("{path}: {message}")]
    File { path: String, message: String },
}

/// What the leader (and the follower behind it) can fly, derived from the parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightLimits {
    pub max_speed: f64,
    /// Horizontal: the tilt limit bounds it (a thrust axis tilted by theta accelerates at
    /// g tan(theta) at constant height), times [`ACCELERATION_MARGIN`].
    pub max_horizontal_acc: f64,
    /// Vertical: the same margin of the same bound (the thrust reserve is far larger, but the
    /// follower must carry its share of the beam through it too).
    pub max_vertical_acc: f64,
    /// The follower turns at most this fast (`control.follower_max_yaw_rate`).
    pub max_yaw_rate: f64,
}

impl FlightLimits {
    pub fn from_params(p: &Params) -> FlightLimits {
        let a = ACCELERATION_MARGIN * G * p.control.max_tilt.tan();
        FlightLimits {
            max_speed: MAX_SPEED_M_S,
            max_horizontal_acc: a,
            max_vertical_acc: a,
            max_yaw_rate: p.control.follower_max_yaw_rate,
        }
    }
}

/// One waypoint: time (s), offset from the start (m), yaw offset (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waypoint {
    pub t: f64,
    pub position: [f64; 3],
    pub yaw: f64,
}

/// The interpolated path: knots and per-segment quintics for x, y, z, yaw.
#[derive(Debug, Clone, PartialEq)]
pub struct WaypointPath {
    /// Where it came from (for messages and the run's summary).
    pub source: String,
    pub waypoints: Vec<Waypoint>,
    /// Row names of the waypoints, for errors found after parsing.
    rows: Vec<String>,
    segments: Vec<[Quintic; 4]>,
}

impl WaypointPath {
    /// Reads a `.csv` or `.toml` file and validates it against `limits`.
    pub fn load(path: &Path, limits: &FlightLimits) -> Result<WaypointPath, TrajectoryError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| TrajectoryError::Io {
            path: shown.clone(),
            source,
        })?;
        let toml = path.extension().and_then(|e| e.to_str()) == Some("toml");
        let rows = if toml {
            parse_toml(&text, &shown)?
        } else {
            parse_csv(&text, &shown)?
        };
        WaypointPath::new(&shown, rows, limits)
    }

    /// [`WaypointPath::load`] with the limits of `p`, kept for the rest of the process (one
    /// path per run: the scenario that flies it stays a `Copy` value).
    pub fn load_for_run(path: &Path, p: &Params) -> Result<&'static WaypointPath, TrajectoryError> {
        let tr = WaypointPath::load(path, &FlightLimits::from_params(p))?;
        Ok(Box::leak(Box::new(tr)))
    }

    /// Validates `rows` (each with the name an error should give it) and interpolates them.
    pub fn new(
        source: &str,
        rows: Vec<(String, Waypoint)>,
        limits: &FlightLimits,
    ) -> Result<WaypointPath, TrajectoryError> {
        let err = |row: &str, message: String| TrajectoryError::Row {
            path: source.into(),
            row: row.into(),
            message,
        };
        if rows.len() < 2 {
            return Err(TrajectoryError::File {
                path: source.into(),
                message: format!("{} waypoint(s); a path needs at least two", rows.len()),
            });
        }
        for (k, (row, w)) in rows.iter().enumerate() {
            let values = [w.t, w.position[0], w.position[1], w.position[2], w.yaw];
            for (name, v) in ["t", "x", "y", "z", "yaw"].iter().zip(values) {
                if !v.is_finite() {
                    return Err(err(row, format!("{name} is not a finite number ({v})")));
                }
            }
            if k == 0 && values.iter().any(|v| *v != 0.0) {
                return Err(err(
                    row,
                    "the first waypoint must be t = 0 at the start pose (0, 0, 0, yaw 0): the \
                     pair starts hovering there"
                        .into(),
                ));
            }
            if k > 0 && w.t <= rows[k - 1].1.t {
                return Err(err(
                    row,
                    format!(
                        "t = {} s is not after the previous waypoint's t = {} s (times must \
                         increase)",
                        w.t,
                        rows[k - 1].1.t
                    ),
                ));
            }
        }
        let (names, waypoints): (Vec<String>, Vec<Waypoint>) = rows.into_iter().unzip();
        let mut segments = vec![[[0.0; 6]; 4]; waypoints.len() - 1];
        let mut work = vec![[0.0; 8]; waypoints.len()];
        spline::fill_segments(&waypoints, &mut segments, &mut work);
        let traj = WaypointPath {
            source: source.into(),
            waypoints,
            rows: names,
            segments,
        };
        traj.check(limits)?;
        Ok(traj)
    }

    /// Time of the last waypoint, s.
    pub fn end_time(&self) -> f64 {
        self.waypoints.last().map(|w| w.t).unwrap_or(0.0)
    }

    /// Offsets (position, velocity, acceleration, yaw, yaw rate) at time `t`; before the start
    /// and after the end, the end's pose at rest.
    pub fn sample(&self, t: f64) -> Reference {
        spline::sample(&self.waypoints, &self.segments, t)
    }

    /// The leader's reference: [`WaypointPath::sample`] anchored at its start pose.
    pub fn reference(&self, origin: &Vector3<f64>, yaw0: f64, t: f64) -> Reference {
        let mut r = self.sample(t);
        r.position += origin;
        r.yaw += yaw0;
        r
    }

    /// Peak speed, accelerations and yaw rate of every segment against `limits`; an error
    /// names the end row of the segment that exceeds its limit by the largest factor (a jump
    /// also strains its neighbours through the spline, but less).
    fn check(&self, limits: &FlightLimits) -> Result<(), TrajectoryError> {
        let mut worst: Option<(f64, usize, &str, f64, f64, &str)> = None;
        for (i, pair) in self.waypoints.windows(2).enumerate() {
            let (t0, t1) = (pair[0].t, pair[1].t);
            let (mut speed, mut ah, mut av, mut yr) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
            for k in 0..=CHECK_SAMPLES {
                let r = self.sample(t0 + (t1 - t0) * k as f64 / CHECK_SAMPLES as f64);
                speed = speed.max(r.velocity.norm());
                ah = ah.max(r.acceleration.xy().norm());
                av = av.max(r.acceleration.z.abs());
                yr = yr.max(r.yaw_rate.abs());
            }
            for (what, v, max, unit) in [
                ("speed", speed, limits.max_speed, "m/s"),
                (
                    "horizontal acceleration",
                    ah,
                    limits.max_horizontal_acc,
                    "m/s^2",
                ),
                (
                    "vertical acceleration",
                    av,
                    limits.max_vertical_acc,
                    "m/s^2",
                ),
                ("yaw rate", yr, limits.max_yaw_rate, "rad/s"),
            ] {
                let ratio = v / max;
                if ratio > 1.0 && worst.is_none_or(|w| ratio > w.0) {
                    worst = Some((ratio, i, what, v, max, unit));
                }
            }
        }
        let Some((_, i, what, v, max, unit)) = worst else {
            return Ok(());
        };
        let (t0, t1) = (self.waypoints[i].t, self.waypoints[i + 1].t);
        Err(TrajectoryError::Row {
            path: self.source.clone(),
            row: self.rows[i + 1].clone(),
            message: format!(
                "peak {what} {v:.2} {unit} on the way from t = {t0} s to t = {t1} s exceeds \
                 what the vehicles can fly ({max:.2} {unit}): give the move more time"
            ),
        })
    }
}

/// CSV rows with their names (`row N`, the file's line number).
fn parse_csv(text: &str, path: &str) -> Result<Vec<(String, Waypoint)>, TrajectoryError> {
    let err = |line: usize, message: String| TrajectoryError::Row {
        path: path.into(),
        row: format!("row {line}"),
        message,
    };
    let mut rows = Vec::new();
    let mut header = false;
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let body = raw.split('#').next().unwrap_or("").trim();
        if body.is_empty() {
            continue;
        }
        let cols: Vec<&str> = body.split(',').map(str::trim).collect();
        if !header {
            if cols != ["t", "x", "y", "z", "yaw"] {
                return Err(err(
                    line,
                    format!("header `{body}`: expected `t,x,y,z,yaw` (yaw in degrees)"),
                ));
            }
            header = true;
            continue;
        }
        if cols.len() != 5 {
            return Err(err(
                line,
                format!("{} columns; expected 5 (t,x,y,z,yaw)", cols.len()),
            ));
        }
        let mut v = [0.0; 5];
        for (j, (c, name)) in cols.iter().zip(["t", "x", "y", "z", "yaw"]).enumerate() {
            v[j] = c
                .parse::<f64>()
                .map_err(|_| err(line, format!("{name} `{c}` is not a number")))?;
        }
        rows.push((
            format!("row {line}"),
            Waypoint {
                t: v[0],
                position: [v[1], v[2], v[3]],
                yaw: v[4].to_radians(),
            },
        ));
    }
    if !header {
        return Err(TrajectoryError::File {
            path: path.into(),
            message: "empty: expected a header `t,x,y,z,yaw` and waypoints".into(),
        });
    }
    Ok(rows)
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct TomlFile {
    waypoint: Vec<TomlWaypoint>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct TomlWaypoint {
    t: f64,
    x: f64,
    y: f64,
    z: f64,
    /// Degrees.
    #[serde(default)]
    yaw: f64,
}

/// TOML waypoints with their names (`waypoint N`, 1-based).
fn parse_toml(text: &str, path: &str) -> Result<Vec<(String, Waypoint)>, TrajectoryError> {
    let f: TomlFile = toml::from_str(text).map_err(|e| TrajectoryError::File {
        path: path.into(),
        message: e
            .to_string()
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" "),
    })?;
    Ok(f.waypoint
        .into_iter()
        .enumerate()
        .map(|(k, w)| {
            (
                format!("waypoint {}", k + 1),
                Waypoint {
                    t: w.t,
                    position: [w.x, w.y, w.z],
                    yaw: w.yaw.to_radians(),
                },
            )
        })
        .collect())
}

#[cfg(test)]
#[path = "waypoints_tests.rs"]
mod tests;
