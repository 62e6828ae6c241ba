//! How disheveled the cloth's initial states are: `cloth_shapes [seeds] [test]` prints,
//! per seed, the pile's height above the table and its footprint (bounding box).
use vril_sim::tasks::{Episode, Split, TaskName};

fn main() -> Result<(), vril_sim::SimError> {
    let args: Vec<String> = std::env::args().collect();
    let n: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(10);
    let split = if args.get(2).map(String::as_str) == Some("test") {
        Split::Test
    } else {
        Split::Train
    };
    for seed in 0..n {
        let ep = Episode::new(TaskName::Cloth, split, seed)?;
        let top = ep.world.table_height();
        let p = ep.world.cloth_positions(ep.state.cloth()?)?;
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for q in &p {
            for i in 0..3 {
                lo[i] = lo[i].min(q[i]);
                hi[i] = hi[i].max(q[i]);
            }
        }
        let layered = p.iter().filter(|q| q.z - top > 0.012).count();
        println!(
            "seed {seed}: height {:.1} cm, footprint {:.0} x {:.0} cm, {layered} of {} particles above the bottom layer",
            (hi[2] - top) * 100.0,
            (hi[0] - lo[0]) * 100.0,
            (hi[1] - lo[1]) * 100.0,
            p.len()
        );
    }
    Ok(())
}
