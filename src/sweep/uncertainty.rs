//! The uncertainty file of `uam sweep`: which parameters vary and how, sampled per run from a
//! seeded generator (run k draws from stream k, so a run's parameters depend on neither the
//! shard nor the number of threads).
//!
//! ```toml
//! seed = 1                                  # the sampler's seed (default 0)
//! [vary]
//! uav.mass = { uniform = [0.9, 1.1] }       # kg, uniform in the range
//! object.grasp_stiffness_linear = { scale = [0.2, 5.0] }  # x nominal, log-uniform
//! arm.links.mass = { scale = [0.8, 1.2] }   # every link, each drawn on its own
//! sensors.seed = "per_run"                  # a fresh sensor-noise seed per run
//! ```

use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Uniform};

use uam_model::params::Params;

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Dist {
    /// The value itself, uniform in [lo, hi].
    Uniform(f64, f64),
    /// A factor on the nominal value, log-uniform in [lo, hi] (x0.2..x5 is symmetric about 1).
    Scale(f64, f64),
}

/// One varied scalar (or a whole float array under one factor, e.g. `uav.inertia`).
#[derive(Debug, Clone, PartialEq)]
pub struct Factor {
    /// Where it sits in the parameters: `uav.mass`, `arm.links[1].mass`.
    pub path: String,
    pub dist: Dist,
}

impl Factor {
    /// The sweep.csv column: the path, with `:scale` when the column holds the factor.
    pub fn column(&self) -> String {
        match self.dist {
            Dist::Uniform(..) => self.path.clone(),
            Dist::Scale(..) => format!("{}:scale", self.path),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Uncertainty {
    pub seed: u64,
    pub factors: Vec<Factor>,
    /// `sensors.seed = "per_run"`: each run gets its own sensor-noise seed.
    pub sensor_seed_per_run: bool,
}

/// What run k draws: one value per factor, and its sensor seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub values: Vec<f64>,
    pub sensors_seed: u64,
}

impl Uncertainty {
    pub fn load(path: &std::path::Path, base: &Params) -> Result<Uncertainty, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Uncertainty::parse(&text, &path.display().to_string(), base)
    }

    /// Parses and checks the file against the parameters it will vary: every error is one
    /// line naming the field.
    pub fn parse(text: &str, origin: &str, base: &Params) -> Result<Uncertainty, String> {
        let e = |m: String| format!("{origin}: {m}");
        let top: toml::Table = toml::from_str(text).map_err(|x| {
            e(x.to_string()
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" "))
        })?;
        let mut u = Uncertainty {
            seed: 0,
            factors: vec![],
            sensor_seed_per_run: false,
        };
        for (k, v) in &top {
            match (k.as_str(), v) {
                ("seed", toml::Value::Integer(s)) if *s >= 0 => u.seed = *s as u64,
                ("seed", _) => return Err(e("seed: must be a non-negative integer".into())),
                ("vary", toml::Value::Table(_)) => {}
                ("vary", _) => return Err(e("vary: must be a table".into())),
                (other, _) => {
                    return Err(e(format!(
                        "unknown key `{other}` (expected `seed` or `vary`)"
                    )))
                }
            }
        }
        let Some(toml::Value::Table(vary)) = top.get("vary") else {
            return Err(e("vary: no parameter varies (add a [vary] table)".into()));
        };
        let nominal = toml::Value::Table(
            toml::Table::try_from(base).map_err(|x| e(format!("parameters: {x}")))?,
        );
        let mut leaves = vec![];
        flatten(vary, "", &mut leaves);
        for (path, v) in leaves {
            if path == "sensors.seed" {
                match v.as_str() {
                    Some("per_run") => u.sensor_seed_per_run = true,
                    _ => return Err(e("sensors.seed: expected \"per_run\"".into())),
                }
                continue;
            }
            let dist = dist(&path, v).map_err(e)?;
            for concrete in expand(&nominal, &path, matches!(dist, Dist::Scale(..))).map_err(e)? {
                u.factors.push(Factor {
                    path: concrete,
                    dist,
                });
            }
        }
        // The columns' order is the paths' (whatever order the file gave them in).
        u.factors.sort_by(|a, b| a.path.cmp(&b.path));
        if u.factors.is_empty() && !u.sensor_seed_per_run {
            return Err(e("vary: no parameter varies".into()));
        }
        // Each range's ends must give valid parameters on their own (a mass range reaching
        // zero is an error now, not a failed run later).
        for (i, f) in u.factors.iter().enumerate() {
            let (lo, hi) = match f.dist {
                Dist::Uniform(a, b) | Dist::Scale(a, b) => (a, b),
            };
            for end in [lo, hi] {
                let mut values: Vec<f64> = u.factors.iter().map(neutral).collect();
                values[i] = end;
                apply(base, &u.factors, &values, None)
                    .map_err(|m| e(format!("{}: {end} gives invalid parameters: {m}", f.path)))?;
            }
        }
        Ok(u)
    }

