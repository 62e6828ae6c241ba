// Scene shapes: instanced unit meshes (box, sphere, cylinder, cone) and cloth meshes,
// lit by one directional light. `fs_camera` writes the RGB-D camera's colour and metric
// depth; `fs_overlay` draws translucent overlays (markers, intent arrow, ghost gripper)
// into an operator view. Frames: view space is optical (x right, y down, z forward).

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    // world_from_shape, a rigid transform, by columns.
    @location(2) m0: vec4<f32>,
    @location(3) m1: vec4<f32>,
    @location(4) m2: vec4<f32>,
    @location(5) m3: vec4<f32>,
    // xyz: scale applied in the shape frame before the transform.
    @location(6) scale: vec4<f32>,
    @location(7) colour: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal_world: vec3<f32>,
    @location(1) colour: vec4<f32>,
    @location(2) depth_m: f32,
};

@vertex
fn vs_main(in: VertexIn) -> VertexOut {
    let world_from_shape = mat4x4<f32>(in.m0, in.m1, in.m2, in.m3);
    let local = in.position * in.scale.xyz;
    let world = world_from_shape * vec4<f32>(local, 1.0);
    // Normals of a scaled shape transform with the inverse scale.
    let n_local = normalize(in.normal / in.scale.xyz);
    let n_world = (world_from_shape * vec4<f32>(n_local, 0.0)).xyz;
    var out: VertexOut;
    out.clip = view.clip_from_world * world;
    out.normal_world = n_world;
    out.colour = in.colour;
    out.depth_m = (view.view_from_world * world).z;
    return out;
}

fn shade(n_world: vec3<f32>, albedo: vec3<f32>) -> vec3<f32> {
    // Two-sided: cloth is seen from both sides.
    let n = normalize(n_world);
    let lambert = abs(dot(n, view.light_dir_world.xyz));
    return albedo * (0.35 + 0.65 * lambert);
}

struct CameraOut {
    @location(0) colour: vec4<f32>,
    @location(1) depth_m: f32,
};

@fragment
fn fs_camera(in: VertexOut) -> CameraOut {
    var out: CameraOut;
    out.colour = vec4<f32>(shade(in.normal_world, in.colour.rgb), 1.0);
    let in_range = in.depth_m >= view.params.x && in.depth_m <= view.params.y;
    out.depth_m = select(0.0, in.depth_m, in_range);
    return out;
}

@fragment
fn fs_overlay(in: VertexOut) -> @location(0) vec4<f32> {
    return vec4<f32>(target_colour(shade(in.normal_world, in.colour.rgb)), in.colour.a);
}
