//! Every WGSL file in `shaders/` parses and validates with the naga wgpu uses, each
//! after `view.wgsl` (the view uniform they share) as the renderer builds them.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

use wgpu::naga;

#[test]
fn every_shader_in_the_shaders_folder_validates() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shaders");
    let view = std::fs::read_to_string(dir.join("view.wgsl")).unwrap();
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "wgsl") {
            continue;
        }
        let own = std::fs::read_to_string(&path).unwrap();
        let src = if path.ends_with("view.wgsl") {
            own
        } else {
            format!("{view}{own}")
        };
        let module = naga::front::wgsl::parse_str(&src)
            .unwrap_or_else(|e| panic!("{}: {}", path.display(), e.emit_to_string(&src)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::default(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{}: {}", path.display(), e.emit_to_string(&src)));
        checked += 1;
    }
    assert!(checked >= 3, "found {checked} shaders in {}", dir.display());
}
