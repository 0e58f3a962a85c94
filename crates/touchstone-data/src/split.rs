//! Seeded, reproducible splits: stratified k-fold, grouped stratified k-fold (a group never
//! straddles train and test) and hold-out / validation fractions.

use crate::dataset::{Dataset, TaskKind};
use crate::error::{DataError, Result};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;

/// Train and test indices of one fold.
#[derive(Debug, Clone, PartialEq)]
pub struct Fold {
    /// Indices of the training samples.
    pub train: Vec<usize>,
    /// Indices of the test samples.
    pub test: Vec<usize>,
}

/// Stratified k-fold: each class's samples are shuffled and dealt round-robin to the folds.
pub fn stratified_kfold(labels: &[usize], k: usize, seed: u64) -> Result<Vec<Fold>> {
    let groups: Vec<String> = (0..labels.len()).map(|i| i.to_string()).collect();
    grouped_stratified_kfold(labels, &groups, k, seed)
}

/// Grouped stratified k-fold, in the spirit of scikit-learn's `StratifiedGroupKFold`: groups
/// (shuffled, then largest first) are assigned one by one to the fold whose class proportions
/// stay closest to the overall ones, preferring smaller folds. Whole groups move together.
pub fn grouped_stratified_kfold(labels: &[usize], groups: &[String], k: usize, seed: u64) -> Result<Vec<Fold>> {
    if k < 2 {
        return Err(DataError::invalid(format!("folds must be at least 2, got {k}")));
    }
    if labels.len() < k {
        return Err(DataError::invalid(format!("{} samples are fewer than the {k} folds", labels.len())));
    }
    let by_group = group_members(labels, groups);
    if by_group.len() < k {
        return Err(DataError::invalid(format!(
            "{} groups (runs/trials/objects) are fewer than the {k} folds; a group cannot be split",
            by_group.len()
        )));
    }
    let n_classes = labels.iter().max().map_or(0, |m| m + 1);
    let total: Vec<f64> = class_hist(labels, (0..labels.len()).collect::<Vec<_>>().as_slice(), n_classes);
    let mut order: Vec<(Vec<usize>, Vec<f64>)> = by_group
        .into_values()
        .map(|members| {
            let h = class_hist(labels, &members, n_classes);
            (members, h)
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    order.shuffle(&mut rng);
    order.sort_by_key(|x| std::cmp::Reverse(x.0.len())); // stable: ties keep the shuffled order
    let mut fold_hist = vec![vec![0f64; n_classes]; k];
    let mut fold_members: Vec<Vec<usize>> = vec![Vec::new(); k];
    for (members, h) in order {
        let mut best = (f64::INFINITY, 0);
        for f in 0..k {
            let mut cost = 0.0;
            for g in 0..k {
                for c in 0..n_classes {
                    let cnt = fold_hist[g][c] + if g == f { h[c] } else { 0.0 };
                    let want = total[c] / k as f64;
                    cost += (cnt - want).powi(2) / total[c].max(1.0);
                }
            }
            // Break near-ties towards the emptiest fold, so folds stay balanced in size.
            let cost = cost + 1e-9 * fold_members[f].len() as f64;
            if cost < best.0 {
                best = (cost, f);
            }
        }
        let f = best.1;
        for c in 0..n_classes {
            fold_hist[f][c] += h[c];
        }
        fold_members[f].extend(members);
    }
    if let Some(empty) = fold_members.iter().position(|m| m.is_empty()) {
        return Err(DataError::invalid(format!("fold {empty} would be empty; use fewer folds")));
    }
    Ok((0..k)
        .map(|f| {
            let mut test = fold_members[f].clone();
            test.sort_unstable();
            let mut train: Vec<usize> = (0..k).filter(|&g| g != f).flat_map(|g| fold_members[g].iter().copied()).collect();
            train.sort_unstable();
            Fold { train, test }
        })
        .collect())
}

/// Splits off about `fraction` of the samples (whole groups, stratified) as the second set.
pub fn holdout(labels: &[usize], groups: &[String], fraction: f64, seed: u64) -> Result<Fold> {
    if !(fraction > 0.0 && fraction < 1.0) {
        return Err(DataError::invalid(format!("hold-out fraction must be in (0, 1), got {fraction}")));
    }
    let k = (1.0 / fraction).round().max(2.0) as usize;
    let n_groups = group_members(labels, groups).len();
    let k = k.min(n_groups);
    let folds = grouped_stratified_kfold(labels, groups, k.max(2), seed)?;
    Ok(folds.into_iter().next().expect("k >= 2 folds"))
}

fn group_members(labels: &[usize], groups: &[String]) -> BTreeMap<String, Vec<usize>> {
    let mut m: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for i in 0..labels.len() {
        m.entry(groups[i].clone()).or_default().push(i);
    }
    m
}

fn class_hist(labels: &[usize], idx: &[usize], n: usize) -> Vec<f64> {
    let mut h = vec![0f64; n];
    for &i in idx {
        h[labels[i]] += 1.0;
    }
    h
}

/// Group ids of a dataset, with each ungrouped sample its own group.
pub fn groups_or_singletons(groups: &[Option<String>]) -> Vec<String> {
    groups.iter().enumerate().map(|(i, g)| g.clone().unwrap_or_else(|| format!("#sample{i}"))).collect()
}

/// Iterative stratification for multi-label data (Sechidis, Tsoumakas, Vlahavas, ECML PKDD
/// 2011), over whole groups: `labels[i]` is sample i's label set; returns the subset (0..the
/// number of `proportions`) of every sample. Repeatedly the label with the fewest unassigned
/// samples is dealt out first, each of its groups going to the subset that still wants that
/// label most (ties: the subset that wants the most samples, then at random), so rare labels are
/// spread before common ones fill the subsets. Groups without labels go where most samples are
/// still wanted. Written here: no maintained Rust crate implements it.
pub fn iterative_stratification(labels: &[Vec<usize>], groups: &[String], proportions: &[f64], seed: u64) -> Vec<usize> {
    let n_labels = labels.iter().flatten().max().map_or(0, |m| m + 1);
    let k = proportions.len();
    // Units: groups, each with its members and per-label counts.
    let flat: Vec<usize> = vec![0; labels.len()];
    let mut units: Vec<(Vec<usize>, Vec<f64>)> = group_members(&flat, groups)
        .into_values()
        .map(|members| {
            let mut h = vec![0f64; n_labels];
            for &i in &members {
                for &l in &labels[i] {
                    h[l] += 1.0;
                }
            }
            (members, h)
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    units.shuffle(&mut rng);
    let n = labels.len() as f64;
    let mut want_n: Vec<f64> = proportions.iter().map(|r| r * n).collect();
    let totals: Vec<f64> = (0..n_labels).map(|l| units.iter().map(|u| u.1[l]).sum()).collect();
    let mut want: Vec<Vec<f64>> = proportions.iter().map(|r| totals.iter().map(|t| r * t).collect()).collect();
    let mut remaining: Vec<f64> = totals.clone();
    let mut assigned = vec![usize::MAX; labels.len()];
    let mut open: Vec<bool> = vec![true; units.len()];
    let mut place = |u: usize, subset: usize, want: &mut Vec<Vec<f64>>, want_n: &mut Vec<f64>, remaining: &mut Vec<f64>, open: &mut Vec<bool>| {
        open[u] = false;
        for &i in &units[u].0 {
            assigned[i] = subset;
        }
        want_n[subset] -= units[u].0.len() as f64;
        for l in 0..n_labels {
            want[subset][l] -= units[u].1[l];
            remaining[l] -= units[u].1[l];
        }
    };
    // Each time, the label with the fewest unassigned samples (first in label order on ties).
    while let Some(l) = (0..n_labels).filter(|&l| remaining[l] > 0.0).min_by(|&a, &b| remaining[a].total_cmp(&remaining[b])) {
        for u in 0..units.len() {
            if !open[u] || units[u].1[l] == 0.0 {
                continue;
            }
            let best = (0..k)
                .max_by(|&a, &b| want[a][l].total_cmp(&want[b][l]).then(want_n[a].total_cmp(&want_n[b])).then(b.cmp(&a)))
                .expect("at least one subset");
            place(u, best, &mut want, &mut want_n, &mut remaining, &mut open);
        }
    }
    for u in 0..units.len() {
        if open[u] {
            let best = (0..k).max_by(|&a, &b| want_n[a].total_cmp(&want_n[b]).then(b.cmp(&a))).expect("at least one subset");
            place(u, best, &mut want, &mut want_n, &mut remaining, &mut open);
        }
    }
    assigned
}

/// K folds of multi-label data by [`iterative_stratification`] (whole groups).
pub fn multilabel_kfold(labels: &[Vec<usize>], groups: &[String], k: usize, seed: u64) -> Result<Vec<Fold>> {
    if k < 2 {
        return Err(DataError::invalid(format!("folds must be at least 2, got {k}")));
    }
    let n_groups = group_members(&vec![0; labels.len()], groups).len();
    if n_groups < k {
        return Err(DataError::invalid(format!("{n_groups} groups (or samples) are fewer than the {k} folds")));
    }
    let subset = iterative_stratification(labels, groups, &vec![1.0 / k as f64; k], seed);
    Ok((0..k)
        .map(|f| Fold {
            train: (0..labels.len()).filter(|&i| subset[i] != f).collect(),
            test: (0..labels.len()).filter(|&i| subset[i] == f).collect(),
        })
        .collect())
}

/// About `fraction` of multi-label data (whole groups) as the second set, by
/// [`iterative_stratification`].
pub fn multilabel_holdout(labels: &[Vec<usize>], groups: &[String], fraction: f64, seed: u64) -> Result<Fold> {
    if !(fraction > 0.0 && fraction < 1.0) {
        return Err(DataError::invalid(format!("hold-out fraction must be in (0, 1), got {fraction}")));
    }
    let subset = iterative_stratification(labels, groups, &[1.0 - fraction, fraction], seed);
    let fold = Fold { train: (0..labels.len()).filter(|&i| subset[i] == 0).collect(), test: (0..labels.len()).filter(|&i| subset[i] == 1).collect() };
    if fold.train.is_empty() || fold.test.is_empty() {
        return Err(DataError::invalid(format!("a {fraction} hold-out of {} samples leaves one side empty", labels.len())));
    }
    Ok(fold)
}

// ---- The rules of the test protocol, on a whole dataset ----

/// The groups a split of `ds` keeps together. Classes: the data's groups (runs, trials,
/// objects), as leakage units. A real target: its groups only when there are at least `parts` of
/// them; a regression set's group is often a category (the gripper's object shape), and
/// splitting by shape is the separate shape-generalisation experiment.
fn split_groups(ds: &Dataset, parts: usize) -> Vec<String> {
    let ids: Vec<Option<String>> = ds.samples.iter().map(|s| s.group.clone()).collect();
    if ds.task == TaskKind::Regression {
        let distinct: std::collections::BTreeSet<&String> = ids.iter().flatten().collect();
        if distinct.len() < parts.max(2) {
            return groups_or_singletons(&vec![None; ds.len()]);
        }
    }
    groups_or_singletons(&ids)
}

/// The labels splits stratify on: the classes, or one stratum for a real-valued target.
fn strata(ds: &Dataset) -> Result<Vec<usize>> {
    Ok(if ds.task == TaskKind::Regression { vec![0; ds.len()] } else { ds.labels()? })
}

/// About `fraction` of `ds` as the second side: whole groups, stratified by class (or by
/// iterative stratification for label sets; one stratum for a real target).
pub fn dataset_holdout(ds: &Dataset, fraction: f64, seed: u64) -> Result<Fold> {
    let groups = split_groups(ds, (1.0 / fraction).ceil() as usize);
    if ds.task == TaskKind::MultiLabel {
        return multilabel_holdout(&ds.label_sets()?, &groups, fraction, seed);
    }
    holdout(&strata(ds)?, &groups, fraction, seed)
}

/// The K folds `cv` and `compare --folds` use: stratified by class and grouped by the data's
/// groups; for a real target, one stratum and groups only when there are at least K.
pub fn dataset_kfold(ds: &Dataset, k: usize, seed: u64) -> Result<Vec<Fold>> {
    if ds.task == TaskKind::MultiLabel {
        return multilabel_kfold(&ds.label_sets()?, &split_groups(ds, k), k, seed);
    }
    grouped_stratified_kfold(&strata(ds)?, &split_groups(ds, k), k, seed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stratified_folds_partition_and_balance() {
        let labels: Vec<usize> = (0..100).map(|i| if i < 70 { 0 } else { 1 }).collect();
        let folds = stratified_kfold(&labels, 5, 7).unwrap();
        let mut seen = vec![0; 100];
        for f in &folds {
            assert_eq!(f.train.len() + f.test.len(), 100);
            for &i in &f.test {
                seen[i] += 1;
            }
            let ones = f.test.iter().filter(|&&i| labels[i] == 1).count();
            assert_eq!(ones, 6, "each fold gets 30/5 of class 1");
            assert_eq!(f.test.len(), 20);
        }
        assert!(seen.iter().all(|&s| s == 1), "every sample is tested exactly once");
        assert_eq!(folds, stratified_kfold(&labels, 5, 7).unwrap(), "same seed, same folds");
        assert_ne!(folds, stratified_kfold(&labels, 5, 8).unwrap());
    }

    #[test]
    fn grouped_folds_never_split_a_group() {
        let labels: Vec<usize> = (0..120).map(|i| (i / 10) % 3).collect();
        let groups: Vec<String> = (0..120).map(|i| format!("g{}", i / 5)).collect();
        let folds = grouped_stratified_kfold(&labels, &groups, 4, 1).unwrap();
        for f in &folds {
            let tg: std::collections::HashSet<_> = f.test.iter().map(|&i| &groups[i]).collect();
            assert!(f.train.iter().all(|i| !tg.contains(&groups[*i])));
            for c in 0..3 {
                let n = f.test.iter().filter(|&&i| labels[i] == c).count();
                assert_eq!(n, 10, "class {c} balanced across folds");
            }
        }
    }

    #[test]
    fn too_few_samples_or_groups_is_an_error() {
        let e = stratified_kfold(&[0, 1, 0], 5, 0).unwrap_err().to_string();
        assert!(e.contains("fewer than the 5 folds"), "{e}");
        let g: Vec<String> = vec!["a".into(); 10];
        let e = grouped_stratified_kfold(&[0; 10], &g, 2, 0).unwrap_err().to_string();
        assert!(e.contains("1 groups"), "{e}");
    }

    #[test]
    fn holdout_takes_about_the_fraction() {
        let labels: Vec<usize> = (0..200).map(|i| i % 4).collect();
        let groups: Vec<String> = (0..200).map(|i| i.to_string()).collect();
        let f = holdout(&labels, &groups, 0.2, 3).unwrap();
        assert_eq!(f.test.len(), 40);
        assert_eq!(f.train.len(), 160);
    }

    #[test]
    fn iterative_stratification_spreads_every_label_evenly() {
        // 200 samples, 5 labels of very different frequencies, label sets of 0-3 labels.
        let labels: Vec<Vec<usize>> = (0..200usize).map(|i| (0..5).filter(|&l| (i * 7 + l * 13) % (l * 3 + 2) == 0).collect()).collect();
        let groups: Vec<String> = (0..200).map(|i| i.to_string()).collect();
        let folds = multilabel_kfold(&labels, &groups, 5, 9).unwrap();
        let mut seen = vec![0; 200];
        for l in 0..5 {
            let total = labels.iter().filter(|s| s.contains(&l)).count() as f64;
            for f in &folds {
                let n = f.test.iter().filter(|&&i| labels[i].contains(&l)).count() as f64;
                assert!((n - total / 5.0).abs() <= 1.0, "label {l}: {n} in a fold, want {}", total / 5.0);
            }
        }
        for f in &folds {
            assert!((f.test.len() as i64 - 40).abs() <= 2, "fold of {}", f.test.len());
            f.test.iter().for_each(|&i| seen[i] += 1);
        }
        assert!(seen.iter().all(|&s| s == 1));
        assert_eq!(folds, multilabel_kfold(&labels, &groups, 5, 9).unwrap());
        // Whole groups stay together.
        let g: Vec<String> = (0..200).map(|i| format!("g{}", i / 4)).collect();
        for f in multilabel_kfold(&labels, &g, 5, 1).unwrap() {
            let tg: std::collections::HashSet<_> = f.test.iter().map(|&i| &g[i]).collect();
            assert!(f.train.iter().all(|i| !tg.contains(&g[*i])));
        }
        let h = multilabel_holdout(&labels, &groups, 0.25, 2).unwrap();
        assert!((h.test.len() as i64 - 50).abs() <= 2);
    }
}
