//! Pictures beside the reports: confusion matrices (PNG) and simple line/scatter charts.

use crate::error::{DataError, Result};
use plotters::prelude::*;
use std::path::Path;

fn plot_err(path: &Path, e: impl std::fmt::Display) -> DataError {
    DataError::format(path, format!("cannot draw: {e}"))
}

/// A row-normalised confusion matrix heat map with counts and percentages in each cell.
pub fn confusion_png(path: &Path, confusion: &[Vec<usize>], class_names: &[String], title: &str) -> Result<()> {
    let k = class_names.len().max(1);
    let cell = if k > 20 { 24 } else { 64 };
    let label_w = 12 * class_names.iter().map(|c| c.len()).max().unwrap_or(4).min(24) as u32 + 20;
    let w = label_w + cell * k as u32 + 40;
    let h = label_w + cell * k as u32 + 60;
    // plotters picks the image format from the extension, so the temporary file keeps `.png`.
    let tmp = crate::io::temp_path(path).with_extension("tmp.png");
    if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))?;
    }
    {
            let root = BitMapBackend::new(&tmp, (w, h)).into_drawing_area();
            root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
            root.draw(&Text::new(title.to_string(), (10, 10), ("sans-serif", 18).into_font()))
                .map_err(|e| plot_err(path, e))?;
            let x0 = label_w as i32;
            let y0 = 40;
            for (r, row) in confusion.iter().enumerate() {
                let total: usize = row.iter().sum();
                for (c, &v) in row.iter().enumerate() {
                    let frac = if total > 0 { v as f64 / total as f64 } else { 0.0 };
                    let shade = (255.0 * (1.0 - frac)) as u8;
                    let (xa, ya) = (x0 + c as i32 * cell as i32, y0 + r as i32 * cell as i32);
                    root.draw(&Rectangle::new(
                        [(xa, ya), (xa + cell as i32, ya + cell as i32)],
                        RGBColor(shade, shade, 255).filled(),
                    ))
                    .map_err(|e| plot_err(path, e))?;
                    if cell >= 48 {
                        let color = if frac > 0.5 { WHITE } else { BLACK };
                        let style = ("sans-serif", 13).into_font().color(&color);
                        root.draw(&Text::new(format!("{v}"), (xa + 6, ya + 10), style.clone()))
                            .map_err(|e| plot_err(path, e))?;
                        root.draw(&Text::new(format!("{:.0}%", 100.0 * frac), (xa + 6, ya + 32), style))
                            .map_err(|e| plot_err(path, e))?;
                    }
                }
                let name: String = class_names[r].chars().take(24).collect();
                root.draw(&Text::new(name, (6, y0 + r as i32 * cell as i32 + cell as i32 / 3), ("sans-serif", 13).into_font()))
                    .map_err(|e| plot_err(path, e))?;
            }
            for (c, name) in class_names.iter().enumerate() {
                let name: String = name.chars().take(24).collect();
                let style = ("sans-serif", 13).into_font().transform(FontTransform::Rotate90);
                root.draw(&Text::new(name, (x0 + c as i32 * cell as i32 + cell as i32 / 2, y0 + (cell * k as u32) as i32 + 6), style))
                    .map_err(|e| plot_err(path, e))?;
            }
            root.draw(&Text::new("rows: true class, columns: predicted", (x0, h as i32 - 18), ("sans-serif", 12).into_font()))
                .map_err(|e| plot_err(path, e))?;
            root.present().map_err(|e| plot_err(path, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| DataError::io(path, e))
}
