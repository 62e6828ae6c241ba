//! Times the policy network (Adam step at batch 64, batch-1 inference) for both
//! configurations on the backend this crate was compiled with, printing one JSON line.
//! Build it with and without the `avx512` feature to compare the two `flex` builds:
//!
//! ```sh
//! cargo run -p vril-learn --example bench_network
//! cargo run -p vril-learn --example bench_network --no-default-features
//! ```

fn main() {
    let steps = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let timings: Vec<_> = [
        vril_learn::policy::NetworkConfig::paper(),
        vril_learn::policy::NetworkConfig::small(),
    ]
    .iter()
    .map(|c| vril_learn::bench::time_network(c, steps))
    .collect();
    let out = serde_json::json!({
        "backend": vril_learn::bench::backend_name(),
        "steps": steps,
        "timings": timings,
    });
    println!("{out}");
}
