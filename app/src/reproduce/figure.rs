//! A table's figure as a PNG: one line per row, vril's success rate as a dot with its
//! 95 % Wilson interval as a bar, the paper's rate as a red tick, on a 0-100 % axis.
//! Drawn on the CPU with the renderer's 5x7 bitmap font, so it needs no GPU.

use std::path::Path;

use anyhow::Context;
use vril_render::font::{GLYPH_H, GLYPH_W, glyph_rows};

use super::report::TableReport;

const SCALE: i32 = 2;
const ROW_H: i32 = 34;
const LEFT: i32 = 300;
const PLOT_W: i32 = 600;
const RIGHT: i32 = 150;
const TOP: i32 = 70;
const BOTTOM: i32 = 60;

const INK: [u8; 3] = [30, 30, 30];
const GRID: [u8; 3] = [225, 225, 225];
const VRIL: [u8; 3] = [31, 92, 170];
const PAPER: [u8; 3] = [205, 40, 40];

/// A canvas of RGBA pixels.
struct Canvas {
    w: i32,
    h: i32,
    px: Vec<u8>,
}

impl Canvas {
    fn new(w: i32, h: i32) -> Self {
        Self {
            w,
            h,
            px: vec![255; (w * h * 4) as usize],
        }
    }

    fn put(&mut self, x: i32, y: i32, c: [u8; 3]) {
        if (0..self.w).contains(&x) && (0..self.h).contains(&y) {
            let i = ((y * self.w + x) * 4) as usize;
            self.px[i..i + 3].copy_from_slice(&c);
        }
    }

    fn rect(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: [u8; 3]) {
        for y in y0.min(y1)..=y0.max(y1) {
            for x in x0.min(x1)..=x0.max(x1) {
                self.put(x, y, c);
            }
        }
    }

    /// Text with its top-left corner at (x, y), `SCALE` pixels per font pixel.
    fn text(&mut self, x: i32, y: i32, s: &str, c: [u8; 3]) {
        let mut cx = x;
        for ch in s.chars() {
            let rows = glyph_rows(ch);
            for (ry, row) in rows.iter().enumerate() {
                for rx in 0..GLYPH_W as i32 {
                    if row & (1 << (GLYPH_W as i32 - 1 - rx)) != 0 {
                        let (px, py) = (cx + rx * SCALE, y + ry as i32 * SCALE);
                        self.rect(px, py, px + SCALE - 1, py + SCALE - 1, c);
                    }
                }
            }
            cx += (GLYPH_W as i32 + 1) * SCALE;
        }
    }

    fn text_width(s: &str) -> i32 {
        s.chars().count() as i32 * (GLYPH_W as i32 + 1) * SCALE
    }
}

fn x_of(rate: f64) -> i32 {
    LEFT + (rate.clamp(0.0, 1.0) * f64::from(PLOT_W)).round() as i32
}

/// The figure's pixels: width, height, RGBA.
pub fn draw(t: &TableReport) -> (u32, u32, Vec<u8>) {
    let n = t.rows.len().max(1) as i32;
    let (w, h) = (LEFT + PLOT_W + RIGHT, TOP + n * ROW_H + BOTTOM);
    let mut c = Canvas::new(w, h);
    c.text(10, 10, t.table.title(), INK);
    // Legend.
    c.rect(12, 40, 20, 48, VRIL);
    c.text(28, 38, "vril (95% Wilson)", INK);
    c.rect(260, 36, 262, 52, PAPER);
    c.text(272, 38, "paper", INK);
    if t.rows.iter().any(|r| !r.replicates.is_empty()) {
        c.rect(360, 42, 364, 46, VRIL);
        c.text(372, 38, "each training run", INK);
    }
    // Grid and axis labels.
    let plot_bottom = TOP + n * ROW_H;
    for k in 0..=10 {
        let x = x_of(f64::from(k) / 10.0);
        c.rect(x, TOP - 4, x, plot_bottom, GRID);
        if k % 2 == 0 {
            let label = format!("{}%", k * 10);
            c.text(
                x - Canvas::text_width(&label) / 2,
                plot_bottom + 8,
                &label,
                INK,
            );
        }
    }
    c.rect(LEFT, plot_bottom, LEFT + PLOT_W, plot_bottom + 1, INK);
    c.text(
        LEFT + PLOT_W / 2 - 90,
        plot_bottom + 32,
        "test success rate",
        INK,
    );
    for (i, r) in t.rows.iter().enumerate() {
        let y = TOP + i as i32 * ROW_H + ROW_H / 2;
        let label = r.label();
        c.text(
            LEFT - 12 - Canvas::text_width(&label),
            y - GLYPH_H as i32,
            &label,
            INK,
        );
        let (lo, hi) = (x_of(r.wilson_95[0]), x_of(r.wilson_95[1]));
        c.rect(lo, y - 1, hi, y + 1, VRIL);
        c.rect(lo, y - 6, lo + 1, y + 6, VRIL);
        c.rect(hi - 1, y - 6, hi, y + 6, VRIL);
        let x = x_of(r.success_rate);
        c.rect(x - 5, y - 5, x + 5, y + 5, VRIL);
        // A pooled row: each training run's own rate, a small square above the bar.
        for run in &r.replicates {
            let xr = x_of(run.success_rate);
            c.rect(xr - 2, y - 12, xr + 2, y - 8, VRIL);
        }
        let p = x_of(r.paper_rate);
        c.rect(p - 1, y - 11, p + 1, y + 11, PAPER);
        c.text(
            LEFT + PLOT_W + 12,
            y - GLYPH_H as i32,
            &format!("{}/{}", r.successes, r.episodes),
            INK,
        );
    }
    if t.rows.is_empty() {
        c.text(LEFT, TOP + 8, "no row measured yet", INK);
    }
    (w as u32, h as u32, c.px)
}

/// Draws the figure into `path` (written beside it first, then renamed).
pub fn write(t: &TableReport, path: &Path) -> anyhow::Result<()> {
    let (w, h, px) = draw(t);
    let partial = path.with_extension("png.partial");
    vril_render::image::write_png_rgba(&partial, w, h, &px)
        .with_context(|| format!("writing {}", partial.display()))?;
    std::fs::rename(&partial, path)
        .with_context(|| format!("renaming {} to {}", partial.display(), path.display()))?;
    Ok(())
}
