//! BIRCH (Zhang, Ramakrishnan, Livny 1996): one pass builds a clustering-feature (CF) tree —
//! each entry summarises its points by count, linear sum and squared sum; a point joins the
//! nearest leaf subcluster if the merged radius stays within the threshold, nodes split past
//! the branching factor — then the leaf subclusters' centroids are clustered globally (Ward),
//! and every point takes the label of its nearest subcluster (as scikit-learn's Birch).

use super::linkage::{cut, Linkage};
use super::{check_k, Clustering, FitClusters, Points};
use touchstone_data::{DataError, Result};

/// BIRCH (Zhang et al., 1996): a clustering-feature tree of small subclusters, which agglomerative Ward clustering then groups into `k`.
#[derive(Debug, Clone, Copy)]
pub struct Birch {
    /// Largest radius of a leaf subcluster; `None`: half the median nearest-neighbour distance
    /// (over up to 1000 rows), a scale-free default for data of any units.
    pub threshold: Option<f64>,
    /// Most subclusters a tree node holds before it splits.
    pub branching_factor: usize,
}

impl Default for Birch {
    fn default() -> Self {
        Birch { threshold: None, branching_factor: 50 }
    }
}

#[derive(Debug, Clone)]
struct Cf {
    n: f64,
    ls: Vec<f64>,
    ss: f64,
}

impl Cf {
    fn point(p: &[f64]) -> Cf {
        Cf { n: 1.0, ls: p.to_vec(), ss: p.iter().map(|v| v * v).sum() }
    }
    fn add(&mut self, o: &Cf) {
        self.n += o.n;
        self.ss += o.ss;
        self.ls.iter_mut().zip(&o.ls).for_each(|(a, b)| *a += b);
    }
    fn centroid(&self) -> Vec<f64> {
        self.ls.iter().map(|v| v / self.n).collect()
    }
    fn sq_dist_to(&self, o: &Cf) -> f64 {
        self.ls.iter().zip(&o.ls).map(|(a, b)| (a / self.n - b / o.n).powi(2)).sum()
    }
    /// Radius (RMS distance to the centroid) of the union of `self` and `o`.
    fn merged_radius(&self, o: &Cf) -> f64 {
        let n = self.n + o.n;
        let c2: f64 = self.ls.iter().zip(&o.ls).map(|(a, b)| ((a + b) / n).powi(2)).sum();
        ((self.ss + o.ss) / n - c2).max(0.0).sqrt()
    }
}

struct Entry {
    cf: Cf,
    child: Option<Box<Node>>,
}

struct Node {
    leaf: bool,
    entries: Vec<Entry>,
}

impl Node {
    fn total(&self) -> Cf {
        let mut t = self.entries[0].cf.clone();
        for e in &self.entries[1..] {
            t.add(&e.cf);
        }
        t
    }

    fn closest(&self, p: &Cf) -> usize {
        (0..self.entries.len()).min_by(|&a, &b| self.entries[a].cf.sq_dist_to(p).total_cmp(&self.entries[b].cf.sq_dist_to(p))).unwrap_or(0)
    }

    /// Inserts `p`; returns a new sibling when this node had to split.
    fn insert(&mut self, p: &Cf, threshold: f64, branching: usize) -> Option<Node> {
        if self.entries.is_empty() {
            self.entries.push(Entry { cf: p.clone(), child: None });
            return None;
        }
        let i = self.closest(p);
        if self.leaf {
            if self.entries[i].cf.merged_radius(p) <= threshold {
                self.entries[i].cf.add(p);
            } else {
                self.entries.push(Entry { cf: p.clone(), child: None });
            }
        } else {
            let child = self.entries[i].child.as_mut().expect("inner entries have children");
            match child.insert(p, threshold, branching) {
                None => self.entries[i].cf.add(p),
                Some(sibling) => {
                    self.entries[i].cf = child.total();
                    self.entries.push(Entry { cf: sibling.total(), child: Some(Box::new(sibling)) });
                }
            }
        }
        (self.entries.len() > branching).then(|| self.split())
    }

