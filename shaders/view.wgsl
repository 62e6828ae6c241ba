// The view uniform every operator and camera shader reads (`ViewUniform` in
// render/src/scene_pass.rs), put before each shader's own source when it is built:
// WGSL has no include.

struct View {
    clip_from_world: mat4x4<f32>,
    view_from_world: mat4x4<f32>,
    // xyz: unit direction towards the light, world frame.
    light_dir_world: vec4<f32>,
    // x: nearest depth returned (m), y: farthest (m), z: HUD scale, w: unused.
    params: vec4<f32>,
    // x, y: target size in pixels.
    screen: vec4<f32>,
};

@group(0) @binding(0) var<uniform> view: View;