    /// Run `run`'s draw: stream `run` of the sampler, one uniform number per factor.
    pub fn sample(&self, run: u64, base_sensor_seed: u64) -> Sample {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(run);
        let unit = Uniform::new(0.0, 1.0).expect("unit interval");
        let values = self
            .factors
            .iter()
            .map(|f| {
                let u: f64 = unit.sample(&mut rng);
                match f.dist {
                    Dist::Uniform(a, b) => a + (b - a) * u,
                    Dist::Scale(a, b) => a * (b / a).powf(u),
                }
            })
            .collect();
        let sensors_seed = if self.sensor_seed_per_run {
            splitmix64(self.seed ^ splitmix64(run))
        } else {
            base_sensor_seed
        };
        Sample {
            values,
            sensors_seed,
        }
    }
}

/// The value that leaves a factor's parameter nominal-ish (for checking one range at a time).
fn neutral(f: &Factor) -> f64 {
    match f.dist {
        Dist::Uniform(a, b) => 0.5 * (a + b),
        Dist::Scale(..) => 1.0,
    }
}

fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Leaves of the `[vary]` table as (dotted path, value): a table holding a value (`{ uniform =
/// [..] }`) or any non-table value (rejected later if it is not a distribution).
fn flatten<'a>(t: &'a toml::Table, prefix: &str, out: &mut Vec<(String, &'a toml::Value)>) {
    for (k, v) in t {
        let path = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            // A table of arrays is a distribution (`{ uniform = [..] }`); any other table is a
            // level of the path.
            toml::Value::Table(inner) if !inner.values().all(toml::Value::is_array) => {
                flatten(inner, &path, out)
            }
            _ => out.push((path, v)),
        }
    }
}

fn dist(path: &str, v: &toml::Value) -> Result<Dist, String> {
    let toml::Value::Table(t) = v else {
        return Err(format!(
            "{path}: expected {{ uniform = [lo, hi] }} or {{ scale = [lo, hi] }}"
        ));
    };
    if t.len() != 1 {
        return Err(format!(
            "{path}: give exactly one of `uniform` or `scale`, found {}",
            t.keys().cloned().collect::<Vec<_>>().join(", ")
        ));
    }
    let (kind, range) = t.iter().next().expect("one entry");
    if kind != "uniform" && kind != "scale" {
        return Err(format!(
            "{path}: unknown distribution `{kind}` (expected `uniform` or `scale`)"
        ));
    }
    let pair = range.as_array().and_then(|a| {
        let n: Vec<f64> = a
            .iter()
            .filter_map(|x| x.as_float().or_else(|| x.as_integer().map(|i| i as f64)))
            .collect();
        (a.len() == 2 && n.len() == 2).then(|| (n[0], n[1]))
    });
    let Some((lo, hi)) = pair else {
        return Err(format!("{path}.{kind}: expected [lo, hi], two numbers"));
    };
    if !(lo.is_finite() && hi.is_finite()) || lo >= hi {
        return Err(format!(
            "{path}.{kind}: empty range [{lo}, {hi}] (need lo < hi)"
        ));
    }
    match kind.as_str() {
        "uniform" => Ok(Dist::Uniform(lo, hi)),
        "scale" if lo > 0.0 => Ok(Dist::Scale(lo, hi)),
        _ => Err(format!(
            "{path}.scale: factors must be positive, got [{lo}, {hi}]"
        )),
    }
}

/// The concrete parameter paths behind `path`: an array of tables on the way (`arm.links`)
/// expands to one path per element; the end must be a real number (or, under `scale`, an
/// array of them).
fn expand(nominal: &toml::Value, path: &str, scale: bool) -> Result<Vec<String>, String> {
    fn walk(
        v: &toml::Value,
        rest: &[&str],
        done: String,
        scale: bool,
        full: &str,
        out: &mut Vec<String>,
    ) -> Result<(), String> {
        match (v, rest.first()) {
            (toml::Value::Table(t), Some(k)) => match t.get(*k) {
                Some(next) => {
                    let d = if done.is_empty() {
                        k.to_string()
                    } else {
                        format!("{done}.{k}")
                    };
                    walk(next, &rest[1..], d, scale, full, out)
                }
                None => Err(format!(
                    "{full}: unknown parameter (no `{k}` in {})",
                    if done.is_empty() {
                        "the parameters"
                    } else {
                        &done
                    }
                )),
            },
            (toml::Value::Array(a), Some(_)) if a.iter().all(|x| x.is_table()) => {
                for (i, x) in a.iter().enumerate() {
                    walk(x, rest, format!("{done}[{i}]"), scale, full, out)?;
                }
                Ok(())
            }
            (toml::Value::Float(_), None) => {
                out.push(done);
                Ok(())
            }
            (toml::Value::Array(a), None) if scale && a.iter().all(|x| x.is_float()) => {
                out.push(done);
                Ok(())
            }
            _ => Err(format!(
                "{full}: not a real-valued parameter{}",
                if scale { "" } else { " (arrays take `scale`)" }
            )),
        }
    }
    let parts: Vec<&str> = path.split('.').collect();
    let mut out = vec![];
    walk(nominal, &parts, String::new(), scale, path, &mut out)?;
    Ok(out)
}

