// World-space panels: a texture (a UI panel drawn by egui) on a rectangle in the
// scene, depth-tested against the cloud so what stands in front of it hides it.

@group(1) @binding(0) var panel: texture_2d<f32>;
@group(1) @binding(1) var panel_sampler: sampler;

struct PanelIn {
    // The top-left corner (world), and the edges from it to the top-right and to the
    // bottom-left corners.
    @location(0) corner: vec4<f32>,
    @location(1) right: vec4<f32>,
    @location(2) down: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

@vertex
fn vs_panel(@builtin(vertex_index) vi: u32, p: PanelIn) -> VertexOut {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 0.0), vec2<f32>(0.0, 1.0),
        vec2<f32>(1.0, 0.0), vec2<f32>(1.0, 1.0), vec2<f32>(0.0, 1.0),
    );
    let c = corners[vi % 6u];
    let world = p.corner.xyz + c.x * p.right.xyz + c.y * p.down.xyz;
    var out: VertexOut;
    out.clip = view.clip_from_world * vec4<f32>(world, 1.0);
    out.uv = c;
    return out;
}

@fragment
fn fs_panel(in: VertexOut) -> @location(0) vec4<f32> {
    // egui's colours are premultiplied; the pipeline blends them as such.
    // Encoded channel by channel for a UNORM target, which then holds what the texture
    // stores (egui premultiplies in gamma space).
    let c = textureSample(panel, panel_sampler, in.uv);
    return vec4<f32>(target_colour(c.rgb), c.a);
}
