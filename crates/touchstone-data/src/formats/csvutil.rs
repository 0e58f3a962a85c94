//! A numeric CSV table with a header, read so that every error names its file, line and column.

use crate::error::{DataError, Result};
use std::path::{Path, PathBuf};

pub struct Table {
    pub path: PathBuf,
    pub header: Vec<String>,
    /// Raw cells per row, with the 1-based file line of each row.
    pub rows: Vec<(usize, Vec<String>)>,
}

impl Table {
    pub fn read(path: &Path) -> Result<Table> {
        let (file, _) = crate::io::open_regular(path, crate::io::max_input_bytes())?;
        let mut rdr = csv::ReaderBuilder::new().has_headers(true).flexible(true).trim(csv::Trim::All).from_reader(std::io::BufReader::new(file));
        let header: Vec<String> = rdr.headers().map_err(|e| csv_err(path, e))?.iter().map(|s| s.to_string()).collect();
        if header.is_empty() || header.iter().all(|h| h.is_empty()) {
            return Err(DataError::format(path, "empty file: expected a header line"));
        }
        let mut rows = Vec::new();
        for rec in rdr.records() {
            let rec = rec.map_err(|e| csv_err(path, e))?;
            let line = rec.position().map(|p| p.line() as usize).unwrap_or(0);
            if rec.len() == 1 && rec[0].is_empty() {
                continue;
            }
            if rec.len() != header.len() {
                return Err(DataError::parse(path, line, format!("row has {} fields, the header has {}", rec.len(), header.len())));
            }
            rows.push((line, rec.iter().map(|s| s.to_string()).collect()));
        }
        if rows.is_empty() {
            return Err(DataError::format(path, "no data rows after the header"));
        }
        Ok(Table { path: path.to_path_buf(), header, rows })
    }

    /// Index of a column by exact header name.
    pub fn col(&self, name: &str) -> Result<usize> {
        self.header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| DataError::format(&self.path, format!("missing column `{name}` (header: {})", self.header.join(","))))
    }

    /// Parses one cell as a finite number.
    pub fn num(&self, row: usize, col: usize) -> Result<f32> {
        let (line, cells) = &self.rows[row];
        let s = &cells[col];
        let v: f32 = s.parse().map_err(|_| DataError::parse(&self.path, *line, format!("column `{}`: `{s}` is not a number", self.header[col])))?;
        if !v.is_finite() {
            return Err(DataError::parse(&self.path, *line, format!("column `{}`: non-finite value `{s}`", self.header[col])));
        }
        Ok(v)
    }

    /// The named columns as one row-major `[rows, cols]` matrix.
    pub fn matrix(&self, cols: &[usize]) -> Result<Vec<f32>> {
        let mut out = Vec::with_capacity(self.rows.len() * cols.len());
        for r in 0..self.rows.len() {
            for &c in cols {
                out.push(self.num(r, c)?);
            }
        }
        Ok(out)
    }

    pub fn column(&self, col: usize) -> Result<Vec<f32>> {
        self.matrix(&[col])
    }

    pub fn cell(&self, row: usize, col: usize) -> &str {
        &self.rows[row].1[col]
    }
}

/// The entries of `dir`, sorted by path (loaders of folder layouts list runs and classes with it).
pub(crate) fn read_dir_sorted(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut v: Vec<_> = std::fs::read_dir(dir).map_err(|e| DataError::io(dir, e))?.filter_map(|e| e.ok().map(|e| e.path())).collect();
    v.sort();
    Ok(v)
}

fn csv_err(path: &Path, e: csv::Error) -> DataError {
    match e.position() {
        Some(p) => DataError::parse(path, p.line() as usize, e.to_string()),
        None => DataError::format(path, e.to_string()),
    }
}

/// Linear interpolation of a multi-channel signal sampled at `src_t` onto the times `dst_t`
/// (held constant beyond the ends). `src` is row-major `[src_t.len(), channels]`.
pub fn resample_linear(src_t: &[f32], src: &[f32], channels: usize, dst_t: &[f32]) -> Vec<f32> {
    let mut out = Vec::with_capacity(dst_t.len() * channels);
    let n = src_t.len();
    let mut j = 0;
    for &t in dst_t {
        while j + 1 < n && src_t[j + 1] <= t {
            j += 1;
        }
        if t <= src_t[0] || n == 1 {
            out.extend_from_slice(&src[..channels]);
        } else if j + 1 >= n {
            out.extend_from_slice(&src[(n - 1) * channels..n * channels]);
        } else {
            let (t0, t1) = (src_t[j], src_t[j + 1]);
            let w = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
            for c in 0..channels {
                let a = src[j * channels + c];
                let b = src[(j + 1) * channels + c];
                out.push(a + w * (b - a));
            }
        }
    }
    out
}

/// The latest value strictly before each of the times `dst_t` (the first value up to the first
/// time): a causal resampling, what a live system knows at each instant. Strictly: a message
/// stamped with the row's own instant may arrive after the row (another sensor, another
/// writer), so it is not used, live or offline.
pub fn resample_hold(src_t: &[f32], src: &[f32], channels: usize, dst_t: &[f32]) -> Vec<f32> {
    let mut out = Vec::with_capacity(dst_t.len() * channels);
    let mut j = 0;
    for &t in dst_t {
        while j + 1 < src_t.len() && src_t[j + 1] < t {
            j += 1;
        }
        out.extend_from_slice(&src[j * channels..(j + 1) * channels]);
    }
    out
}

/// Requires strictly increasing time stamps.
pub fn check_increasing(table: &Table, times: &[f32], col: usize) -> Result<()> {
    for i in 1..times.len() {
        if times[i] <= times[i - 1] {
            return Err(DataError::parse(
                &table.path,
                table.rows[i].0,
                format!("column `{}` must increase: {} after {}", table.header[col], times[i], times[i - 1]),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resample_interpolates_and_clamps() {
        let t = [0.0, 1.0, 2.0];
        let v = [0.0, 10.0, 1.0, 20.0, 2.0, 30.0];
        let out = resample_linear(&t, &v, 2, &[-1.0, 0.5, 1.5, 5.0]);
        assert_eq!(out, vec![0.0, 10.0, 0.5, 15.0, 1.5, 25.0, 2.0, 30.0]);
    }
}
