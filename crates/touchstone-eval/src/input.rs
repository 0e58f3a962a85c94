//! Samples for `predict`: a CSV of one sample, or several separated by blank lines.

use anyhow::{bail, Context, Result};
use std::io::BufRead;
use touchstone_data::Signal;

/// Parses CSV text: an optional header of channel names (reordered to `channels`), then one row
/// per time step; a blank line starts the next sample.
pub fn parse_csv(text: &str, source: &str, channels: &[String]) -> Result<Vec<Signal>> {
    // Spreadsheet exports start with a byte-order mark; it is not part of the first name.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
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
        let cells: Vec<&str> = first.split(',').map(|c| unquote(c.trim())).collect();
        // A header is mostly names: a row of numbers with one typo is data, and gets the
        // data row's error (line and column) instead of "header lacks channel".
        let numeric = cells.iter().filter(|c| c.parse::<f32>().is_ok()).count();
        if numeric < cells.len() && numeric * 2 < cells.len() {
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

/// A header cell without the double quotes a CSV writer may put around it.
fn unquote(cell: &str) -> &str {
    cell.strip_prefix('"').and_then(|c| c.strip_suffix('"')).unwrap_or(cell)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn channels() -> Vec<String> {
        ["dim_0", "dim_1", "dim_2"].map(String::from).to_vec()
    }

    #[test]
    fn a_bom_or_quoted_names_are_a_header_like_any_other() {
        for text in ["\u{feff}dim_2,dim_0,dim_1\n3,1,2\n", "\"dim_2\",\"dim_0\",dim_1\n3,1,2\n"] {
            let s = parse_csv(text, "s.csv", &channels()).unwrap();
            assert_eq!(s[0].data, vec![1.0, 2.0, 3.0], "{text:?}");
        }
    }

    #[test]
    fn a_typo_in_the_first_row_of_numbers_is_named_as_a_bad_value() {
        let e = parse_csv("1.0,2.x,3\n4,5,6\n", "s.csv", &channels()).unwrap_err().to_string();
        assert!(e.contains("s.csv:1") && e.contains("column 2") && e.contains("`2.x` is not a number"), "{e}");
        let e = parse_csv("dim_0,dim_1,dim_3\n1,2,3\n", "s.csv", &channels()).unwrap_err();
        assert!(format!("{e:#}").contains("header lacks channel `dim_2`"), "{e:#}");
    }
}
