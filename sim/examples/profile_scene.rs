//! The scenes of `vril bench sim` (robot, table, one 4 cm cube or a hundred boxes, the
//! right gripper sweeping over the table, both arms active or the left parked), for
//! profilers: `cargo run -p vril-sim --example profile_scene -- [seconds] [scene]` with
//! the scene `both-arms` (the default), `left-arm-parked`, `hundred-objects` or
//! `bare-chain`, then `perf record --call-graph dwarf` on the binary, or
//! `scripts/bench/sim_instructions` for instructions per step.
fn main() -> Result<(), vril_sim::SimError> {
    let mut args = std::env::args().skip(1);
    let seconds: f64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(20.0);
    let mode = args.next().unwrap_or_else(|| "both-arms".into());
    if ![
        "both-arms",
        "left-arm-parked",
        "hundred-objects",
        "bare-chain",
    ]
    .contains(&mode.as_str())
    {
        return Err(vril_sim::SimError::Config(format!(
            "unknown scene {mode:?}: both-arms, left-arm-parked, hundred-objects or bare-chain"
        )));
    }
    if mode == "bare-chain" {
        let f = vril_sim::floor::bare_chain(seconds);
        println!(
            "{}: {:.1}x real time, {:.1} us a step, touched the box: {}, contact pairs {}",
            f.name, f.rtf, f.us_per_step, f.touched_box, f.max_active_contact_pairs
        );
        return Ok(());
    }
    let parked = mode == "left-arm-parked";
    let mut config = vril_sim::WorldConfig {
        seed: 1,
        ..Default::default()
    };
    config.robot.left_arm_active = !parked;
    let built = std::time::Instant::now();
    let mut w = vril_sim::World::new(config.clone())?;
    let first_s = built.elapsed().as_secs_f64();
    let built = std::time::Instant::now();
    let mut w2 = vril_sim::World::new(config)?;
    w2.step();
    let second_s = built.elapsed().as_secs_f64();
    let top = w.table_height();
    if mode == "hundred-objects" {
        vril_sim::floor::place_boxes(&mut w, 100);
    } else {
        vril_sim::floor::add_cube(&mut w);
    }
    let ticks = (seconds * 10.0).round() as u64;
    let t = std::time::Instant::now();
    for k in 0..ticks {
        let target = vril_sim::floor::sweep_target(k, top);
        w.robot_mut()
            .set_target(vril_sim::Arm::Right, &target, true)?;
        w.step();
    }
    let wall = t.elapsed().as_secs_f64();
    println!("World::new: {first_s:.3} s the first time, {second_s:.3} s the second");
    println!(
        "{seconds} s simulated in {wall:.2} s: {:.1}x real time, {:.1} us a step (left arm {}, {})",
        seconds / wall,
        wall * 1e6 / (seconds * 1000.0),
        if parked { "parked" } else { "active" },
        if mode == "hundred-objects" {
            "100 boxes"
        } else {
            "1 cube"
        }
    );
    Ok(())
}
