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
    if line.contains('\t') && !line.contains(',') {
        bail!("{at}: the values are separated by tabs: rows must be comma-separated ({n} numbers)");
    }
    let vals: Vec<f32> = line
        .split(',')
        .enumerate()
        .map(|(j, v)| {
            let v = v.trim();
            let shown = touchstone_data::io::excerpt(v, 40);
            match v.parse::<f32>() {
                Ok(x) if x.is_finite() => Ok(x),
                Ok(_) => bail!("{at}: column {}: non-finite value `{shown}`", j + 1),
                Err(_) => bail!("{at}: column {}: `{shown}` is not a number", j + 1),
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

/// The longest line `predict` reads from stdin, for rows of `channels` numbers: 64 bytes a value
/// (a float's longest text is under 50) and never under 64 KiB. A longer line is refused
/// before it is held whole: a stream without a newline would otherwise grow without end.
pub fn max_line_bytes(channels: usize) -> usize {
    (channels.saturating_mul(64)).max(64 << 10)
}

/// The next line of `reader` (without its line ending) into `buf`, refused past `limit` bytes;
/// `false` at the end of the input. `line` is its 1-based number, for the message.
pub fn read_line_bounded(reader: &mut impl BufRead, buf: &mut String, limit: usize, line: usize) -> Result<bool> {
    use std::io::Read;
    let mut bytes = Vec::new();
    reader.by_ref().take(limit as u64 + 1).read_until(b'\n', &mut bytes).context("reading stdin")?;
    if bytes.is_empty() {
        return Ok(false);
    }
    if bytes.last() == Some(&b'\n') {
        bytes.pop();
        if bytes.last() == Some(&b'\r') {
            bytes.pop();
        }
    } else if bytes.len() > limit {
        bail!("<stdin>:{line}: a line of more than {limit} bytes: rows are a time step's values, one row per line");
    }
    *buf = String::from_utf8(bytes).map_err(|_| anyhow::anyhow!("<stdin>:{line}: not UTF-8 text"))?;
    Ok(true)
}

/// Reads all of a reader (stdin), line by line: lines of at most `max_line` bytes, at most the
/// input limit in all (`touchstone_data::io::max_input_bytes`).
pub fn read_all(mut reader: impl BufRead, max_line: usize) -> Result<String> {
    let (mut s, mut line, mut n) = (String::new(), String::new(), 0);
    let limit = touchstone_data::io::max_input_bytes();
    while read_line_bounded(&mut reader, &mut line, max_line, n + 1)? {
        n += 1;
        s.push_str(&line);
        s.push('\n');
        if s.len() as u64 > limit {
            bail!("<stdin>: more than {limit} bytes (TOUCHSTONE_MAX_INPUT_GIB raises the limit)");
        }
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
