//! Vulpi et al. (2021) wheeled-UGV terrain recordings, as laid out by BorealTC.
//!
//! `PATH/<CLASS>/imu_N.csv` (`time,wx,wy,wz,ax,ay,az`, ~50 Hz) paired with `pro_N.csv`
//! (`time,velL,velR,curL,curR`, ~15 Hz). Columns are read by header name. The wheel service is
//! linearly resampled onto the IMU clock; each run is cut into `partition` s pieces (default 5,
//! the group id, so no window of a piece is on both sides of a split) and each piece into
//! `window` s windows (default 1.7) every `stride` s (default 0.1), the published protocol.

use super::csvutil::{check_increasing, read_dir_sorted, resample_linear, Table};
use crate::dataset::{Dataset, Modality, Sample, Signal, Target, TaskKind};
use crate::error::{DataError, Result};
use crate::spec::DataSpec;

const IMU_COLS: [&str; 6] = ["wx", "wy", "wz", "ax", "ay", "az"];
const WHEEL_COLS: [&str; 4] = ["velL", "velR", "curL", "curR"];

pub fn load(spec: &DataSpec) -> Result<Dataset> {
    spec.check_options(&["partition", "window", "stride", "rates"])?;
    let native = match spec.option("rates").unwrap_or("resampled") {
        "resampled" => false,
        "native" => true,
        other => return Err(DataError::Spec { spec: spec.raw().into(), msg: format!("rates=`{other}`: expected resampled or native") }),
    };
    let partition_s: f32 = spec.option_parse("partition", 5.0)?;
    let window_s: f32 = spec.option_parse("window", 1.7)?;
    let stride_s: f32 = spec.option_parse("stride", 0.1)?;
    if !(window_s.is_finite() && stride_s.is_finite() && partition_s.is_finite() && window_s > 0.0 && stride_s > 0.0 && partition_s >= window_s) {
        return Err(DataError::Spec { spec: spec.raw().into(), msg: format!("partition={partition_s}, window={window_s}, stride={stride_s}: need finite values with window > 0, stride > 0 and partition >= window") });
    }
    let root = &spec.path;
    let mut classes: Vec<String> =
        read_dir_sorted(root)?.into_iter().filter(|p| p.is_dir()).filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned())).collect();
    classes.sort();
    if classes.is_empty() {
        return Err(DataError::format(root, "expected one sub-folder per terrain class"));
    }
    let mut samples = Vec::new();
    // Each run's median wheel interval: the wheel stream's rate is computed, not assumed.
    let mut wheel_dts = Vec::new();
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
        if let Some(w) = runs.windows(2).find(|w| w[0].0 == w[1].0) {
            return Err(DataError::format(
                &dir,
                format!("imu_{}.csv and imu_{}.csv are both run {}: keep one (or number them apart)", w[0].1, w[1].1, w[0].0),
            ));
        }
        for (_, run) in runs {
            let imu_p = dir.join(format!("imu_{run}.csv"));
            let pro_p = dir.join(format!("pro_{run}.csv"));
            if !pro_p.exists() {
                return Err(DataError::format(&pro_p, format!("missing: {} has no wheel file", imu_p.display())));
            }
            let imu = Table::read(&imu_p)?;
            let pro = Table::read(&pro_p)?;
            let (ti, tp) = (imu.col("time")?, pro.col("time")?);
            let imu_t = imu.column(ti)?;
            let pro_t = pro.column(tp)?;
            check_increasing(&imu, &imu_t, ti)?;
            check_increasing(&pro, &pro_t, tp)?;
            let imu_cols = IMU_COLS.iter().map(|c| imu.col(c)).collect::<Result<Vec<_>>>()?;
            let pro_cols = WHEEL_COLS.iter().map(|c| pro.col(c)).collect::<Result<Vec<_>>>()?;
            let imu_v = imu.matrix(&imu_cols)?;
            let pro_v = pro.matrix(&pro_cols)?;
            check_covers(&pro_p, &pro_t, &imu_p, &imu_t)?;
            let n = imu_t.len();
            let run_signal = if native {
                Signal::new(imu_v, 6)
            } else {
                let wheel = resample_linear(&pro_t, &pro_v, 4, &imu_t);
                let mut merged = Vec::with_capacity(n * 10);
                for t in 0..n {
                    merged.extend_from_slice(&imu_v[t * 6..t * 6 + 6]);
                    merged.extend_from_slice(&wheel[t * 4..t * 4 + 4]);
                }
                Signal::new(merged, 10)
            };
            let wheel_signal = Signal::new(pro_v, 4);
            wheel_dts.push(median_dt(&pro_t));
            let dt = median_dt(&imu_t);
            let part = (partition_s / dt).round() as usize;
            let win = (window_s / dt).round() as usize;
            // A stride beyond the partition gives one window per partition, as the partition's length does.
            let stride = ((stride_s / dt).round() as usize).clamp(1, part.max(1));
            if win < 2 || dt.is_nan() || dt <= 0.0 {
                return Err(DataError::Spec {
                    spec: spec.raw().into(),
                    msg: format!(
                        "window={window_s} s is {win} steps of {}'s median interval ({dt} s): at least 2 are needed (is `time` in seconds?)",
                        imu_p.display()
                    ),
                });
            }
            for (pi, p0) in (0..n).step_by(part).enumerate() {
                let p1 = (p0 + part).min(n);
                if p1 - p0 < win {
                    continue;
                }
                let group = format!("{class}/run{run}/part{pi}");
                let mut s = p0;
                while s + win <= p1 {
                    let streams = if native {
                        // The wheel rows inside [first IMU time, last IMU time + dt).
                        let (t0, t1) = (imu_t[s], imu_t[s + win - 1] + dt);
                        let a = pro_t.partition_point(|&t| t < t0);
                        let b = pro_t.partition_point(|&t| t < t1);
                        if b <= a {
                            return Err(DataError::format(
                                &pro_p,
                                format!("no wheel rows between {t0:.2} s and {t1:.2} s (window of {})", imu_p.display()),
                            ));
                        }
                        vec![wheel_signal.slice(a, b)]
                    } else {
                        Vec::new()
                    };
                    samples.push(Sample {
                        signal: run_signal.slice(s, s + win),
                        target: Target::Class(ci),
                        group: Some(group.clone()),
                        partition: None,
                        streams,
                    });
                    s += stride;
                }
            }
        }
    }
    let wheel_names: Vec<String> = WHEEL_COLS.iter().map(|s| s.to_string()).collect();
    let imu_names = IMU_COLS.iter().map(|s| s.to_string());
    if native {
        return Ok(Dataset {
            name: "vulpi".into(),
            samples,
            channel_names: imu_names.collect(),
            modalities: vec![Modality { name: "imu".into(), channels: (0..6).collect() }],
            class_names: classes,
            task: TaskKind::Classification,
            streams: vec![crate::dataset::Stream {
                name: "wheel".into(),
                channel_names: wheel_names,
                rate_hz: wheel_rate_hz(&mut wheel_dts),
                image: None,
            }],
        });
    }
    Ok(Dataset {
        name: "vulpi".into(),
        samples,
        channel_names: imu_names.chain(wheel_names).collect(),
        modalities: vec![Modality { name: "imu".into(), channels: (0..6).collect() }, Modality { name: "wheel".into(), channels: (6..10).collect() }],
        class_names: classes,
        task: TaskKind::Classification,
        streams: Vec::new(),
    })
}

