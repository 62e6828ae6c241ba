//! Runs the robot alone for a while (for profilers): `profile_step [solver_iterations]`.
fn main() {
    let iters = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(4);
    let config = vril_sim::WorldConfig { solver_iterations: iters, ..Default::default() };
    let mut w = vril_sim::World::new(config).expect("world");
    let t = std::time::Instant::now();
    for _ in 0..50 {
        w.step();
    }
    println!("iterations {iters}: 5 s simulated in {:?}", t.elapsed());
}
