// Screen-space HUD: translucent panels and 5x7 bitmap glyphs from a one-row atlas,
// placed in a 1280x720 reference layout scaled by the view's HUD scale.

@group(1) @binding(0) var atlas: texture_2d<f32>;

struct QuadIn {
    // Top-left x, y and width, height in reference pixels.
    @location(0) rect: vec4<f32>,
    @location(1) colour: vec4<f32>,
    // Glyph index into the atlas; a negative value is a solid panel.
    @location(2) glyph: i32,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec4<f32>,
    @location(1) uv: vec2<f32>,
    @location(2) @interpolate(flat) glyph: i32,
};

const GLYPH_W: f32 = 5.0;
const GLYPH_H: f32 = 7.0;

@vertex
fn vs_text(@builtin(vertex_index) vi: u32, quad: QuadIn) -> VertexOut {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 0.0), vec2<f32>(0.0, 1.0),
        vec2<f32>(1.0, 0.0), vec2<f32>(1.0, 1.0), vec2<f32>(0.0, 1.0),
    );
    let c = corners[vi % 6u];
    let px = (quad.rect.xy + c * quad.rect.zw) * view.params.z;
    var out: VertexOut;
    out.clip = vec4<f32>(px.x / view.screen.x * 2.0 - 1.0, 1.0 - px.y / view.screen.y * 2.0, 0.5, 1.0);
    out.colour = quad.colour;
    out.uv = c;
    out.glyph = quad.glyph;
    return out;
}

@fragment
fn fs_text(in: VertexOut) -> @location(0) vec4<f32> {
    let colour = vec4<f32>(target_colour(in.colour.rgb), in.colour.a);
    if in.glyph < 0 {
        return colour;
    }
    let cell = min(vec2<i32>(in.uv * vec2<f32>(GLYPH_W, GLYPH_H)), vec2<i32>(4, 6));
    let texel = vec2<i32>(in.glyph * 5 + cell.x, cell.y);
    let on = textureLoad(atlas, texel, 0).r;
    if on < 0.5 {
        discard;
    }
    return colour;
}
