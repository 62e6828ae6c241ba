//! Images on disk (PNG) and false-colour depth, for snapshots, tests and tools.

use std::path::Path;

use crate::RenderError;

fn image_err(path: &Path, e: impl std::fmt::Display) -> RenderError {
    RenderError::Image {
        path: path.display().to_string(),
        msg: e.to_string(),
    }
}

/// Writes 8-bit sRGB RGBA pixels as a PNG.
pub fn write_png_rgba(
    path: &Path,
    width: u32,
    height: u32,
    rgba: &[u8],
) -> Result<(), RenderError> {
    if rgba.len() != (width * height * 4) as usize {
        return Err(image_err(
            path,
            format!("{} bytes for {width}x{height} RGBA", rgba.len()),
        ));
    }
    let file = std::fs::File::create(path).map_err(|e| image_err(path, e))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
    let mut writer = encoder.write_header().map_err(|e| image_err(path, e))?;
    writer
        .write_image_data(rgba)
        .map_err(|e| image_err(path, e))?;
    writer.finish().map_err(|e| image_err(path, e))
}

/// Reads a PNG as 8-bit RGBA: (width, height, pixels).
pub fn read_png_rgba(path: &Path) -> Result<(u32, u32, Vec<u8>), RenderError> {
    let file = std::fs::File::open(path).map_err(|e| image_err(path, e))?;
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().map_err(|e| image_err(path, e))?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| image_err(path, "image too large"))?;
    let mut buf = vec![0; size];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| image_err(path, e))?;
    buf.truncate(info.buffer_size());
    let px = (info.width * info.height) as usize;
    let rgba = match info.color_type {
        png::ColorType::Rgba => buf,
        png::ColorType::Rgb => buf
            .chunks_exact(3)
            .flat_map(|c| [c[0], c[1], c[2], 255])
            .collect(),
        png::ColorType::Grayscale => buf.iter().flat_map(|&g| [g, g, g, 255]).collect(),
        png::ColorType::GrayscaleAlpha => buf
            .chunks_exact(2)
            .flat_map(|c| [c[0], c[0], c[0], c[1]])
            .collect(),
        png::ColorType::Indexed => return Err(image_err(path, "indexed colour not expanded")),
    };
    if rgba.len() != px * 4 {
        return Err(image_err(path, "unexpected pixel data size"));
    }
    Ok((info.width, info.height, rgba))
}

/// RGB (3 bytes a pixel) to opaque RGBA.
pub fn rgb_to_rgba(rgb: &[u8]) -> Vec<u8> {
    rgb.chunks_exact(3)
        .flat_map(|c| [c[0], c[1], c[2], 255])
        .collect()
}

/// False colour of depth: near `min_m` blue through green and yellow to red at `max_m`;
/// no return (0) is black. RGBA8.
pub fn depth_to_rgba(depth_m: &[f32], min_m: f32, max_m: f32) -> Vec<u8> {
    const STOPS: [[f32; 3]; 5] = [
        [0.15, 0.1, 0.8],
        [0.0, 0.7, 0.9],
        [0.1, 0.85, 0.2],
        [0.95, 0.85, 0.1],
        [0.9, 0.1, 0.1],
    ];
    let mut out = Vec::with_capacity(depth_m.len() * 4);
    for &d in depth_m {
        if d <= 0.0 || !d.is_finite() {
            out.extend_from_slice(&[0, 0, 0, 255]);
            continue;
        }
        let t = ((d - min_m) / (max_m - min_m)).clamp(0.0, 1.0) * (STOPS.len() - 1) as f32;
        let i = (t.floor() as usize).min(STOPS.len() - 2);
        let f = t - i as f32;
        for (a, b) in STOPS[i].iter().zip(&STOPS[i + 1]) {
            out.push(((a * (1.0 - f) + b * f) * 255.0).round() as u8);
        }
        out.push(255);
    }
    out
}
