//! The novelty score and its calibration, against values worked out by hand.

use touchstone_models::artifact::Novelty;

#[test]
fn energy_is_minus_log_sum_exp_and_stays_finite_for_large_logits() {
    assert!((Novelty::energy(&[0.0, 0.0]) - -(2f32.ln())).abs() < 1e-7);
    // −log(e³ + e¹ + e⁰) = −3.16984602...
    assert!((Novelty::energy(&[3.0, 1.0, 0.0]) - -3.169_846).abs() < 1e-5);
    // A naive Σ exp would overflow: the largest logit is taken out first.
    assert!((Novelty::energy(&[1000.0, 0.0]) - -1000.0).abs() < 1e-3);
    // Less confident logits (smaller, flatter) score higher: more novel.
    assert!(Novelty::energy(&[0.1, 0.0, 0.05]) > Novelty::energy(&[6.0, -2.0, -3.0]));
}

#[test]
fn the_threshold_lets_through_at_most_the_asked_share_of_the_calibration_scores() {
    let scores: Vec<f32> = (1..=20).rev().map(|v| v as f32).collect();
    let n = Novelty::calibrate(scores.clone(), 0.05).unwrap();
    // ⌈0.95 · 20⌉ = 19th smallest: one score of twenty (5 %) is above it.
    assert_eq!(n.threshold, 19.0);
    assert_eq!(scores.iter().filter(|&&s| s > n.threshold).count(), 1);
    assert_eq!((n.calibration_samples, n.score.as_str(), n.false_alarm_rate), (20, "energy", 0.05));
    // Six scores: ⌈5.7⌉ = 6th smallest, the largest: none above.
    assert_eq!(Novelty::calibrate(vec![0.5, 0.1, 0.3, 0.2, 0.6, 0.4], 0.05).unwrap().threshold, 0.6);
    // A rate of 0.25 over eight: the 6th smallest, two above.
    assert_eq!(Novelty::calibrate((0..8).map(|v| v as f32).collect(), 0.25).unwrap().threshold, 5.0);
    assert!(Novelty::calibrate(Vec::new(), 0.05).is_none());
    assert!(Novelty::calibrate(vec![1.0, f32::NAN], 0.05).is_none());
}
