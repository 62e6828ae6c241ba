//! Writes the head camera's view of a task's initial state as a PNG:
//! `cargo run -p vril-tests --example task_snapshot -- TASK SEED OUT.png [end]`; with
//! `end`, after the scripted demonstration and its success test.
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let task: vril_sim::tasks::TaskName = args.get(1).map_or("reaching", String::as_str).parse()?;
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
    let out = args.get(3).map_or("task.png", String::as_str);
    let split = vril_sim::tasks::Split::Train;
    let ep = if args.get(4).map(String::as_str) == Some("end") {
        let (ep, demo) = vril_sim::operator::demonstrate(task, split, seed)?;
        println!("success {}: {}", demo.outcome.success, demo.outcome.detail);
        ep
    } else {
        vril_sim::tasks::Episode::new(task, split, seed)?
    };
    let scene = ep.world.scene();
    let gpu = vril_render::Gpu::new(&vril_render::GpuConfig::default())?;
    let mut renderer = vril_render::SceneRenderer::new(&gpu);
    let mut target = vril_render::RgbdTarget::new(&gpu, scene.head_camera.intrinsics)?;
    renderer.render_scene(&scene, &mut target);
    let frame = target.read()?;
    vril_render::image::write_png_rgba(
        Path::new(out),
        frame.width,
        frame.height,
        &vril_render::image::rgb_to_rgba(&frame.rgb),
    )?;
    println!("wrote {out}");
    Ok(())
}
