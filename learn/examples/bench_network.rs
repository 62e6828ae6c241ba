//! Times the policy network (Adam step at batch 64, batch-1 inference) for both
//! configurations on the backend this crate was compiled with, printing one JSON line.
//! Build it with and without the `avx512` feature to compare the two `flex` builds, or
//! with `wgpu` and give the device's name:
//!
//! ```sh
//! cargo run -p vril-learn --example bench_network
//! cargo run -p vril-learn --example bench_network --no-default-features
//! cargo run -p vril-learn --example bench_network --features wgpu -- 3 wgpu
//! ```

fn main() -> Result<(), vril_learn::LearnError> {
    let mut args = std::env::args().skip(1);
    let steps = args.next().and_then(|s| s.parse().ok()).unwrap_or(3);
    let name = args.next().unwrap_or_else(|| "flex".to_owned());
    let device = vril_learn::policy::device(&name)?;
    let timings = [
        vril_learn::policy::NetworkConfig::paper(),
        vril_learn::policy::NetworkConfig::small(),
    ]
    .iter()
    .map(|c| vril_learn::bench::time_network(c, steps, &device))
    .collect::<Result<Vec<_>, _>>()?;
    let out = serde_json::json!({
        "backend": vril_learn::policy::device_description(&name)?,
        "steps": steps,
        "timings": timings,
    });
    println!("{out}");
    Ok(())
}
