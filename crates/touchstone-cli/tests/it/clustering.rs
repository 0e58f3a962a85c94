//! `cluster` and `silhouette` end to end: published clustering accuracy, every baseline, bad requests.

use crate::common::*;

/// k-means (Euclidean) on the UCR sets, fitted on the train split and scored on the test split
/// with z-normalised series, against Holder, Middlehurst & Bagnall (2023), `ed` column of
/// ../shared/data/published_results/distance_based_clustering_2023.
#[test]
fn kmeans_on_ucr_matches_the_published_clustering_accuracy() {
    let Some(d) = shared() else { return };
    let published = std::fs::read_to_string(d.join("published_results/distance_based_clustering_2023/TEST_clacc_normalised.csv")).unwrap();
    let header: Vec<&str> = published.lines().next().unwrap().split(',').collect();
    let ed = header.iter().position(|h| *h == "ed").unwrap();
    let dir = tempfile::tempdir().unwrap();
    for set in ["ArrowHead", "GunPoint", "ItalyPowerDemand", "OSULeaf"] {
        let want: f64 = published.lines().find(|l| l.starts_with(&format!("{set},"))).unwrap().split(',').nth(ed).unwrap().parse().unwrap();
        let out = dir.path().join(set);
        ok(&[
            "cluster",
            "--data",
            &format!("ts:{}", d.join(set).display()),
            "--method",
            "kmeans",
            "--scale",
            "series",
            "--seeds",
            "2",
            "--out",
            out.to_str().unwrap(),
        ]);
        let r = json(&out.join("report.json"));
        assert_eq!((r["fit_on"].as_str(), r["scored_on"].as_str()), (Some("train"), Some("test")));
        let m = &r["methods"][0];
        let got = m["accuracy"].as_f64().unwrap();
        assert!((got - want).abs() < 0.03, "{set}: k-means accuracy {got:.4}, published {want:.4}");
        assert_eq!(m["seeds"].as_array().unwrap().len(), 2);
        for f in ["nmi", "purity", "ari", "silhouette"] {
            assert!(m[f].as_f64().unwrap().is_finite(), "{set}: {f}");
        }
    }
}

/// The contract of `cluster` on BiGS V2 (51 objects pooled): every baseline's row with the five
/// scores and t-SNE pictures; the same numbers from the same seed (on GunPoint); bad requests
/// fail in one line.
#[test]
fn cluster_reports_every_baseline_on_bigs_and_rejects_bad_requests() {
    let Some(d) = shared() else { return };
    let spec = format!("bigs2:{}?label=object&split=pooled", d.join("bigs_v2").display());
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a");
    let methods = "kmeans,gmm,birch,agglomerative,ward";
    ok(&["cluster", "--data", &spec, "--method", methods, "--clusters", "51", "--out", out.to_str().unwrap()]);
    let r = json(&out.join("report.json"));
    assert_eq!(r["n_fit"], 5831);
    let rows = r["methods"].as_array().unwrap();
    assert_eq!(rows.iter().map(|m| m["name"].as_str().unwrap()).collect::<Vec<_>>().join(","), methods);
    for m in rows {
        for f in ["accuracy", "nmi", "purity", "ari", "silhouette"] {
            let v = m[f].as_f64().unwrap();
            assert!((-1.0..=1.0).contains(&v), "{}: {f} {v}", m["name"]);
        }
        // Far above chance (1/51 ≈ 0.02 accuracy, NMI ≈ 0) and, on these readings, far below
        // what a supervised classifier reaches: k-means scores ≈ 0.14 / NMI 0.31 (scikit-learn alike).
        let name = m["name"].as_str().unwrap();
        if name != "agglomerative" {
            assert!(m["accuracy"].as_f64().unwrap() > 0.10 && m["nmi"].as_f64().unwrap() > 0.25, "{name}: {m}");
        }
        assert!(out.join(format!("tsne-input-{name}.png")).exists());
    }
    assert!(out.join("tsne-input-labels.png").exists() && out.join("report.md").exists());
    // Same seed, same scores, for the seeded methods (k-means restarts, GMM initialisation) and
    // BIRCH: on GunPoint, so that checking it does not cluster BiGS twice (t-SNE included).
    let gun = format!("ts:{}", d.join("GunPoint").display());
    let runs: Vec<Value> = ["g1", "g2"]
        .iter()
        .map(|name| {
            let out = dir.path().join(name);
            ok(&["cluster", "--data", &gun, "--method", "kmeans,gmm,birch", "--seed", "3", "--out", out.to_str().unwrap()]);
            json(&out.join("report.json"))
        })
        .collect();
    for (i, name) in ["kmeans", "gmm", "birch"].iter().enumerate() {
        assert_eq!(runs[0]["methods"][i]["name"], *name);
        for f in ["accuracy", "nmi", "purity", "ari", "silhouette"] {
            assert!(runs[0]["methods"][i][f].is_f64(), "{name} {f}");
            assert_eq!(runs[0]["methods"][i][f], runs[1]["methods"][i][f], "{name} {f}");
        }
    }
    let o = dir.path().join("c");
    let o = o.to_str().unwrap();
    assert!(fails(&["cluster", "--data", &spec, "--method", "kmeans,dbscan", "--out", o]).contains("unknown clustering method `dbscan`"));
    assert!(fails(&["cluster", "--data", &spec, "--method", "kmeans", "--clusters", "0", "--out", o]).contains("expected 1 ≤ clusters ≤ rows"));
    assert!(fails(&["cluster", "--data", &spec, "--method", "kmeans", "--scale", "zscore", "--out", o]).contains("expected none, standard"));
    assert!(fails(&["silhouette", "--data", &spec, "--method", "kmeans", "--clusters", "1..3", "--out", o]).contains("--clusters `1..3`"));
    let ragged = format!("ts:{}", d.join("PickupGestureWiimoteZ").display());
    assert!(fails(&["cluster", "--data", &ragged, "--method", "kmeans", "--out", o]).contains("equal-length signals"));
}

/// `silhouette` scores each cluster count and draws each; DEC runs through `cluster` on a time
/// series (convolutional autoencoder) and on raw signals.
#[test]
fn silhouette_per_cluster_count_and_dec_on_a_time_series() {
    let Some(d) = shared() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    let gun = format!("ts:{}", d.join("GunPoint").display());
    ok(&["silhouette", "--data", &gun, "--method", "kmeans", "--scale", "series", "--clusters", "2..4", "--out", out.to_str().unwrap()]);
    let r = json(&out.join("report.json"));
    let rows = r["rows"].as_array().unwrap();
    assert_eq!(rows.iter().map(|x| x["clusters"].as_u64().unwrap()).collect::<Vec<_>>(), [2, 3, 4]);
    for k in 2..=4 {
        assert!(out.join(format!("silhouette-k{k}.png")).exists());
    }
    assert!(out.join("silhouette.png").exists());
    let dec = dir.path().join("dec");
    ok(&[
        "cluster",
        "--data",
        &gun,
        "--method",
        "dec-latent,dec-raw",
        "--scale",
        "series",
        "--dec-epochs",
        "20",
        "--dec-steps",
        "400",
        "--out",
        dec.to_str().unwrap(),
    ]);
    let r = json(&dec.join("report.json"));
    for m in r["methods"].as_array().unwrap() {
        // Two classes: any grouping matches at least half the test series.
        assert!(m["accuracy"].as_f64().unwrap() >= 0.5, "{m}");
    }
}
