//! The noise model a run chooses by itself: a stochastic simulator whose trials are means of
//! replicates gets the replicate noise model (`[kriging] nugget = "replicates"`, recorded in
//! config.toml so a resume or a rerun builds the same search); anything else keeps the
//! preset's, and a model the user names is kept.

use krigopt::settings::file::FileConfig;
use krigopt::settings::nugget::NuggetMode;
use krigopt_tests::{describe, krigopt_timed, path_str, scratch_dir};
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(120);

/// The `[kriging] nugget` that `krigopt run --builtin branin ARGS` records, read back as a
/// resume reads config.toml (None: the key is absent, the preset's model).
fn recorded_nugget(tag: &str, args: &[&str]) -> Option<NuggetMode> {
    let dir = scratch_dir(tag);
    let out_dir = dir.join("run");
    let mut all = vec!["run", "--builtin", "branin", "--budget", "14", "--quiet"];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--out", path_str(&out_dir)]);
    let out = krigopt_timed(&all, &[], LIMIT);
    assert!(out.status.success(), "{}", describe(&out));
    let config = FileConfig::read(&out_dir.join("config.toml")).expect("config.toml reads");
    config.kriging.nugget
}

#[test]
fn noisy_replicates_get_the_replicate_noise_model_and_everything_else_keeps_its_own() {
    let noisy = ["--set", "noise_sd=1", "--repeats", "3"];
    assert_eq!(
        recorded_nugget("noise-replicates", &noisy),
        Some(NuggetMode::Replicates)
    );
    let named = [&noisy[..], &["--nugget", "dace"]].concat();
    assert_eq!(
        recorded_nugget("noise-named", &named),
        Some(NuggetMode::Dace)
    );
    // The single-draw default has a name of its own, to choose it with replicates.
    let jitter = [&noisy[..], &["--nugget", "jitter"]].concat();
    assert_eq!(
        recorded_nugget("noise-jitter", &jitter),
        Some(NuggetMode::Jitter)
    );
    let paper = [&noisy[..], &["--preset", "paper"]].concat();
    assert_eq!(recorded_nugget("noise-paper", &paper), None);
    assert_eq!(
        recorded_nugget("noise-single", &["--set", "noise_sd=1", "--repeats", "1"]),
        None
    );
    // A deterministic simulator's replicates are all equal: no noise to model.
    assert_eq!(recorded_nugget("noise-none", &["--repeats", "3"]), None);
}
