//! Pictures beside the reports: confusion matrices (PNG) and simple line/scatter charts.
//!
//! Text is drawn with plotters' pure-Rust `ab_glyph` renderer from DejaVu Sans embedded in the
//! binary (the `dejavu` crate): no fontconfig, freetype or system fonts are needed.

use plotters::prelude::*;
use std::path::Path;
use touchstone_data::{io, DataError, Result};

/// Registers the embedded font as plotters' `sans-serif` once per process.
fn register_fonts() -> Result<()> {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular()).is_ok()
            && plotters::style::register_font("sans-serif", FontStyle::Bold, dejavu::sans::bold()).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(DataError::invalid("the embedded DejaVu Sans font did not parse".to_string()))
    }
}

/// The temporary file a picture is drawn into before the rename (plotters picks the format
/// from the extension, so it keeps `.png`), its folder created.
fn png_temp(path: &Path) -> Result<std::path::PathBuf> {
    register_fonts()?;
    if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))?;
    }
    Ok(io::temp_path(path).with_extension("tmp.png"))
}

fn plot_err(path: &Path, e: impl std::fmt::Display) -> DataError {
    DataError::format(path, format!("cannot draw: {e}"))
}

/// One cell of a [`heatmap_png`]: its shade in [0, 1] (0 white, 1 full colour) and its text lines.
pub struct Cell {
    /// Colour intensity in [0, 1].
    pub shade: f64,
    /// Lines of text drawn in the cell.
    pub text: Vec<String>,
}

/// A labelled grid of shaded cells (confusion matrices, accuracy over scenario × degraded
/// modalities, modality weights per condition), with a footnote under it. Written to a temporary
/// file, then renamed.
pub fn heatmap_png(path: &Path, title: &str, row_labels: &[String], col_labels: &[String], cells: &[Vec<Cell>], footnote: &str) -> Result<()> {
    let (rows, cols) = (row_labels.len().max(1), col_labels.len().max(1));
    let cell = if rows.max(cols) > 20 { 24 } else { 64 };
    let cell_w = if cell >= 48 { cell.max(8 * col_labels.iter().map(|c| c.len()).max().unwrap_or(0).min(16) as u32 + 8) } else { cell };
    let text_w = |labels: &[String]| 7 * labels.iter().map(|c| c.chars().count()).max().unwrap_or(4).min(32) as u32 + 20;
    let label_w = text_w(row_labels);
    let label_h = if cell_w > cell { 30 } else { text_w(col_labels) };
    let w = (label_w + cell_w * cols as u32 + 40).max(9 * title.chars().count() as u32 + 20).max(label_w + 7 * footnote.chars().count() as u32 + 20);
    let h = label_h + cell * rows as u32 + 70;
    let tmp = png_temp(path)?;
    {
        let root = BitMapBackend::new(&tmp, (w, h)).into_drawing_area();
        let e = |err| plot_err(path, err);
        root.fill(&WHITE).map_err(e)?;
        root.draw(&Text::new(title.to_string(), (10, 10), ("sans-serif", 18).into_font())).map_err(e)?;
        let (x0, y0) = (label_w as i32, 40);
        let (cw, ch) = (cell_w as i32, cell as i32);
        for (r, row) in cells.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                let frac = v.shade.clamp(0.0, 1.0);
                let shade = (255.0 * (1.0 - frac)) as u8;
                let (xa, ya) = (x0 + c as i32 * cw, y0 + r as i32 * ch);
                root.draw(&Rectangle::new([(xa, ya), (xa + cw, ya + ch)], RGBColor(shade, shade, 255).filled())).map_err(e)?;
                if cell >= 48 {
                    let color = if frac > 0.5 { WHITE } else { BLACK };
                    let style = ("sans-serif", 13).into_font().color(&color);
                    for (k, line) in v.text.iter().enumerate() {
                        root.draw(&Text::new(line.clone(), (xa + 6, ya + 10 + 22 * k as i32), style.clone())).map_err(e)?;
                    }
                }
            }
            let name: String = row_labels.get(r).map(|l| l.chars().take(32).collect()).unwrap_or_default();
            root.draw(&Text::new(name, (6, y0 + r as i32 * ch + ch / 3), ("sans-serif", 13).into_font())).map_err(e)?;
        }
        let y_cols = y0 + (cell * rows as u32) as i32 + 6;
        for (c, name) in col_labels.iter().enumerate() {
            let name: String = name.chars().take(32).collect();
            if cell_w > cell {
                root.draw(&Text::new(name, (x0 + c as i32 * cw + 4, y_cols), ("sans-serif", 13).into_font())).map_err(e)?;
            } else {
                let style = ("sans-serif", 13).into_font().transform(FontTransform::Rotate90);
                root.draw(&Text::new(name, (x0 + c as i32 * cw + cw / 2, y_cols), style)).map_err(e)?;
            }
        }
        root.draw(&Text::new(footnote.to_string(), (x0, h as i32 - 18), ("sans-serif", 12).into_font())).map_err(e)?;
        root.present().map_err(e)?;
    }
    std::fs::rename(&tmp, path).map_err(|e| DataError::io(path, e))
}

