//! Success rate of the scripted operator: `task_rates TASK [episodes] [split]`.
use vril_sim::operator::demonstrate;
use vril_sim::tasks::{Split, TaskName};

fn main() -> Result<(), vril_sim::SimError> {
    let args: Vec<String> = std::env::args().collect();
    let task: TaskName = args.get(1).map_or("reaching", String::as_str).parse()?;
    let n: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(20);
    let split = if args.get(3).map(String::as_str) == Some("test") {
        Split::Test
    } else {
        Split::Train
    };
    let t = std::time::Instant::now();
    let results: Vec<_> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..2u64)
            .map(|k| {
                s.spawn(move || {
                    (0..n)
                        .filter(|i| i % 2 == k)
                        .map(|seed| (seed, demonstrate(task, split, seed)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        hs.into_iter()
            .flat_map(|h| h.join().unwrap_or_default())
            .collect()
    });
    let mut ok = 0;
    let mut len = 0;
    for (seed, r) in &results {
        let (ep, d) = r
            .as_ref()
            .map_err(|e| vril_sim::SimError::Config(e.to_string()))?;
        len += d.commands.len();
        if d.outcome.success {
            ok += 1;
        } else {
            let init: Vec<String> = ep
                .state
                .initial
                .iter()
                .map(|(r, p)| {
                    format!(
                        "{r} ({:.3}, {:.3}, {:.3})",
                        p.translation.x, p.translation.y, p.translation.z
                    )
                })
                .collect();
            println!(
                "seed {seed}: FAIL {} {:?} start {}; {}",
                d.outcome.detail,
                d.outcome.failures,
                init.join(", "),
                d.commands.len()
            );
        }
    }
    println!(
        "{task} {}: {ok}/{n} success, mean length {:.1} ticks, {:.1} s",
        split.as_str(),
        len as f64 / n as f64,
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