fn median_dt(t: &[f32]) -> f32 {
    let mut d: Vec<f32> = t.windows(2).map(|w| w[1] - w[0]).collect();
    d.sort_by(|a, b| a.total_cmp(b));
    d.get(d.len() / 2).copied().unwrap_or(0.02)
}

/// Most seconds the wheel service may start after, or end before, the IMU: beyond it the
/// resampled wheel channels would be constant extrapolations, not measurements.
const MAX_WHEEL_GAP_S: f32 = 1.0;

/// The wheel rows must span the IMU's time (within [`MAX_WHEEL_GAP_S`]) with at least two rows.
fn check_covers(pro_p: &std::path::Path, pro_t: &[f32], imu_p: &std::path::Path, imu_t: &[f32]) -> Result<()> {
    let (Some(&p0), Some(&p1), Some(&i0), Some(&i1)) = (pro_t.first(), pro_t.last(), imu_t.first(), imu_t.last()) else {
        return Err(DataError::format(pro_p, "no rows"));
    };
    if pro_t.len() < 2 || p0 - i0 > MAX_WHEEL_GAP_S || i1 - p1 > MAX_WHEEL_GAP_S {
        return Err(DataError::format(
            pro_p,
            format!(
                "{} wheel rows over {p0:.2}–{p1:.2} s do not span {}'s {i0:.2}–{i1:.2} s (at most {MAX_WHEEL_GAP_S} s may be missing at either end)",
                pro_t.len(),
                imu_p.display()
            ),
        ));
    }
    Ok(())
}

/// The wheel service's rate: the median over runs of each run's median interval, to 0.1 Hz.
fn wheel_rate_hz(dts: &mut [f32]) -> Option<f32> {
    dts.sort_by(f32::total_cmp);
    let dt = *dts.get(dts.len() / 2)?;
    (dt > 0.0).then(|| (10.0 / dt).round() / 10.0)
}
