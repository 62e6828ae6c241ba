//! The robot and its table alone, for profilers (`perf record`):
//! `cargo run -p vril-sim --example profile_step -- [solver_substeps]`.
fn main() -> Result<(), vril_sim::SimError> {
    let iters = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let config = vril_sim::WorldConfig {
        solver_iterations: iters,
        ..Default::default()
    };
    let mut w = vril_sim::World::new(config)?;
    let t = std::time::Instant::now();
    for _ in 0..200 {
        w.step();
    }
    println!("substeps {iters}: 20 s simulated in {:?}", t.elapsed());
    Ok(())
}
