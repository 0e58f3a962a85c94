//! Classification and regression metrics with the report's stable field names.

use serde::{Deserialize, Serialize};

/// One class's scores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassScore {
    /// The class's name.
    pub class: String,
    /// Recall of this class: the fraction of its samples predicted correctly.
    pub accuracy: f64,
    /// Of the samples predicted as this class, the fraction that are.
    pub precision: f64,
    /// Harmonic mean of precision and recall.
    pub f1: f64,
    /// Test samples of this class.
    pub support: usize,
}

/// A classifier's scores on a test set (the report's field names).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassificationMetrics {
    /// Fraction of samples predicted correctly.
    pub accuracy: f64,
    /// Accuracy of the worst class (among classes with samples).
    pub acc_min: f64,
    /// The worst class's name.
    pub acc_min_class: String,
    /// F1 averaged over the classes, unweighted.
    pub macro_f1: f64,
    /// Each class's scores, in class order.
    pub per_class: Vec<ClassScore>,
    /// `confusion[true][predicted]` counts.
    pub confusion: Vec<Vec<usize>>,
    /// Row-normalised confusion, in percent.
    pub confusion_pct: Vec<Vec<f64>>,
    /// Test samples.
    pub n_samples: usize,
}

/// Scores of the predictions `pred` against `truth` (class indices into `class_names`).
pub fn classification(truth: &[usize], pred: &[usize], class_names: &[String]) -> ClassificationMetrics {
    assert_eq!(truth.len(), pred.len(), "one prediction per sample");
    let k = class_names.len();
    let mut confusion = vec![vec![0usize; k]; k];
    for (&t, &p) in truth.iter().zip(pred) {
        confusion[t][p] += 1;
    }
    let correct: usize = (0..k).map(|c| confusion[c][c]).sum();
    let n = truth.len();
    let mut per_class = Vec::with_capacity(k);
    for c in 0..k {
        let support: usize = confusion[c].iter().sum();
        let predicted: usize = (0..k).map(|r| confusion[r][c]).sum();
        let tp = confusion[c][c] as f64;
        let recall = if support > 0 { tp / support as f64 } else { f64::NAN };
        let precision = if predicted > 0 { tp / predicted as f64 } else { 0.0 };
        let f1 = if support == 0 {
            f64::NAN
        } else if precision + recall > 0.0 {
            2.0 * precision * recall / (precision + recall)
        } else {
            0.0
        };
        per_class.push(ClassScore { class: class_names[c].clone(), accuracy: recall, precision, f1, support });
    }
    let present: Vec<&ClassScore> = per_class.iter().filter(|c| c.support > 0).collect();
    let (acc_min, acc_min_class) =
        present.iter().min_by(|a, b| a.accuracy.total_cmp(&b.accuracy)).map(|c| (c.accuracy, c.class.clone())).unwrap_or((f64::NAN, String::new()));
    let macro_f1 = present.iter().map(|c| c.f1).sum::<f64>() / present.len().max(1) as f64;
    let confusion_pct = confusion
        .iter()
        .map(|row| {
            let s: usize = row.iter().sum();
            row.iter().map(|&v| if s > 0 { 100.0 * v as f64 / s as f64 } else { 0.0 }).collect()
        })
        .collect();
    // Classes absent from the evaluated set have no recall; report 0 rather than NaN in JSON.
    for c in &mut per_class {
        if c.support == 0 {
            c.accuracy = 0.0;
            c.f1 = 0.0;
        }
    }
    ClassificationMetrics {
        accuracy: if n > 0 { correct as f64 / n as f64 } else { 0.0 },
        acc_min,
        acc_min_class,
        macro_f1,
        per_class,
        confusion,
        confusion_pct,
        n_samples: n,
    }
}

/// A regressor's scores on a test set (the report's field names).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegressionMetrics {
    /// Mean absolute error, in the target's units.
    pub mae: f64,
    /// Mean absolute percentage error, in percent (samples with a zero target are skipped).
    pub mape: f64,
    /// Root mean squared error, in the target's units.
    pub rmse: f64,
    /// Test samples.
    pub n_samples: usize,
}

/// MAE, MAPE and RMSE of (true, predicted) pairs.
pub fn regression(pairs: &[(f64, f64)]) -> RegressionMetrics {
    let n = pairs.len().max(1) as f64;
    let mut abs = 0.0;
    let mut sq = 0.0;
    let mut pct = 0.0;
    let mut npct = 0usize;
    for &(t, p) in pairs {
        let e = p - t;
        abs += e.abs();
        sq += e * e;
        if t != 0.0 {
            pct += (e / t).abs();
            npct += 1;
        }
    }
    RegressionMetrics { mae: abs / n, mape: 100.0 * pct / npct.max(1) as f64, rmse: (sq / n).sqrt(), n_samples: pairs.len() }
}