/// The most classes a confusion matrix is drawn (and tabled in Markdown) for: above it the
/// picture would be tens of thousands of pixels wide (5,000 classes made plotters ask for
/// gigabytes and panic); the matrix is still in `report.json`.
pub const MAX_CONFUSION_CLASSES: usize = 100;

/// A row-normalised confusion matrix heat map with counts and percentages in each cell; nothing
/// (and a note) above [`MAX_CONFUSION_CLASSES`].
pub fn confusion_png(path: &Path, confusion: &[Vec<usize>], class_names: &[String], title: &str) -> Result<()> {
    if confusion.len() > MAX_CONFUSION_CLASSES {
        touchstone_data::note!(
            "note: {} classes: no {} above {MAX_CONFUSION_CLASSES} classes (the matrix is in report.json)",
            confusion.len(),
            path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
        );
        return Ok(());
    }
    let cells: Vec<Vec<Cell>> = confusion
        .iter()
        .map(|row| {
            let total: usize = row.iter().sum();
            row.iter()
                .map(|&v| {
                    let frac = if total > 0 { v as f64 / total as f64 } else { 0.0 };
                    Cell { shade: frac, text: vec![format!("{v}"), format!("{:.0}%", 100.0 * frac)] }
                })
                .collect()
        })
        .collect();
    heatmap_png(path, title, class_names, class_names, &cells, "rows: true class, columns: predicted")
}

/// One named series of a line chart.
pub struct Series {
    /// The legend's name.
    pub name: String,
    /// (x, y) points, drawn in order.
    pub points: Vec<(f64, f64)>,
}