/// Sets one concrete path (`arm.links[1].mass`) in a parameters table.
fn set(root: &mut toml::Value, path: &str, f: &dyn Fn(f64) -> f64) {
    let mut v = root;
    for seg in path.split('.') {
        let (key, index) = match seg.split_once('[') {
            Some((k, i)) => (k, i.trim_end_matches(']').parse::<usize>().ok()),
            None => (seg, None),
        };
        v = &mut v[key];
        if let Some(i) = index {
            v = &mut v[i];
        }
    }
    match v {
        toml::Value::Float(x) => *x = f(*x),
        toml::Value::Array(a) => {
            for x in a {
                if let toml::Value::Float(y) = x {
                    *y = f(*y);
                }
            }
        }
        _ => {}
    }
}

/// The parameters of one run: `values` (one per factor: the value, or the factor on the
/// nominal) laid over `base`, and the sensor seed; validated (errors name the field).
pub fn apply(
    base: &Params,
    factors: &[Factor],
    values: &[f64],
    sensors_seed: Option<u64>,
) -> Result<Params, String> {
    let mut t = toml::Value::Table(toml::Table::try_from(base).map_err(|e| e.to_string())?);
    for (f, &x) in factors.iter().zip(values) {
        match f.dist {
            Dist::Uniform(..) => set(&mut t, &f.path, &|_| x),
            Dist::Scale(..) => set(&mut t, &f.path, &|v| v * x),
        }
    }
    let text = toml::to_string(&t).map_err(|e| e.to_string())?;
    let mut p = Params::overlay(base.clone(), &text, "sweep").map_err(|e| e.to_string())?;
    if let Some(s) = sensors_seed {
        p.sensors.seed = s;
    }
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Uncertainty, String> {
        Uncertainty::parse(text, "u.toml", &Params::paper())
    }

    #[test]
    fn links_expand_and_samples_stay_in_range() {
        let u = parse(
            "seed = 3\n[vary]\nuav.mass = { uniform = [0.9, 1.1] }\narm.links.mass = { scale = [0.8, 1.2] }\nuav.inertia = { scale = [0.9, 1.1] }\nsensors.seed = \"per_run\"\n",
        )
        .unwrap();
        let cols: Vec<String> = u.factors.iter().map(Factor::column).collect();
        assert_eq!(
            cols,
            [
                "arm.links[0].mass:scale",
                "arm.links[1].mass:scale",
                "uav.inertia:scale",
                "uav.mass"
            ]
        );
        for run in 0..100 {
            let s = u.sample(run, 0);
            assert!((0.8..=1.2).contains(&s.values[0]));
            assert!((0.9..=1.1).contains(&s.values[3]));
            let p = apply(
                &Params::paper(),
                &u.factors,
                &s.values,
                Some(s.sensors_seed),
            )
            .unwrap();
            assert_eq!(p.uav.mass, s.values[3]);
            let m0 = Params::paper().arm.links[1].mass;
            assert!((p.arm.links[1].mass - m0 * s.values[1]).abs() < 1e-15);
        }
        assert_eq!(u.sample(7, 0), u.sample(7, 0));
        assert_ne!(u.sample(7, 0).sensors_seed, u.sample(8, 0).sensors_seed);
    }

    #[test]
    fn bad_files_are_one_line_errors_naming_the_field() {
        let e = parse("[vary]\nuav.mas = { uniform = [0.9, 1.1] }\n").unwrap_err();
        assert_eq!(e, "u.toml: uav.mas: unknown parameter (no `mas` in uav)");
        let e = parse("[vary]\nuav.mass = { uniform = [1.1, 1.1] }\n").unwrap_err();
        assert_eq!(
            e,
            "u.toml: uav.mass.uniform: empty range [1.1, 1.1] (need lo < hi)"
        );
        let e = parse("[vary]\nuav.mass = { normal = [1.0, 0.1] }\n").unwrap_err();
        assert!(e.contains("uav.mass: unknown distribution `normal`"), "{e}");
        let e = parse("runs = 3\n[vary]\nuav.mass = { uniform = [0.9, 1.1] }\n").unwrap_err();
        assert!(e.contains("unknown key `runs`"), "{e}");
        let e = parse("[vary]\ntiming.stale_periods = { uniform = [1, 9] }\n").unwrap_err();
        assert!(
            e.contains("timing.stale_periods: not a real-valued parameter"),
            "{e}"
        );
        let e = parse("[vary]\nuav.mass = { uniform = [-1.0, 1.0] }\n").unwrap_err();
        assert!(
            e.starts_with("u.toml: uav.mass: -1 gives invalid parameters: uav.mass"),
            "{e}"
        );
        assert!(!e.contains('\n'));
    }
}
