//! Reads every episode of a dataset directory `rounds` times and prints samples per
//! second (for profiling the reader): `read_dataset DIR [rounds]`.
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let dir = std::path::PathBuf::from(args.get(1).ok_or("usage: read_dataset DIR [rounds]")?);
    let rounds: usize = args.get(2).map_or(Ok(3), |s| s.parse())?;
    let mut files: Vec<_> = std::fs::read_dir(&dir)?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    let t = std::time::Instant::now();
    let mut samples = 0;
    for _ in 0..rounds {
        for f in &files {
            samples += vril_learn::episode::read_episode(f)?.samples.len();
        }
    }
    let s = t.elapsed().as_secs_f64();
    println!(
        "{samples} samples in {s:.3} s: {:.0} samples/s",
        samples as f64 / s
    );
    Ok(())
}