/// Mean and sample standard deviation.
/// One label of a multi-label task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LabelScore {
    /// The label's name.
    pub label: String,
    /// Area under the ROC curve; `null` when the test set lacks positives or negatives.
    pub auc: Option<f64>,
    /// F1 at probability 0.5.
    pub f1: f64,
    /// Samples carrying the label.
    pub support: usize,
}

/// Multi-label scores: `auc` (AUC-ROC averaged over the labels that have both positives and
/// negatives) is the headline figure, as in the thesis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MultiLabelMetrics {
    /// AUC-ROC averaged over the labels that have both positives and negatives.
    pub auc: f64,
    /// Every label predicted exactly (at 0.5).
    pub subset_accuracy: f64,
    /// 1 - Hamming loss: the fraction of (sample, label) decisions that are right.
    pub label_accuracy: f64,
    /// F1 over every (sample, label) decision.
    pub micro_f1: f64,
    /// Each label's scores, in label order.
    pub per_label: Vec<LabelScore>,
    /// Test samples.
    pub n_samples: usize,
}

/// AUC-ROC of `scores` against 0/1 `truth` (Mann-Whitney: the probability that a random
/// positive outranks a random negative, ties counting one half); `None` without both classes.
pub fn roc_auc(scores: &[f64], truth: &[bool]) -> Option<f64> {
    let pos = truth.iter().filter(|&&t| t).count();
    let neg = truth.len() - pos;
    if pos == 0 || neg == 0 {
        return None;
    }
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| scores[a].total_cmp(&scores[b]));
    // Average ranks (1-based) over ties.
    let mut rank_sum_pos = 0.0;
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && scores[order[j + 1]] == scores[order[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        rank_sum_pos += order[i..=j].iter().filter(|&&k| truth[k]).count() as f64 * avg;
        i = j + 1;
    }
    let (p, n) = (pos as f64, neg as f64);
    Some((rank_sum_pos - p * (p + 1.0) / 2.0) / (p * n))
}

/// Scores of probabilities `probs[sample][label]` against label sets `truth[sample]`.
pub fn multilabel(truth: &[Vec<usize>], probs: &[Vec<f32>], label_names: &[String]) -> MultiLabelMetrics {
    assert_eq!(truth.len(), probs.len(), "one prediction per sample");
    let (n, k) = (truth.len(), label_names.len());
    let has = |i: usize, l: usize| truth[i].contains(&l);
    let mut per_label = Vec::with_capacity(k);
    let (mut tp_all, mut fp_all, mut fn_all, mut right) = (0usize, 0usize, 0usize, 0usize);
    for (l, name) in label_names.iter().enumerate() {
        let t: Vec<bool> = (0..n).map(|i| has(i, l)).collect();
        let s: Vec<f64> = probs.iter().map(|p| p[l] as f64).collect();
        let (mut tp, mut fp, mut fnn) = (0usize, 0usize, 0usize);
        for i in 0..n {
            match (s[i] >= 0.5, t[i]) {
                (true, true) => tp += 1,
                (true, false) => fp += 1,
                (false, true) => fnn += 1,
                (false, false) => {}
            }
        }
        right += n - fp - fnn;
        tp_all += tp;
        fp_all += fp;
        fn_all += fnn;
        let f1 = if tp == 0 { 0.0 } else { 2.0 * tp as f64 / (2 * tp + fp + fnn) as f64 };
        per_label.push(LabelScore { label: name.clone(), auc: roc_auc(&s, &t), f1, support: t.iter().filter(|&&b| b).count() });
    }
    let aucs: Vec<f64> = per_label.iter().filter_map(|p| p.auc).collect();
    let exact = (0..n).filter(|&i| (0..k).all(|l| (probs[i][l] >= 0.5) == has(i, l))).count();
    MultiLabelMetrics {
        auc: if aucs.is_empty() { f64::NAN } else { aucs.iter().sum::<f64>() / aucs.len() as f64 },
        subset_accuracy: exact as f64 / n.max(1) as f64,
        label_accuracy: right as f64 / (n * k).max(1) as f64,
        micro_f1: if tp_all == 0 { 0.0 } else { 2.0 * tp_all as f64 / (2 * tp_all + fp_all + fn_all) as f64 },
        per_label,
        n_samples: n,
    }
}

