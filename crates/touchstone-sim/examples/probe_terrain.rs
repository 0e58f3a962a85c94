use touchstone_sim::terrain::*;
fn main() {
    let n: usize = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(80);
    let cfg = TerrainConfig { episodes: n, ..Default::default() };
    let t = std::time::Instant::now();
    let ds = generate(&cfg, &|_| {}).unwrap();
    eprintln!("{:?} {:.1} ep/s redrawn {}", t.elapsed(), ds.stats.episodes_per_s, ds.stats.redrawn);
    if let Some(dir) = std::env::args().nth(2) {
        touchstone_sim::write_dataset(std::path::Path::new(&dir), &ds).unwrap();
    }
    for i in 0..8.min(n) {
        println!("class {}", cfg.classes[i].name);
        for c in 0..6 {
            print!("  {}: ", CHANNEL_NAMES[c]);
            for s in (0..160).step_by(8) {
                print!("{:6.2} ", ds.x[[i, s, c]]);
            }
            println!();
        }
    }
}
