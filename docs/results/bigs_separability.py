#!/usr/bin/env python3
"""How separable are BiGS V2's 51 objects at all? Supervised upper bounds and scikit-learn's
clustering on the same pooled readings that `touchstone cluster` sees.

pip install scikit-learn pandas; python3 docs/results/bigs_separability.py [../shared/data/bigs_v2]
"""
import glob
import sys

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment
from sklearn.cluster import AgglomerativeClustering, KMeans, SpectralClustering
from sklearn.ensemble import RandomForestClassifier
from sklearn.metrics import normalized_mutual_info_score as nmi
from sklearn.model_selection import StratifiedKFold, cross_val_score
from sklearn.neighbors import KNeighborsClassifier
from sklearn.preprocessing import QuantileTransformer

root = sys.argv[1] if len(sys.argv) > 1 else "../shared/data/bigs_v2"
df = pd.concat([pd.read_csv(f) for f in sorted(glob.glob(f"{root}/*.csv"))])
y = pd.factorize(df.object)[0]
raw = df.iloc[:, 2:].values.astype(float)
std = (raw - raw.mean(0)) / raw.std(0)
rank = QuantileTransformer(n_quantiles=1000).fit_transform(raw)
cv = StratifiedKFold(5, shuffle=True, random_state=0)


def acc(t, p):
    c = np.zeros((max(t.max(), p.max()) + 1,) * 2)
    for a, b in zip(t, p):
        c[b, a] += 1
    r, k = linear_sum_assignment(-c)
    return c[r, k].sum() / len(t)


print(f"{len(y)} readings, {y.max() + 1} objects")
for name, x in [("standardised", std), ("rank-scaled", rank)]:
    print(f"supervised 1-NN, 5-fold, {name}: {cross_val_score(KNeighborsClassifier(1), x, y, cv=cv).mean():.3f}")
print(f"random forest (300 trees), 5-fold, raw: {cross_val_score(RandomForestClassifier(300, random_state=0), raw, y, cv=cv).mean():.3f}")
for name, est in [("k-means", KMeans(51, n_init=10, random_state=0)), ("Ward", AgglomerativeClustering(51)),
                  ("spectral 10-NN", SpectralClustering(51, affinity="nearest_neighbors", n_neighbors=10, random_state=0))]:
    p = est.fit_predict(std)
    print(f"{name}, standardised: accuracy {acc(y, p):.3f}, NMI {nmi(y, p):.3f}")

# Does an object's identity carry over between palm orientations (the three file pairs)?
# Train on two orientations, test on the third.
palm = np.concatenate([[("down" if "down" in f else "side" if "side" in f else "45")] * len(pd.read_csv(f))
                       for f in sorted(glob.glob(f"{root}/*.csv"))])
for p in ["down", "45", "side"]:
    tr, te = palm != p, palm == p
    a = KNeighborsClassifier(1).fit(std[tr], y[tr]).score(std[te], y[te])
    r = RandomForestClassifier(200, random_state=0).fit(raw[tr], y[tr]).score(raw[te], y[te])
    print(f"objects across orientations, test on palm {p}: 1-NN {a:.3f}, random forest {r:.3f} (chance {1 / 51:.3f})")
