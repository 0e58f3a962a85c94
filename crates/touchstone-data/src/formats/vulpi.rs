//! Vulpi et al. (2021) wheeled-UGV terrain recordings, as laid out by BorealTC.
//!
//! `PATH/<CLASS>/imu_N.csv` (`time,wx,wy,wz,ax,ay,az`, ~50 Hz) paired with `pro_N.csv`
//! (`time,velL,velR,curL,curR`, ~15 Hz). Columns are read by header name. The wheel service is
//! linearly resampled onto the IMU clock; each run is cut into `partition` s pieces (default 5,
//! the group id, so no window of a piece is on both sides of a split) and each piece into
//! `window` s windows (default 1.7) every `stride` s (default 0.1), the published protocol.

use super::csvutil::{check_increasing, read_dir_sorted, Table};
use super::windows::{self, Part, Series, Windowing};
use crate::dataset::Dataset;
use crate::error::{DataError, Result};
use crate::spec::DataSpec;

const IMU_COLS: [&str; 6] = ["wx", "wy", "wz", "ax", "ay", "az"];
const WHEEL_COLS: [&str; 4] = ["velL", "velR", "curL", "curR"];

/// Loads `vulpi:PATH` (see the module docs for the layout and options).
pub fn load(spec: &DataSpec) -> Result<Dataset> {
    spec.check_options(&super::load_options("vulpi"))?;
    let w = Windowing::from_spec(spec)?;
    let root = &spec.path;
    let mut classes: Vec<String> =
        read_dir_sorted(root)?.into_iter().filter(|p| p.is_dir()).filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned())).collect();
    classes.sort();
    if classes.is_empty() {
        return Err(DataError::format(root, "expected one sub-folder per terrain class"));
    }
    let mut samples = Vec::new();
    // Each run's median wheel interval: the wheel stream's rate is computed, not assumed.
    let mut wheel_dts = vec![Vec::new()];
    let mut imu_dts = Vec::new();
    for (ci, class) in classes.iter().enumerate() {
        let dir = root.join(class);
        // Run ids are paired by their literal text (`imu_01.csv` with `pro_01.csv`, as other
        // recordings in this layout name them), ordered by number, then by text.
        let mut runs: Vec<(u64, String)> = read_dir_sorted(&dir)?
            .iter()
            .filter_map(|p| {
                let id = p.file_name()?.to_str()?.strip_prefix("imu_")?.strip_suffix(".csv")?;
                Some((id.parse().ok().filter(|_| id.bytes().all(|b| b.is_ascii_digit()))?, id.to_string()))
            })
            .collect();
        runs.sort();
        if runs.is_empty() {
            return Err(DataError::format(&dir, "no imu_N.csv files"));
        }
        // `imu_02.csv` beside `imu_2.csv` is one run number twice: most likely a copy, which would
        // put the same windows on both sides of a split.
        if let Some(pair) = runs.windows(2).find(|pair| pair[0].0 == pair[1].0) {
            return Err(DataError::format(
                &dir,
                format!("imu_{}.csv and imu_{}.csv are both run {}: keep one (or number them apart)", pair[0].1, pair[1].1, pair[0].0),
            ));
        }
        for (_, run) in runs {
            let imu_p = dir.join(format!("imu_{run}.csv"));
            let pro_p = dir.join(format!("pro_{run}.csv"));
            if !pro_p.exists() {
                return Err(DataError::format(&pro_p, format!("missing: {} has no wheel file", imu_p.display())));
            }
            let imu = series(&imu_p, &IMU_COLS, "rows")?;
            let wheel = series(&pro_p, &WHEEL_COLS, "wheel rows")?;
            wheel_dts[0].push(windows::median_dt(&wheel.t));
            imu_dts.push(windows::median_dt(&imu.t));
            windows::cut_run(&w, spec, &imu, &[wheel], &|_, _| Some(ci), &format!("{class}/run{run}"), &mut samples)?;
        }
    }
    let names = |cols: &[&str]| cols.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let imu = Part { name: "imu".into(), channel_names: names(&IMU_COLS) };
    let wheel = Part { name: "wheel".into(), channel_names: names(&WHEEL_COLS) };
    Ok(windows::assemble("vulpi", samples, classes, imu, vec![wheel], w.native, &mut imu_dts, &mut wheel_dts))
}

/// A CSV run: its increasing `time` column and the named value columns.
fn series(path: &std::path::Path, cols: &[&str], unit: &'static str) -> Result<Series> {
    let table = Table::read(path)?;
    let tc = table.col("time")?;
    let t = table.column(tc)?;
    check_increasing(&table, &t, tc)?;
    let idx = cols.iter().map(|c| table.col(c)).collect::<Result<Vec<_>>>()?;
    Ok(Series { t, v: table.matrix(&idx)?, channels: cols.len(), source: path.display().to_string(), unit })
}
