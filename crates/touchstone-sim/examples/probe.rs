use touchstone_sim::gripper::*;
fn main() {
    let shape = Shape::parse(&std::env::args().nth(1).unwrap_or("box".into())).unwrap();
    let n: usize = std::env::args().nth(2).map(|s| s.parse().unwrap()).unwrap_or(100);
    let cfg = GripperConfig { shapes: vec![shape], episodes: n, ..Default::default() };
    let t = std::time::Instant::now();
    let ds = generate(&cfg, &|_| {}).unwrap();
    eprintln!("{:?} {:.1} ep/s redrawn {}", t.elapsed(), ds.stats.episodes_per_s, ds.stats.redrawn);
    let touchstone_sim::dataset::Labels::Reals(y) = &ds.y else { panic!() };
    // per-episode hold-phase mean |acc| and |gyro|, print vs k sorted into 10 bins
    let mut rows: Vec<(f32, f64, f64, f64)> = (0..n).map(|i| {
        let mut a = 0.0; let mut w = 0.0; let mut ay = 0.0; let mut cnt = 0.0;
        for s in 25..95 { for c in 0..12 { let v = ds.x[[i, s, c]] as f64; if c % 6 < 3 { a += v.abs() } else { w += v.abs() } } ay += ds.x[[i,s,0]] as f64; cnt += 1.0; }
        (y[i], a / cnt, w / cnt, ay / cnt)
    }).collect();
    rows.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap());
    for b in 0..10 { let lo = 300.0 + 110.0 * b as f32; let sel: Vec<_> = rows.iter().filter(|r| r.0 >= lo && r.0 < lo + 110.0).collect();
        let m = |f: &dyn Fn(&(f32,f64,f64,f64))->f64| sel.iter().map(|r| f(r)).sum::<f64>() / sel.len() as f64;
        let sd = |f: &dyn Fn(&(f32,f64,f64,f64))->f64| { let mu = m(f); (sel.iter().map(|r| (f(r)-mu).powi(2)).sum::<f64>() / sel.len() as f64).sqrt() };
        println!("bin {b} n={} |a|={:.4}±{:.4} |w|={:.4}±{:.4} ay={:.4}", sel.len(), m(&|r| r.1), sd(&|r| r.1), m(&|r| r.2), sd(&|r| r.2), m(&|r| r.3)); }
    for (lo, hi) in [(300.0f32, 450.0f32), (1250.0, 1400.0)] {
        let idx: Vec<usize> = (0..n).filter(|&i| y[i] >= lo && y[i] < hi).collect();
        print!("k {lo}-{hi} |w| per 4 samples: ");
        for s in (16..110).step_by(4) { let v: f64 = idx.iter().map(|&i| (3..6).map(|c| (ds.x[[i, s, c]] as f64).abs()).sum::<f64>()).sum::<f64>() / idx.len() as f64; print!("{v:.3} "); }
        println!();
        print!("k {lo}-{hi} ax per 4 samples: ");
        for s in (16..110).step_by(4) { let v: f64 = idx.iter().map(|&i| ds.x[[i, s, 0]] as f64).sum::<f64>() / idx.len() as f64; print!("{v:.3} "); }
        println!();
    }
    for s in (0..200).step_by(10) { print!("{:.2} ", ds.x[[0, s, 0]]); } println!();
    for s in (0..200).step_by(10) { print!("{:.2} ", ds.x[[0, s, 4]]); } println!();
}
#[allow(dead_code)]
fn unused() {}
