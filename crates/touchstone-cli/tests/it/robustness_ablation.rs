//! `robustness`, `ablation` and `sim2real` end to end.

use crate::common::*;

#[test]
fn robustness_writes_the_contract_report_deterministically() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let data = format!("ts:{}?modalities=left:0-2,right:3-5", write(d, "tiny.ts", &tiny_ts(6, 40)));
    let model = d.join("m").display().to_string();
    ok(&["train", "--data", &data, "--model", "haptr2-light", "--out", &model, "--epochs", "3", "--latency-calls", "10"]);
    let rob = |out: &str| {
        ok(&[
            "robustness",
            "--model",
            &model,
            "--data",
            &data,
            "--scenarios",
            "N,U,0,RN,RU",
            "--sweep",
            "uniform:0:0.25:11",
            "--payload",
            "0:2:3",
            "--force-channels",
            "0,1,2",
            "--out",
            out,
        ])
    };
    let (a, b) = (d.join("r1").display().to_string(), d.join("r2").display().to_string());
    rob(&a);
    rob(&b);
    let ra = std::fs::read_to_string(Path::new(&a).join("report.json")).unwrap();
    assert_eq!(ra, std::fs::read_to_string(Path::new(&b).join("report.json")).unwrap(), "same seed, same report");
    let r: Value = serde_json::from_str(&ra).unwrap();
    let clean = r["clean_accuracy"].as_f64().unwrap();
    let eval: Value = json(&Path::new(&model).join("report.json"));
    assert_eq!(clean, eval["accuracy"].as_f64().unwrap(), "clean accuracy is the held-out accuracy");
    let sc = r["scenarios"].as_array().unwrap();
    assert_eq!(sc.len(), 5 * 3, "five scenarios × three modality subsets");
    for s in sc {
        assert!(s["scenario"].is_string() && s["modalities"].is_array() && s["level"].is_number());
        let acc = s["accuracy"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&acc));
    }
    // Every channel dead: all inputs are the same, so one class is predicted for all 8
    // (stratified, 4 + 4) test samples.
    let dead = sc.iter().find(|s| s["scenario"] == "0" && s["modalities"].as_array().unwrap().len() == 2).unwrap();
    assert_eq!(dead["accuracy"].as_f64().unwrap(), 0.5);
    let sweeps = r["sweeps"].as_array().unwrap();
    assert_eq!(sweeps.len(), 3, "each modality alone and both");
    for c in sweeps {
        let pts = c["points"].as_array().unwrap();
        assert_eq!(pts.len(), 11);
        assert_eq!(pts[0]["accuracy"].as_f64().unwrap(), clean, "no noise is the clean set");
    }
    assert_eq!(r["payload"]["points"].as_array().unwrap().len(), 3);
    assert!(!r["modality_weights"]["per_step"].as_array().unwrap().is_empty(), "HAPTR2 reports its modality weights");
    for f in ["heatmap.png", "sweep-uniform.png", "payload.png", "weights-per-step.png", "report.md"] {
        assert!(Path::new(&a).join(f).exists(), "{f}");
    }
    // Bad flags are one-line errors that say what was expected.
    let out = d.join("bad").display().to_string();
    assert!(fails(&["robustness", "--model", &model, "--data", &data, "--payload", "0:2:3", "--out", &out]).contains("no `force` modality"));
    assert!(fails(&["robustness", "--model", &model, "--data", &data, "--sweep", "pink:0:1:3", "--out", &out]).contains("unknown kind `pink`"));
    assert!(fails(&["robustness", "--model", &model, "--data", &data, "--scenarios", "N,Q", "--out", &out]).contains("unknown degradation `Q`"));
}

