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

// True for a target that stores the values it is given (a UNORM window surface): the
// shaders then encode their linear colour to sRGB themselves. An sRGB target encodes
// in hardware, which on lavapipe costs every fragment; a shader that encodes per vertex
// (the cloud) or over a small area (overlays, text) costs less.
override ENCODE_SRGB: bool = false;

// sRGB encoding and decoding (IEC 61966-2-1) of colour channels in 0..1.
fn srgb_from_linear(linear: vec3<f32>) -> vec3<f32> {
    let c = clamp(linear, vec3<f32>(0.0), vec3<f32>(1.0));
    let low = c * 12.92;
    let high = 1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - vec3<f32>(0.055);
    return select(high, low, c <= vec3<f32>(0.0031308));
}

fn linear_from_srgb(srgb: vec3<f32>) -> vec3<f32> {
    let c = clamp(srgb, vec3<f32>(0.0), vec3<f32>(1.0));
    let low = c / 12.92;
    let high = pow((c + vec3<f32>(0.055)) / 1.055, vec3<f32>(2.4));
    return select(high, low, c <= vec3<f32>(0.04045));
}

// `linear` as the target wants it: unchanged for an sRGB target, sRGB-encoded for a
// UNORM one.
fn target_colour(linear: vec3<f32>) -> vec3<f32> {
    if !ENCODE_SRGB {
        return linear;
    }
    return srgb_from_linear(linear);
}

// A camera's sRGB-encoded colour as the target wants it: passed through for a UNORM
// target (the colour then interpolates in sRGB space and no fragment encodes it),
// decoded for an sRGB one, which encodes each fragment.
fn target_from_srgb(srgb: vec3<f32>) -> vec3<f32> {
    if ENCODE_SRGB {
        return srgb;
    }
    return linear_from_srgb(srgb);
}
