//! Samples for `predict`: a CSV of one sample, or several separated by blank lines.

use anyhow::{bail, Context, Result};
use std::io::BufRead;
use touchstone_data::Signal;

/// Parses CSV text: an optional header of channel names (reordered to `channels`), then one row
/// per time step; a blank line starts the next sample.
pub fn parse_csv(text: &str, source: &str, channels: &[String]) -> Result<Vec<Signal>> {
    let mut lines = text.lines().enumerate().peekable();
    let mut order: Option<Vec<usize>> = None;
    // Skip leading blank lines, then see whether the first line is a header.
    while let Some((_, l)) = lines.peek() {
        if l.trim().is_empty() {
            lines.next();
        } else {
            break;
        }
    }
    if let Some((i, first)) = lines.peek().copied() {
        let cells: Vec<&str> = first.split(',').map(str::trim).collect();
        if cells.iter().any(|c| c.parse::<f32>().is_err()) {
            order = Some(header_order(&cells, channels).with_context(|| format!("{source}:{}", i + 1))?);
            lines.next();
        }
    }
    let mut out = Vec::new();
    let mut cur: Vec<f32> = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            if !cur.is_empty() {
                out.push(Signal::new(std::mem::take(&mut cur), channels.len()));
            }
            continue;
        }
        cur.extend(parse_row(line, &format!("{source}:{}", i + 1), channels.len(), order.as_deref())?);
    }
    if !cur.is_empty() {
        out.push(Signal::new(cur, channels.len()));
    }
    if out.is_empty() {
        bail!("{source}: no samples (expected CSV rows of {} values)", channels.len());
    }
    Ok(out)
}

fn header_order(cells: &[&str], channels: &[String]) -> Result<Vec<usize>> {
    if cells.len() != channels.len() {
        bail!("header has {} columns, the model expects {} channels ({})", cells.len(), channels.len(), channels.join(","));
    }
    // order[j] = column holding the model's channel j
    channels
        .iter()
        .map(|c| {
            cells
                .iter()
                .position(|h| h == c)
                .with_context(|| format!("header lacks channel `{c}` (model channels: {}; header: {})", channels.join(","), cells.join(",")))
        })
        .collect()
}

/// One time step: `n` finite numbers, reordered by `order` if the input had a header.
pub fn parse_row(line: &str, at: &str, n: usize, order: Option<&[usize]>) -> Result<Vec<f32>> {
    let vals: Vec<f32> = line
        .split(',')
        .enumerate()
        .map(|(j, v)| {
            let v = v.trim();
            match v.parse::<f32>() {
                Ok(x) if x.is_finite() => Ok(x),
                Ok(_) => bail!("{at}: column {}: non-finite value `{v}`", j + 1),
                Err(_) => bail!("{at}: column {}: `{v}` is not a number", j + 1),
            }
        })
        .collect::<Result<_>>()?;
    if vals.len() != n {
        bail!("{at}: row has {} values, the model expects {n} channels", vals.len());
    }
    Ok(match order {
        Some(o) => o.iter().map(|&c| vals[c]).collect(),
        None => vals,
    })
}

/// Reads all of a reader (stdin), line by line.
pub fn read_all(reader: impl BufRead) -> Result<String> {
    let mut s = String::new();
    for line in reader.lines() {
        s.push_str(&line.context("reading stdin")?);
        s.push('\n');
    }
    Ok(s)
}
