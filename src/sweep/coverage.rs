//! What a directory's rows cover of the sweep they belong to. A merge is complete only when it
//! holds every run `0..runs` the sweep declares: a shard left out would otherwise shrink the
//! sample silently and the success rate would be over fewer runs than the sweep was.

use serde_json::{json, Value};

/// The runs of a sweep that a directory lacks, and the shards (of the shards' common N) they
/// belong to.
#[derive(Debug, Clone, PartialEq)]
pub struct Missing {
    pub declared: u64,
    pub runs: Vec<u64>,
    pub shards: Vec<(u64, u64)>,
}

/// A directory's place in its sweep: the shard it ran (`None`: all runs, or a merge) and,
/// for a partial merge, what it lacks.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Coverage {
    pub shard: Option<(u64, u64)>,
    pub missing: Option<Missing>,
}

/// The runs of `0..declared` not in `present` (sorted), or `None` when none is missing.
/// `shards` is every merged directory's shard: when they agree on N, the missing runs are
/// also named by the shards K/N that hold them.
pub fn missing(declared: u64, present: &[u64], shards: &[Option<(u64, u64)>]) -> Option<Missing> {
    let mut have = present.to_vec();
    have.sort_unstable();
    have.dedup();
    let runs: Vec<u64> = (0..declared)
        .filter(|r| have.binary_search(r).is_err())
        .collect();
    if runs.is_empty() {
        return None;
    }
    let n = shards.first().copied().flatten().map(|(_, n)| n);
    let common = n.filter(|&n| shards.iter().all(|s| s.map(|(_, m)| m) == Some(n)));
    let mut ks: Vec<(u64, u64)> = match common {
        Some(n) => runs.iter().map(|r| (r % n + 1, n)).collect(),
        None => vec![],
    };
    ks.sort_unstable();
    ks.dedup();
    Some(Missing {
        declared,
        runs,
        shards: ks,
    })
}

/// Up to a dozen items in full, else the first ten, `...` and the last.
fn list<T: ToString>(items: &[T]) -> String {
    let s: Vec<String> = items.iter().map(T::to_string).collect();
    if s.len() <= 12 {
        return s.join(", ");
    }
    format!("{}, ..., {}", s[..10].join(", "), s[s.len() - 1])
}

impl Missing {
    /// e.g. `10 of 40 runs missing: shard 4/4 (runs 3, 7, ..., 39)`.
    pub fn describe(&self) -> String {
        let runs = format!(
            "run{} {}",
            if self.runs.len() == 1 { "" } else { "s" },
            list(&self.runs)
        );
        let what = match self.shards.len() {
            0 => runs,
            k => {
                let names: Vec<String> = self
                    .shards
                    .iter()
                    .map(|(k, n)| format!("{k}/{n}"))
                    .collect();
                format!(
                    "shard{} {} ({runs})",
                    if k == 1 { "" } else { "s" },
                    list(&names)
                )
            }
        };
        format!(
            "{} of {} runs missing: {what}",
            self.runs.len(),
            self.declared
        )
    }
}

impl Coverage {
    /// sweep.json's `shard`, `partial` and `missing`.
    pub fn json(&self) -> [(&'static str, Value); 3] {
        [
            ("shard", json!(self.shard.map(|(k, n)| format!("{k}/{n}")))),
            ("partial", json!(self.missing.is_some())),
            (
                "missing",
                match &self.missing {
                    None => Value::Null,
                    Some(m) => json!({
                        "runs": m.runs,
                        "shards": m.shards.iter().map(|(k, n)| format!("{k}/{n}")).collect::<Vec<_>>(),
                    }),
                },
            ),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_shard_is_named_with_its_runs() {
        let present: Vec<u64> = (0..40).filter(|r| r % 4 != 3).collect();
        let shards = [Some((1, 4)), Some((2, 4)), Some((3, 4))];
        let m = missing(40, &present, &shards).unwrap();
        assert_eq!(m.runs, (3..40).step_by(4).collect::<Vec<u64>>());
        assert_eq!(m.shards, vec![(4, 4)]);
        assert_eq!(
            m.describe(),
            "10 of 40 runs missing: shard 4/4 (runs 3, 7, 11, 15, 19, 23, 27, 31, 35, 39)"
        );
        assert!(missing(40, &(0..40).collect::<Vec<_>>(), &shards).is_none());
    }

    #[test]
    fn without_a_common_n_only_runs_are_named() {
        let m = missing(30, &(0..29).collect::<Vec<_>>(), &[Some((1, 2)), None]).unwrap();
        assert_eq!(m.shards, vec![]);
        assert_eq!(m.describe(), "1 of 30 runs missing: run 29");
        let long = missing(100, &[0], &[None]).unwrap();
        assert_eq!(
            long.describe(),
            "99 of 100 runs missing: runs 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, ..., 99"
        );
    }

    #[test]
    fn coverage_json_marks_a_partial_merge() {
        let c = Coverage {
            shard: None,
            missing: missing(4, &[0, 2], &[Some((1, 2))]),
        };
        let j = c.json();
        assert_eq!(j[1], ("partial", json!(true)));
        assert_eq!(j[2].1["shards"], json!(["2/2"]));
        assert_eq!(j[2].1["runs"], json!([1, 3]));
        assert_eq!(Coverage::default().json()[1], ("partial", json!(false)));
    }
}
