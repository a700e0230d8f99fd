//! The result tables committed in README.md, docs/RESULTS.md and docs/MODEL.md are exactly
//! what the code produces: `uam study all` runs every variant, `uam study docs --check` compares its tables
//! with the committed blocks and names each one that differs.

use crate::support::{check, out_dir, uam};

#[test]
fn committed_result_tables_equal_what_study_all_produces() {
    let out = out_dir("study-docs");
    let dir = out.join("study");
    check(
        &uam(&["study", "all", "--no-plot", "--out", dir.to_str().unwrap()]),
        "uam study all",
    );
    for t in [
        "readme",
        "study1",
        "study2",
        "study3",
        "claims",
        "closed_loop",
        "delay",
    ] {
        assert!(dir.join("tables").join(format!("{t}.md")).exists(), "{t}");
    }
    check(
        &uam(&[
            "study",
            "docs",
            dir.to_str().unwrap(),
            "--root",
            env!("CARGO_MANIFEST_DIR"),
            "--check",
        ]),
        "the committed tables against uam study all's (run `uam study docs DIR` and commit)",
    );
}
