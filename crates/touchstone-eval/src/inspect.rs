//! `touchstone inspect`: what a data spec holds.

use anyhow::Result;
use touchstone_data::{Partition, Target, TaskKind};

/// `inspect`: the lines that summarise a dataset (samples, channels, modalities, classes,
/// lengths, class balance). The `samples N` line is part of the CLI contract.
pub fn inspect(spec: &str) -> Result<Vec<String>> {
    let started = std::time::Instant::now();
    let ds = touchstone_data::load(spec)?;
    let load_ms = started.elapsed().as_secs_f64() * 1e3;
    let mut out = Vec::new();
    let mut lens: Vec<usize> = ds.samples.iter().map(|s| s.signal.len()).collect();
    lens.sort_unstable();
    out.push(format!("dataset     {}", ds.name));
    out.push(format!("task        {:?}", ds.task));
    out.push(format!("samples     {}", ds.len()));
    // How long reading, decoding and cutting took (one core): the loaders' speed, measured where
    // a user sees it.
    out.push(format!("loaded in   {load_ms:.0} ms"));
    if ds.has_own_split() {
        out.push(format!(
            "own split   train {} / test {}",
            ds.partition_indices(Partition::Train).len(),
            ds.partition_indices(Partition::Test).len()
        ));
    }
    let groups: std::collections::BTreeSet<&String> = ds.samples.iter().filter_map(|s| s.group.as_ref()).collect();
    if !groups.is_empty() {
        out.push(format!("groups      {}", groups.len()));
    }
    out.push(format!("channels    {} ({})", ds.n_channels(), abbreviate(&ds.channel_names, 12)));
    if ds.modalities.is_empty() {
        out.push("modalities  none declared (add ?modalities=name:first-last,...)".to_string());
    }
    for m in &ds.modalities {
        let names: Vec<String> = m.channels.iter().map(|&c| ds.channel_names[c].clone()).collect();
        out.push(format!("modality    {:<10} {} channels ({})", m.name, m.channels.len(), abbreviate(&names, 8)));
    }
    for (i, st) in ds.streams.iter().enumerate() {
        let mut l: Vec<usize> = ds.samples.iter().filter_map(|s| s.streams.get(i).map(|x| x.len())).collect();
        l.sort_unstable();
        let what = match st.image {
            Some(img) => format!("image {}×{}", img.width, img.height),
            None => format!(
                "own rate{}, {}–{} steps",
                st.rate_hz.map(|r| format!(" ({r} Hz)")).unwrap_or_default(),
                l.first().copied().unwrap_or(0),
                l.last().copied().unwrap_or(0)
            ),
        };
        out.push(format!("modality    {:<10} {} channels ({}), {what}", st.name, st.channel_names.len(), abbreviate(&st.channel_names, 8)));
    }
    out.push(format!(
        "length      min {} / median {} / max {}{}",
        lens[0],
        lens[lens.len() / 2],
        lens[lens.len() - 1],
        if lens[0] == lens[lens.len() - 1] { " (equal length)" } else { " (variable length)" }
    ));
    match ds.task {
        TaskKind::Regression => {
            let v: Vec<f64> = ds.samples.iter().filter_map(|s| if let Target::Real(v) = s.target { Some(v as f64) } else { None }).collect();
            let (m, sd) = touchstone_data::metrics::mean_sd(&v);
            out.push(format!(
                "target      mean {m:.4}, sd {sd:.4}, min {:.4}, max {:.4}",
                v.iter().cloned().fold(f64::INFINITY, f64::min),
                v.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            ));
        }
        _ => {
            out.push(format!("classes     {}", ds.n_classes()));
            let counts = ds.class_counts();
            let n = ds.len().max(1) as f64;
            for (c, k) in ds.class_names.iter().zip(counts) {
                out.push(format!("  {c:<24} {k:>6}  {:5.1} %", 100.0 * k as f64 / n));
            }
        }
    }
    Ok(out)
}

fn abbreviate(names: &[String], max: usize) -> String {
    if names.len() <= max {
        names.join(",")
    } else {
        format!("{},…,{}", names[..max - 2].join(","), names[names.len() - 1])
    }
}
