//! Residual oscillation: per UAM, the peak-to-peak of position, integrated reference,
//! attitude and rotor speeds over the last 2 s of each hold segment of a scenario (where the
//! leader's reference is constant). A formation RMS cannot see a bounded limit cycle; this
//! can: a loop that settles to rest has near-zero peak-to-peaks here.

use serde::Serialize;

use uam_control::scenario::Scenario;

/// Longest hold segments tracked.
pub const MAX_HOLDS: usize = 8;
/// The tail of each hold that is judged, s.
pub const WINDOW_S: f64 = 2.0;

/// Channels per UAM: x, y, z, x_ref, y_ref, z_ref, roll, pitch, yaw, rotor 1..4.
const CH: usize = 13;

/// Peak-to-peaks of one UAM over one window.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Oscillation {
    /// Largest over x, y, z, m.
    pub position_m: f64,
    /// The controller's reference (the follower's integrated one), largest over x, y, z, m.
    pub reference_m: f64,
    /// Largest over roll, pitch, yaw, degrees.
    pub attitude_deg: f64,
    /// Largest over the rotors, % of that rotor's mean speed in the window.
    pub rotor_pct: f64,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct HoldOscillation {
    pub from_s: f64,
    pub to_s: f64,
    pub leader: Oscillation,
    pub follower: Oscillation,
}

/// Running minima, maxima and rotor sums per window (fixed size: no allocation per tick).
#[derive(Debug, Clone)]
pub struct Residual {
    windows: [(f64, f64); MAX_HOLDS],
    count: usize,
    lo: [[[f64; CH]; 2]; MAX_HOLDS],
    hi: [[[f64; CH]; 2]; MAX_HOLDS],
    rotor_sum: [[[f64; 4]; 2]; MAX_HOLDS],
    samples: [u64; MAX_HOLDS],
}

impl Residual {
    pub fn new(scenario: &Scenario) -> Residual {
        let d = scenario.script_time(scenario.duration_s);
        let mut windows = [(0.0, 0.0); MAX_HOLDS];
        let mut count = 0;
        for &(a, b) in scenario.kind.holds() {
            let b = b.min(d);
            if b - a >= WINDOW_S && count < MAX_HOLDS {
                windows[count] = (b - WINDOW_S, b);
                count += 1;
            }
        }
        Residual {
            windows,
            count,
            lo: [[[f64::INFINITY; CH]; 2]; MAX_HOLDS],
            hi: [[[f64::NEG_INFINITY; CH]; 2]; MAX_HOLDS],
            rotor_sum: [[[0.0; 4]; 2]; MAX_HOLDS],
            samples: [0; MAX_HOLDS],
        }
    }

    /// One tick: per UAM `[x, y, z, xr, yr, zr, roll, pitch, yaw, w1..w4]`.
    pub fn update(&mut self, t: f64, ch: &[[f64; CH]; 2]) {
        for k in 0..self.count {
            let (a, b) = self.windows[k];
            // Half-open [a, b) on the tick grid, with a little slack for rounding.
            if t >= a - 1e-9 && t < b - 1e-9 {
                for i in 0..2 {
                    for c in 0..CH {
                        self.lo[k][i][c] = self.lo[k][i][c].min(ch[i][c]);
                        self.hi[k][i][c] = self.hi[k][i][c].max(ch[i][c]);
                    }
                    for r in 0..4 {
                        self.rotor_sum[k][i][r] += ch[i][9 + r];
                    }
                }
                self.samples[k] += 1;
            }
        }
    }

    /// The windows that were seen whole.
    pub fn report(&self) -> Vec<HoldOscillation> {
        let mut out = Vec::new();
        for k in 0..self.count {
            let n = self.samples[k];
            if n == 0 {
                continue;
            }
            let osc = |i: usize| {
                let p2p = |c: usize| self.hi[k][i][c] - self.lo[k][i][c];
                let mut o = Oscillation::default();
                for c in 0..3 {
                    o.position_m = o.position_m.max(p2p(c));
                    o.reference_m = o.reference_m.max(p2p(3 + c));
                    o.attitude_deg = o.attitude_deg.max(p2p(6 + c).to_degrees());
                }
                for r in 0..4 {
                    let mean = self.rotor_sum[k][i][r] / n as f64;
                    if mean > 0.0 {
                        o.rotor_pct = o.rotor_pct.max(100.0 * p2p(9 + r) / mean);
                    }
                }
                o
            };
            out.push(HoldOscillation {
                from_s: self.windows[k].0,
                to_s: self.windows[k].1,
                leader: osc(0),
                follower: osc(1),
            });
        }
        out
    }
}
