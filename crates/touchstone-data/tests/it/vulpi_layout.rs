//! The Vulpi-layout loader pairs runs by their literal id and computes the wheel rate
//! (issue 17's loader defects).

use std::path::Path;
use touchstone_data::shared;

/// Copies runs 1 and 2 of two classes of the real terrain set into `dst`, named by `id(run)`.
fn copy_runs(src: &Path, dst: &Path, id: impl Fn(u32) -> String) {
    for class in ["CONCRETE", "PLOUGHED"] {
        std::fs::create_dir_all(dst.join(class)).unwrap();
        for run in [1, 2] {
            for kind in ["imu", "pro"] {
                std::fs::copy(src.join(format!("{class}/{kind}_{run}.csv")), dst.join(format!("{class}/{kind}_{}.csv", id(run)))).unwrap();
            }
        }
    }
}

#[test]
fn zero_padded_run_ids_load_the_same_windows() {
    let Some(d) = shared::data_dir() else { return };
    let src = d.join("vulpi_terrain");
    let (plain, padded) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    copy_runs(&src, plain.path(), |r| r.to_string());
    copy_runs(&src, padded.path(), |r| format!("{r:02}"));
    for rates in ["resampled", "native"] {
        let a = touchstone_data::load(&format!("vulpi:{}?rates={rates}", plain.path().display())).unwrap();
        let b = touchstone_data::load(&format!("vulpi:{}?rates={rates}", padded.path().display())).unwrap();
        assert!(a.len() > 100, "{rates}: {} windows", a.len());
        assert_eq!(a.len(), b.len(), "{rates}");
        assert_eq!(a.channel_names, b.channel_names);
        for (x, y) in a.samples.iter().zip(&b.samples) {
            assert_eq!(x.signal.data, y.signal.data, "{rates}");
            assert_eq!(x.target, y.target);
            assert_eq!(x.streams.iter().map(|s| &s.data).collect::<Vec<_>>(), y.streams.iter().map(|s| &s.data).collect::<Vec<_>>());
            // The same partition of windows into groups, named by the literal run id.
            assert_eq!(x.group.as_ref().unwrap().replace("run0", "run"), *y.group.as_ref().unwrap().replace("run0", "run"));
        }
        assert_eq!(a.streams.first().and_then(|s| s.rate_hz), b.streams.first().and_then(|s| s.rate_hz));
    }
}

/// A 100 Hz IMU and a 6.5 Hz wheel service, 12 s of each.
fn fast_imu_slow_wheels(dir: &Path) {
    let mut imu = String::from("time,wx,wy,wz,ax,ay,az\n");
    for i in 0..1200 {
        let t = i as f64 * 0.01;
        imu += &format!("{t:.2},{},{},0.1,0.2,0.3,9.8\n", (t * 3.0).sin(), (t * 5.0).cos());
    }
    let mut pro = String::from("time,velL,velR,curL,curR\n");
    for i in 0..78 {
        let t = i as f64 / 6.5;
        pro += &format!("{t:.4},{},1.0,{},0.5\n", t.sin(), t.cos());
    }
    for class in ["A", "B"] {
        std::fs::create_dir_all(dir.join(class)).unwrap();
        std::fs::write(dir.join(format!("{class}/imu_07.csv")), &imu).unwrap();
        std::fs::write(dir.join(format!("{class}/pro_07.csv")), &pro).unwrap();
    }
}

#[test]
fn wheel_rate_is_measured_not_assumed() {
    let dir = tempfile::tempdir().unwrap();
    fast_imu_slow_wheels(dir.path());
    let ds = touchstone_data::load(&format!("vulpi:{}?rates=native", dir.path().display())).unwrap();
    assert_eq!(ds.streams[0].rate_hz, Some(6.5));
    // 1.7 s windows of the 100 Hz IMU are 170 steps; 5 s partitions: 2 × 34 + 4 windows per class.
    assert_eq!(ds.max_len(), 170);
    assert_eq!(ds.len(), 2 * (34 + 34 + 4));
    // About 1.7 × 6.5 ≈ 11 wheel rows per window.
    let lens: Vec<usize> = ds.samples.iter().map(|s| s.streams[0].len()).collect();
    assert!(lens.iter().all(|&n| (10..=12).contains(&n)), "{lens:?}");
    let resampled = touchstone_data::load(&format!("vulpi:{}", dir.path().display())).unwrap();
    assert_eq!(resampled.len(), ds.len());
    assert_eq!(resampled.n_channels(), 10);
}