/// Mean and sample standard deviation of `xs` (NaN for none, SD 0 for one value).
pub fn mean_sd(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    if xs.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = xs.iter().sum::<f64>() / n;
    let sd = if xs.len() > 1 { (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() } else { 0.0 };
    (m, sd)
}

/// Median and 99th percentile (nearest rank) of latencies.
pub fn median_p99(xs: &mut [f64]) -> (f64, f64) {
    if xs.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    xs.sort_by(|a, b| a.total_cmp(b));
    let n = xs.len();
    let median = if n % 2 == 1 { xs[n / 2] } else { 0.5 * (xs[n / 2 - 1] + xs[n / 2]) };
    let rank = ((0.99 * n as f64).ceil() as usize).clamp(1, n);
    (median, xs[rank - 1])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(k: usize) -> Vec<String> {
        (0..k).map(|i| format!("c{i}")).collect()
    }

    #[test]
    fn hand_computed_confusion_and_scores() {
        // truth: 0 0 0 0 1 1 2 2 ; pred: 0 0 0 1 1 2 2 2
        let t = [0, 0, 0, 0, 1, 1, 2, 2];
        let p = [0, 0, 0, 1, 1, 2, 2, 2];
        let m = classification(&t, &p, &names(3));
        assert_eq!(m.confusion, vec![vec![3, 1, 0], vec![0, 1, 1], vec![0, 0, 2]]);
        assert!((m.accuracy - 6.0 / 8.0).abs() < 1e-12);
        assert_eq!(m.acc_min_class, "c1");
        assert!((m.acc_min - 0.5).abs() < 1e-12);
        // class 1: precision 1/2, recall 1/2 → f1 0.5; class 0: p 1, r .75 → 6/7; class 2: p 2/3, r 1 → 0.8
        let f1 = (6.0 / 7.0 + 0.5 + 0.8) / 3.0;
        assert!((m.macro_f1 - f1).abs() < 1e-12, "{}", m.macro_f1);
        assert!((m.confusion_pct[0][0] - 75.0).abs() < 1e-12);
    }

    #[test]
    fn absent_class_is_not_the_worst() {
        let m = classification(&[0, 0, 1], &[0, 0, 1], &names(3));
        assert_eq!(m.acc_min, 1.0);
        assert_eq!(m.per_class[2].support, 0);
    }

    #[test]
    fn regression_metrics() {
        let m = regression(&[(100.0, 110.0), (200.0, 180.0)]);
        assert!((m.mae - 15.0).abs() < 1e-9);
        assert!((m.mape - 10.0).abs() < 1e-9);
        assert!((m.rmse - (250.0f64).sqrt()).abs() < 1e-9);
    }

    #[test]
    fn percentiles() {
        let mut v: Vec<f64> = (1..=100).map(|x| x as f64).collect();
        assert_eq!(median_p99(&mut v), (50.5, 99.0));
        let (m, sd) = mean_sd(&[1.0, 2.0, 3.0]);
        assert_eq!((m, sd), (2.0, 1.0));
    }

    #[test]
    fn auc_matches_hand_worked_values() {
        // scikit-learn's roc_auc_score example: 0.75.
        assert_eq!(roc_auc(&[0.1, 0.4, 0.35, 0.8], &[false, false, true, true]), Some(0.75));
        // Ties count one half; a perfect ranking is 1; one class only is undefined.
        assert_eq!(roc_auc(&[0.5, 0.5], &[false, true]), Some(0.5));
        assert_eq!(roc_auc(&[0.1, 0.2, 0.9], &[false, false, true]), Some(1.0));
        assert_eq!(roc_auc(&[0.1, 0.2], &[true, true]), None);
        let names: Vec<String> = ["a", "b"].iter().map(|s| s.to_string()).collect();
        let m = multilabel(&[vec![0], vec![0, 1], vec![]], &[vec![0.9, 0.2], vec![0.8, 0.7], vec![0.6, 0.1]], &names);
        assert_eq!((m.per_label[0].auc, m.per_label[1].auc), (Some(1.0), Some(1.0)));
        assert!((m.subset_accuracy - 2.0 / 3.0).abs() < 1e-12, "the third sample's false `a` breaks it");
        assert!((m.label_accuracy - 5.0 / 6.0).abs() < 1e-12);
        assert!((m.micro_f1 - 6.0 / 7.0).abs() < 1e-12, "tp 3, fp 1, fn 0");
        assert_eq!(m.per_label[1].support, 1);
    }
}