#[test]
fn ablation_finds_the_modality_that_carries_the_class() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Channels 0-1 ("left") are class-free patterns; channels 2-3 ("right") carry a step for class b.
    let mut ts = String::from("@problemName abl\n@dimensions 4\n@classLabel true a b\n@data\n");
    for i in 0..60 {
        let cls = i % 2;
        let dims: Vec<String> = (0..4)
            .map(|dim| {
                (0..12)
                    .map(|t| {
                        let v = if dim < 2 {
                            ((t * 7 + i * 3 + dim * 5) % 11) as f32 * 0.2
                        } else {
                            ((t + i) % 3) as f32 * 0.05 + if cls == 1 && t > 5 { 1.5 } else { 0.0 }
                        };
                        format!("{v:.3}")
                    })
                    .collect::<Vec<_>>()
                    .join(",")
            })
            .collect();
        ts += &format!("{}:{}\n", dims.join(":"), if cls == 0 { "a" } else { "b" });
    }
    let data = format!("ts:{}?modalities=left:0-1,right:2-3", write(d, "abl.ts", &ts));
    let out = d.join("abl").display().to_string();
    ok(&["ablation", "--data", &data, "--model", "haptr-light", "--epochs", "40", "--latency-calls", "5", "--out", &out]);
    let r = json(&Path::new(&out).join("report.json"));
    let rows = r["ablation"].as_array().unwrap();
    assert_eq!(rows.len(), 3, "each modality alone, then both");
    assert_eq!(r["leading_modality"], "right");
    let acc = |i: usize| rows[i]["accuracy"].as_f64().unwrap();
    assert!(acc(1) >= 0.9 && acc(2) >= 0.9, "right alone {} / both {}", acc(1), acc(2));
    assert!(acc(0) <= 0.8, "left alone carries no class information, got {}", acc(0));
    assert_eq!(rows[0]["channels"], 2);
    assert!(Path::new(&out).join("right").join("report.json").exists(), "each model is kept");
    let one = format!("ts:{}", write(d, "one.ts", &tiny_ts(2, 10)));
    assert!(fails(&["ablation", "--data", &one, "--model", "haptr-light", "--out", &out]).contains("at least 2 are needed"));
    assert!(fails(&["train", "--data", &data, "--model", "haptr-light", "--augment", "degrade=0.3", "--out", &out]).contains("--leading-modality"));
    assert!(fails(&["train", "--data", &data, "--model", "haptr-light", "--augment", "degrade=0.3", "--leading-modality", "up", "--out", &out])
        .contains("only left, right"));
}

#[test]
fn sim2real_scores_every_n_on_the_same_real_samples() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sim = format!("ts:{}", write(d, "sim.ts", &level_ts(80)));
    // The "real" domain: the same problem with every reading shifted by 0.5.
    let shifted: String = level_ts(60)
        .lines()
        .map(|l| match l.rsplit_once(':') {
            Some((series, y)) if !l.starts_with('@') => {
                let s: Vec<String> = series.split(',').map(|v| format!("{:.3}", v.parse::<f32>().unwrap() + 0.5)).collect();
                format!("{}:{y}\n", s.join(","))
            }
            _ => format!("{l}\n"),
        })
        .collect();
    let real = format!("ts:{}", write(d, "real.ts", &shifted));
    let out = d.join("s2r").display().to_string();
    ok(&["sim2real", "--data", &sim, "--real", &real, "--model", "cnn", "--n", "0,20", "--epochs", "3", "--latency-calls", "5", "--out", &out]);
    let r = json(&Path::new(&out).join("report.json"));
    assert_eq!(r["real_test_samples"], 40, "60 real samples, 20 reserved for the largest N");
    let curve = r["curve"].as_array().unwrap();
    assert_eq!(curve.iter().map(|c| c["n"].as_u64().unwrap()).collect::<Vec<_>>(), [0, 20]);
    assert!(curve.iter().all(|c| c["mae"].is_number() && c["mape"].is_number()));
    assert!(Path::new(&out).join("curve.png").exists() && Path::new(&out).join("n-20").join("report.json").exists());
    assert!(
        fails(&["sim2real", "--data", &sim, "--real", &real, "--model", "cnn", "--n", "0,55", "--out", &out]).contains("fewer than 10 to test on")
    );
}
