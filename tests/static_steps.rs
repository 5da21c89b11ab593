//! The static solver's Newton and step-control defaults are the setting the committed study
//! (`docs/study/static_steps.json`, `rkdms study static-steps --quick`) chose by its rule.

use rkdms::solver::{ArcLength, LoadStepping, NewtonParams};
use rkdms::study::static_steps as st;

#[test]
fn static_step_defaults_match_the_committed_study() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/study/static_steps.json");
    let saved = st::read(std::path::Path::new(path)).unwrap();
    let stored = saved.choice.clone().expect("the study chose a setting");
    // The rule, applied again to the saved runs, picks the stored choice.
    let again = st::reanalyse(saved).choice.unwrap();
    assert_eq!(again.setting, stored.setting);
    let c = again.setting;
    assert_eq!(NewtonParams::default().max_contraction, c.max_contraction);
    let l = LoadStepping::default();
    assert_eq!((l.growth, l.easy_iterations), (c.growth, c.easy_iterations));
    let a = ArcLength::default();
    assert_eq!((a.growth, a.easy_iterations), (c.growth, c.easy_iterations));
    assert_eq!(c.initial_factor, 1.0);
    // Acceptance of issue 14 item 2: on the paper's cases, within 10 % of the best per-case setting.
    assert!(
        again.worst_ratio_paper <= st::ACCEPT_RATIO,
        "worst ratio on the paper's cases {}",
        again.worst_ratio_paper
    );
}

/// The safeguard of the rule: the contraction test off lets load stepping jump over the truss's
/// limit point; the test at 1.0 stops it there.
#[test]
fn truss_limit_point_check_tells_the_contraction_test_apart() {
    let s = |max_contraction| st::Setting {
        max_contraction,
        ..st::BEFORE
    };
    assert!(st::stops_at_limit_point(&s(Some(1.0))));
    assert!(!st::stops_at_limit_point(&s(None)));
}