/// A line chart with markers, one colour per series (e.g. accuracy against noise level per
/// modality). Written to a temporary file, then renamed.
pub fn line_chart_png(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[Series], y_range: Option<(f64, f64)>) -> Result<()> {
    let tmp = png_temp(path)?;
    let all = series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in all {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        return Err(DataError::invalid(format!("{}: no points to draw", path.display())));
    }
    if x1 - x0 < 1e-12 {
        x1 = x0 + 1.0;
    }
    let (y0, y1) = y_range.unwrap_or((y0 - 0.05 * (y1 - y0).max(1e-9), y1 + 0.05 * (y1 - y0).max(1e-9)));
    {
        let root = BitMapBackend::new(&tmp, (800, 500)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| plot_err(path, e))?;
        chart.configure_mesh().x_desc(x_label).y_desc(y_label).draw().map_err(|e| plot_err(path, e))?;
        for (i, s) in series.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            chart
                .draw_series(LineSeries::new(s.points.iter().copied(), color.stroke_width(2)))
                .map_err(|e| plot_err(path, e))?
                .label(s.name.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
            chart.draw_series(s.points.iter().map(|&p| Circle::new(p, 4, color.filled()))).map_err(|e| plot_err(path, e))?;
        }
        chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(|e| plot_err(path, e))?;
        root.present().map_err(|e| plot_err(path, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| DataError::io(path, e))
}

/// Horizontal bars ranked top to bottom, each `(label, value, sd)` with a ± SD whisker (a
/// sweep's points by mean accuracy). Written to a temporary file, then renamed.
pub fn ranked_bars_png(path: &Path, title: &str, x_label: &str, bars: &[(String, f64, f64)]) -> Result<()> {
    let tmp = png_temp(path)?;
    if bars.is_empty() {
        return Err(DataError::invalid(format!("{}: no bars to draw", path.display())));
    }
    let n = bars.len();
    let hi = bars.iter().map(|b| b.1 + b.2).fold(0.0f64, f64::max).max(1e-9);
    let (x0, x1) = (0.0, if hi <= 1.0 { 1.0 } else { hi * 1.05 });
    let longest = bars.iter().map(|b| b.0.chars().count()).max().unwrap_or(0) as u32;
    {
        let root = BitMapBackend::new(&tmp, (900, (120 + 32 * n as u32).max(260))).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size((longest * 7 + 20).min(420))
            .build_cartesian_2d(x0..x1, -0.5..(n as f64 - 0.5))
            .map_err(|e| plot_err(path, e))?;
        // Row i (rank i + 1) sits at y = n - 1 - i: the best on top.
        let label = |y: &f64| {
            let i = n as f64 - 1.0 - y.round();
            if (y - y.round()).abs() < 1e-6 && i >= 0.0 && (i as usize) < n {
                bars[i as usize].0.clone()
            } else {
                String::new()
            }
        };
        chart.configure_mesh().x_desc(x_label).y_labels(n.max(1)).y_label_formatter(&label).disable_y_mesh().draw().map_err(|e| plot_err(path, e))?;
        for (i, (_, v, sd)) in bars.iter().enumerate() {
            let y = (n - 1 - i) as f64;
            let color = Palette99::pick(i).to_rgba();
            chart
                .draw_series(std::iter::once(Rectangle::new([(x0, y - 0.35), (*v, y + 0.35)], color.mix(0.7).filled())))
                .map_err(|e| plot_err(path, e))?;
            let (lo, up) = ((v - sd).max(x0), v + sd);
            let whisker = vec![
                PathElement::new(vec![(lo, y), (up, y)], BLACK.stroke_width(2)),
                PathElement::new(vec![(lo, y - 0.15), (lo, y + 0.15)], BLACK.stroke_width(2)),
                PathElement::new(vec![(up, y - 0.15), (up, y + 0.15)], BLACK.stroke_width(2)),
            ];
            chart.draw_series(whisker).map_err(|e| plot_err(path, e))?;
        }
        root.present().map_err(|e| plot_err(path, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| DataError::io(path, e))
}

/// A labelled scatter plot, optionally with a log-scale x axis (accuracy against latency or
/// parameters, as the thesis's figures 6.1-6.2).
pub fn scatter_png(path: &Path, title: &str, x_label: &str, y_label: &str, points: &[(String, f64, f64)], log_x: bool) -> Result<()> {
    let tmp = png_temp(path)?;
    let pts: Vec<&(String, f64, f64)> = points.iter().filter(|p| p.1.is_finite() && p.2.is_finite() && (!log_x || p.1 > 0.0)).collect();
    if pts.is_empty() {
        return Err(DataError::invalid(format!("{}: no points to draw", path.display())));
    }
    let (x0, x1) = pts.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
    let (y0, y1) = pts.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.2), b.max(p.2)));
    let (y0, y1) = ((y0 - 0.05).max(0.0), (y1 + 0.05).min(1.05));
    {
        let root = BitMapBackend::new(&tmp, (800, 550)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
        let mut builder = ChartBuilder::on(&root);
        builder.caption(title, ("sans-serif", 20)).margin(20).x_label_area_size(45).y_label_area_size(60);
        macro_rules! draw {
            ($chart:expr) => {{
                let mut chart = $chart.map_err(|e| plot_err(path, e))?;
                chart.configure_mesh().x_desc(x_label).y_desc(y_label).draw().map_err(|e| plot_err(path, e))?;
                for (i, p) in pts.iter().enumerate() {
                    let color = Palette99::pick(i).to_rgba();
                    chart.draw_series(std::iter::once(Circle::new((p.1, p.2), 6, color.filled()))).map_err(|e| plot_err(path, e))?;
                    chart
                        .draw_series(std::iter::once(Text::new(p.0.clone(), (p.1, p.2), ("sans-serif", 14).into_font())))
                        .map_err(|e| plot_err(path, e))?;
                }
            }};
        }
        if log_x {
            draw!(builder.build_cartesian_2d(((x0 / 2.0)..(x1 * 2.0)).log_scale(), y0..y1));
        } else {
            let pad = (x1 - x0).max(1e-9) * 0.1;
            draw!(builder.build_cartesian_2d((x0 - pad)..(x1 + pad), y0..y1));
        }
        root.present().map_err(|e| plot_err(path, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| DataError::io(path, e))
}

/// Predicted against true values (one dot per sample) with the identity line, for regression
/// reports. Written to a temporary file, then renamed.
pub fn predicted_vs_true_png(path: &Path, title: &str, unit: &str, pairs: &[(f64, f64)]) -> Result<()> {
    let tmp = png_temp(path)?;
    let finite: Vec<(f64, f64)> = pairs.iter().copied().filter(|(a, b)| a.is_finite() && b.is_finite()).collect();
    if finite.is_empty() {
        return Err(DataError::invalid(format!("{}: no points to draw", path.display())));
    }
    let (lo, hi) = finite.iter().fold((f64::MAX, f64::MIN), |(l, h), &(a, b)| (l.min(a).min(b), h.max(a).max(b)));
    let pad = (hi - lo).max(1e-9) * 0.05;
    let (lo, hi) = (lo - pad, hi + pad);
    {
        let root = BitMapBackend::new(&tmp, (650, 600)).into_drawing_area();
        let e = |err| plot_err(path, err);
        root.fill(&WHITE).map_err(e)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(lo..hi, lo..hi)
            .map_err(e)?;
        chart.configure_mesh().x_desc(format!("true {unit}")).y_desc(format!("predicted {unit}")).draw().map_err(e)?;
        chart.draw_series(LineSeries::new([(lo, lo), (hi, hi)], BLACK.mix(0.5).stroke_width(1))).map_err(e)?;
        let dot = Palette99::pick(0).mix(0.5).filled();
        chart.draw_series(finite.iter().map(|&(t, p)| Circle::new((t, p), 2, dot))).map_err(e)?;
        root.present().map_err(e)?;
    }
    std::fs::rename(&tmp, path).map_err(|e| DataError::io(path, e))
}

/// A colour per category that stays distinct for dozens of categories (hue wheel, three
/// lightness bands).
fn category_colour(c: usize, n: usize) -> RGBColor {
    let band = c % 3;
    let hue = (c as f64 / n.max(1) as f64 + band as f64 * 0.11) % 1.0;
    let l = [0.45, 0.62, 0.32][band];
    let (r, g, b) = HSLColor(hue, 0.75, l).rgb();
    RGBColor(r, g, b)
}

/// Points in the plane coloured by category (t-SNE of an embedding, by cluster or by true
/// class); a legend when there are at most 12 categories. Written to a temporary file, then renamed.
pub fn category_scatter_png(path: &Path, title: &str, xy: &[(f64, f64)], category: &[usize], names: &[String]) -> Result<()> {
    if xy.len() != category.len() || xy.is_empty() {
        return Err(DataError::invalid(format!("{}: {} points for {} categories", path.display(), xy.len(), category.len())));
    }
    let tmp = png_temp(path)?;
    let (x0, x1) = xy.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (y0, y1) = xy.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
    let (px, py) = ((x1 - x0).max(1e-9) * 0.03, (y1 - y0).max(1e-9) * 0.03);
    let n = names.len().max(category.iter().max().map_or(1, |m| m + 1));
    {
        let root = BitMapBackend::new(&tmp, (760, 720)).into_drawing_area();
        let e = |err| plot_err(path, err);
        root.fill(&WHITE).map_err(e)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(15)
            .x_label_area_size(30)
            .y_label_area_size(40)
            .build_cartesian_2d((x0 - px)..(x1 + px), (y0 - py)..(y1 + py))
            .map_err(e)?;
        chart.configure_mesh().disable_mesh().draw().map_err(e)?;
        for c in 0..n {
            let colour = category_colour(c, n);
            let s = chart
                .draw_series(xy.iter().zip(category).filter(|(_, &k)| k == c).map(|(&p, _)| Circle::new(p, 2, colour.mix(0.8).filled())))
                .map_err(e)?;
            if n <= 12 {
                let name = names.get(c).cloned().unwrap_or_else(|| c.to_string());
                s.label(name).legend(move |(x, y)| Circle::new((x + 8, y), 4, colour.filled()));
            }
        }
        if n <= 12 {
            chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(e)?;
        }
        root.present().map_err(e)?;
    }
    std::fs::rename(&tmp, path).map_err(|e| DataError::io(path, e))
}

/// The classic silhouette plot: each cluster's per-sample silhouettes sorted and drawn as
/// horizontal bars, clusters stacked, with the mean as a dashed line.
pub fn silhouette_png(path: &Path, title: &str, values: &[f64], labels: &[usize]) -> Result<()> {
    if values.len() != labels.len() || values.is_empty() {
        return Err(DataError::invalid(format!("{}: {} silhouettes for {} labels", path.display(), values.len(), labels.len())));
    }
    let tmp = png_temp(path)?;
    let k = labels.iter().max().map_or(1, |m| m + 1);
    let gap = (values.len() / 50).max(2);
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    let lo = values.iter().copied().fold(0.0f64, f64::min).max(-1.0) - 0.05;
    let height = values.len() + gap * (k + 1);
    {
        let root = BitMapBackend::new(&tmp, (700, 700)).into_drawing_area();
        let e = |err| plot_err(path, err);
        root.fill(&WHITE).map_err(e)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(lo..1.0f64, 0..height)
            .map_err(e)?;
        chart.configure_mesh().disable_y_mesh().y_label_formatter(&|_| String::new()).x_desc("silhouette").y_desc("cluster").draw().map_err(e)?;
        let mut y = gap;
        for c in 0..k {
            let mut v: Vec<f64> = values.iter().zip(labels).filter(|(_, &l)| l == c).map(|(&s, _)| s).collect();
            if v.is_empty() {
                continue;
            }
            v.sort_by(f64::total_cmp);
            let colour = category_colour(c, k);
            chart.draw_series(v.iter().enumerate().map(|(i, &s)| Rectangle::new([(0.0, y + i), (s, y + i + 1)], colour.filled()))).map_err(e)?;
            y += v.len() + gap;
        }
        chart.draw_series(LineSeries::new([(mean, 0), (mean, height)], RED.stroke_width(2))).map_err(e)?;
        root.present().map_err(e)?;
    }
    std::fs::rename(&tmp, path).map_err(|e| DataError::io(path, e))
}