    /// Splits around the farthest pair of entries; keeps one half, returns the other.
    fn split(&mut self) -> Node {
        let m = self.entries.len();
        let (mut a, mut b, mut far) = (0, 1, -1.0);
        for i in 0..m {
            for j in i + 1..m {
                let d = self.entries[i].cf.sq_dist_to(&self.entries[j].cf);
                if d > far {
                    (a, b, far) = (i, j, d);
                }
            }
        }
        let (ca, cb) = (self.entries[a].cf.clone(), self.entries[b].cf.clone());
        let (mut keep, mut other) = (Vec::new(), Vec::new());
        for (i, e) in std::mem::take(&mut self.entries).into_iter().enumerate() {
            let to_a = i == a || (i != b && e.cf.sq_dist_to(&ca) <= e.cf.sq_dist_to(&cb));
            if to_a {
                keep.push(e)
            } else {
                other.push(e)
            }
        }
        self.entries = keep;
        Node { leaf: self.leaf, entries: other }
    }

    fn leaves(&self, out: &mut Vec<Vec<f64>>) {
        for e in &self.entries {
            match &e.child {
                Some(c) => c.leaves(out),
                None => out.push(e.cf.centroid()),
            }
        }
    }
}

fn default_threshold(x: &Points) -> f64 {
    let step = (x.n / 1000).max(1);
    let mut nn: Vec<f64> = (0..x.n)
        .step_by(step)
        .map(|i| (0..x.n).filter(|&j| j != i).map(|j| x.sq_dist(j, x.row(i))).fold(f64::INFINITY, f64::min).sqrt())
        .filter(|d| d.is_finite())
        .collect();
    nn.sort_by(f64::total_cmp);
    nn.get(nn.len() / 2).copied().unwrap_or(0.0) / 2.0
}

impl FitClusters for Birch {
    fn fit_clusters(&self, x: &Points, k: usize, _seed: u64) -> Result<Clustering> {
        check_k(x, k, "birch")?;
        if self.branching_factor < 2 {
            return Err(DataError::invalid("birch: the branching factor must be at least 2"));
        }
        let threshold = self.threshold.unwrap_or_else(|| default_threshold(x));
        let mut root = Node { leaf: true, entries: Vec::new() };
        for i in 0..x.n {
            if let Some(sibling) = root.insert(&Cf::point(x.row(i)), threshold, self.branching_factor) {
                let old = std::mem::replace(&mut root, Node { leaf: false, entries: Vec::new() });
                root.entries.push(Entry { cf: old.total(), child: Some(Box::new(old)) });
                root.entries.push(Entry { cf: sibling.total(), child: Some(Box::new(sibling)) });
            }
        }
        let mut centres = Vec::new();
        root.leaves(&mut centres);
        if centres.len() < k {
            return Err(DataError::invalid(format!(
                "birch: the threshold {threshold:.4} left {} subclusters, fewer than {k} clusters: lower it",
                centres.len()
            )));
        }
        let sub = Points::new(centres.len(), x.d, centres.concat())?;
        let sub_labels = cut(&sub, k, Linkage::Ward);
        let labels: Vec<usize> = x.nearest(&sub).into_iter().map(|s| sub_labels[s]).collect();
        Ok(Clustering::from_labels(x, labels, k))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tree_keeps_every_point_and_respects_the_threshold() {
        let (x, _) = crate::cluster::tests::blobs(4, 60, 3, 10.0, 7);
        let mut root = Node { leaf: true, entries: Vec::new() };
        for i in 0..x.n {
            if let Some(s) = root.insert(&Cf::point(x.row(i)), 0.8, 5) {
                let old = std::mem::replace(&mut root, Node { leaf: false, entries: Vec::new() });
                root.entries.push(Entry { cf: old.total(), child: Some(Box::new(old)) });
                root.entries.push(Entry { cf: s.total(), child: Some(Box::new(s)) });
            }
        }
        // A real tree (the branching factor 5 forces inner levels), counts add up to n, and
        // sums of the root equal the data's.
        assert!(!root.leaf);
        let t = root.total();
        assert_eq!(t.n, x.n as f64);
        let sum0: f64 = (0..x.n).map(|i| x.row(i)[0]).sum();
        assert!((t.ls[0] - sum0).abs() < 1e-9);
        fn check(n: &Node, thr: f64, b: usize) {
            assert!(n.entries.len() <= b);
            for e in &n.entries {
                match &e.child {
                    Some(c) => check(c, thr, b),
                    None => assert!(e.cf.merged_radius(&Cf { n: 0.0, ls: vec![0.0; e.cf.ls.len()], ss: 0.0 }) <= thr + 1e-9),
                }
            }
        }
        check(&root, 0.8, 5);
    }
}
