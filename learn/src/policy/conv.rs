//! The network's convolutions with their ReLU, forward and backward, as im2col and three
//! matrix products each, on plain `f32` slices.
//!
//! burn's `flex` backend computes a convolution's input gradient as a transposed
//! convolution and its weight gradient as a convolution whose kernel is the whole output
//! gradient, with zero-filled buffers and layout copies around every product: the profile
//! of the paper network's training step had the matrix kernels at about a quarter of the
//! time. Here every pass is one im2col (or its adjoint) per tile of output rows and one
//! `gemm` per tile:
//!
//! - forward: `y = relu(W cols + b)`, `W` `[out, in*k*k]`, `cols` `[in*k*k, positions]`;
//! - backward, with `g = dy * (y > 0)`: `dW += g cols^T`, `db += sum g`, and
//!   `dcols = W^T g` scattered back into `dx` (col2im).
//!
//! Work is spread over rayon's threads by sample and tile; the weight and bias gradients
//! are summed per fixed block of samples and the blocks added in order, so the result does
//! not depend on how many threads ran it.
//!
//! This is one of two modules with `unsafe` (the other is OpenXR's loader): the matrix
//! products go through the `gemm` crate, which takes raw pointers and strides. Every call
//! goes through [`matmul`], which checks that each operand's extent lies inside its slice.
#![allow(unsafe_code)]

use rayon::prelude::*;

/// Samples whose weight and bias gradients are summed together before the blocks are
/// added in order (fixed, so the sum's order is the same on any number of threads).
const GRADIENT_BLOCK: usize = 4;
/// The largest im2col tile, in floats (1 MiB), rounded down to whole output rows.
const TILE_FLOATS: usize = 1 << 18;
/// The fewest tiles a sample is cut into.
const MIN_TILES: usize = 8;

/// The dimensions of one valid (unpadded) convolution over a batch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvShape {
    /// Samples.
    pub batch: usize,
    /// Input channels.
    pub channels: usize,
    /// Input height.
    pub height: usize,
    /// Input width.
    pub width: usize,
    /// Output channels (filters).
    pub filters: usize,
    /// Square kernel side.
    pub kernel: usize,
    /// Stride, both directions.
    pub stride: usize,
}

impl ConvShape {
    /// Output height.
    pub fn out_height(&self) -> usize {
        (self.height - self.kernel) / self.stride + 1
    }

    /// Output width.
    pub fn out_width(&self) -> usize {
        (self.width - self.kernel) / self.stride + 1
    }

    /// Output positions per channel.
    pub fn positions(&self) -> usize {
        self.out_height() * self.out_width()
    }

    /// One filter's weights: `channels * kernel^2`.
    pub fn patch(&self) -> usize {
        self.channels * self.kernel * self.kernel
    }

    /// Floats of one input sample.
    pub fn input_len(&self) -> usize {
        self.channels * self.height * self.width
    }

    /// Floats of one output sample.
    pub fn output_len(&self) -> usize {
        self.filters * self.positions()
    }

    /// Whether the kernel fits in the input and every size is positive.
    pub fn is_valid(&self) -> bool {
        self.batch > 0
            && self.channels > 0
            && self.filters > 0
            && self.kernel > 0
            && self.stride > 0
            && self.kernel <= self.height
            && self.kernel <= self.width
    }

    /// Output rows per im2col tile: at most [`TILE_FLOATS`] of patches, and at least
    /// [`MIN_TILES`] tiles a sample, so that a batch of one keeps every thread busy.
    fn tile_rows(&self) -> usize {
        let fit = TILE_FLOATS / self.patch() / self.out_width();
        fit.min(self.out_height().div_ceil(MIN_TILES)).max(1)
    }

    /// Width of one column phase of the input (see [`phases`]).
    fn phase_width(&self) -> usize {
        self.width.div_ceil(self.stride)
    }

    /// The tiles' output row ranges.
    fn tiles(&self) -> impl Iterator<Item = (usize, usize)> + Clone + use<> {
        let rows = self.tile_rows();
        let h = self.out_height();
        (0..h.div_ceil(rows)).map(move |t| (t * rows, ((t + 1) * rows).min(h)))
    }
}

/// A matrix operand: a slice, its element at (row, column) at `offset + row * rs + col * cs`.
#[derive(Clone, Copy)]
struct Mat {
    rows: usize,
    cols: usize,
    offset: usize,
    rs: usize,
    cs: usize,
}

impl Mat {
    fn row_major(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            offset: 0,
            rs: cols,
            cs: 1,
        }
    }

    fn transposed(self) -> Self {
        Self {
            rows: self.cols,
            cols: self.rows,
            rs: self.cs,
            cs: self.rs,
            ..self
        }
    }

    /// One past the last element it touches.
    fn end(self) -> usize {
        if self.rows == 0 || self.cols == 0 {
            return self.offset;
        }
        self.offset + (self.rows - 1) * self.rs + (self.cols - 1) * self.cs + 1
    }
}

/// `dst = (accumulate ? dst : 0) + lhs rhs`, on one thread.
///
/// # Panics
/// When the shapes disagree or an operand reaches past its slice: a bug in this module,
/// never a reaction to data.
fn matmul(dst: &mut [f32], d: Mat, accumulate: bool, lhs: &[f32], l: Mat, rhs: &[f32], r: Mat) {
    assert!(
        d.rows == l.rows && d.cols == r.cols && l.cols == r.rows,
        "conv matmul: shapes disagree"
    );
    assert!(
        d.end() <= dst.len() && l.end() <= lhs.len() && r.end() <= rhs.len(),
        "conv matmul: operand out of bounds"
    );
    if d.rows == 0 || d.cols == 0 {
        return;
    }
    if l.cols == 0 {
        if !accumulate {
            for i in 0..d.rows {
                for j in 0..d.cols {
                    dst[d.offset + i * d.rs + j * d.cs] = 0.0;
                }
            }
        }
        return;
    }
    // SAFETY: the asserts above keep every element the product reads or writes inside
    // `lhs`, `rhs` and `dst` (the largest offset of each is `end() - 1`), `dst` is borrowed
    // mutably and the inputs immutably, so they cannot overlap, and every stride fits an
    // isize because it indexes a slice.
    unsafe {
        gemm::gemm(
            d.rows,
            d.cols,
            l.cols,
            dst.as_mut_ptr().add(d.offset),
            d.cs as isize,
            d.rs as isize,
            accumulate,
            lhs.as_ptr().add(l.offset),
            l.cs as isize,
            l.rs as isize,
            rhs.as_ptr().add(r.offset),
            r.cs as isize,
            r.rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// One input sample with its columns split by phase: `[stride][channels][height]
/// [phase_width]`, element `[p][c][y][j]` = `x[c][y][j * stride + p]` (zero past the edge),
/// so that every patch row of a strided convolution is a contiguous run. With stride 1 it is
/// the sample itself.
fn phases<'a>(s: &ConvShape, x: &'a [f32]) -> std::borrow::Cow<'a, [f32]> {
    if s.stride == 1 {
        return std::borrow::Cow::Borrowed(x);
    }
    let (st, w, wp) = (s.stride, s.width, s.phase_width());
    let rows = s.channels * s.height;
    let mut out = vec![0.0f32; st * rows * wp];
    for p in 0..st {
        for row in 0..rows {
            let src = &x[row * w..(row + 1) * w];
            let dst = &mut out[(p * rows + row) * wp..(p * rows + row + 1) * wp];
            for (d, v) in dst.iter_mut().zip(src.iter().skip(p).step_by(st)) {
                *d = *v;
            }
        }
    }
    std::borrow::Cow::Owned(out)
}

/// Fills `cols` (`[patch, rows * out_width]`) with the patches of output rows `rows` of
/// one input sample, given as its [`phases`].
fn im2col(s: &ConvShape, phased: &[f32], (r0, r1): (usize, usize), cols: &mut [f32]) {
    let (k, st, ow, wp) = (s.kernel, s.stride, s.out_width(), s.phase_width());
    let tp = (r1 - r0) * ow;
    let rows = s.channels * s.height;
    for c in 0..s.channels {
        for ky in 0..k {
            for kx in 0..k {
                let r = (c * k + ky) * k + kx;
                let dst = &mut cols[r * tp..(r + 1) * tp];
                let plane = (kx % st) * rows + c * s.height;
                for (i, oy) in (r0..r1).enumerate() {
                    let at = (plane + oy * st + ky) * wp + kx / st;
                    dst[i * ow..(i + 1) * ow].copy_from_slice(&phased[at..at + ow]);
                }
            }
        }
    }
}

/// Adds `cols` back into one sample's input gradient `dx`: the adjoint of [`im2col`].
fn col2im(s: &ConvShape, cols: &[f32], (r0, r1): (usize, usize), dx: &mut [f32]) {
    let (k, st, w, ow) = (s.kernel, s.stride, s.width, s.out_width());
    let tp = (r1 - r0) * ow;
    let plane = s.height * w;
    for c in 0..s.channels {
        for ky in 0..k {
            for kx in 0..k {
                let r = (c * k + ky) * k + kx;
                let src = &cols[r * tp..(r + 1) * tp];
                for (i, oy) in (r0..r1).enumerate() {
                    let dst = &mut dx[c * plane + (oy * st + ky) * w + kx..];
                    let row = &src[i * ow..(i + 1) * ow];
                    if st == 1 {
                        for (d, v) in dst[..ow].iter_mut().zip(row) {
                            *d += v;
                        }
                    } else {
                        for (ox, v) in row.iter().enumerate() {
                            dst[ox * st] += v;
                        }
                    }
                }
            }
        }
    }
}

/// `relu(w * x + b)` for a batch: `x` `[batch, channels, height, width]`, `w`
/// `[filters, channels, kernel, kernel]`, `b` `[filters]`; the output is
/// `[batch, filters, out_height, out_width]`.
///
/// # Panics
/// When a slice's length disagrees with `s` (the caller's shapes come from the tensors).
pub fn conv_relu_forward(s: &ConvShape, x: &[f32], w: &[f32], b: &[f32]) -> Vec<f32> {
    assert!(s.is_valid(), "conv: invalid shape {s:?}");
    assert_eq!(x.len(), s.batch * s.input_len(), "conv: input length");
    assert_eq!(w.len(), s.filters * s.patch(), "conv: weight length");
    assert_eq!(b.len(), s.filters, "conv: bias length");
    let (p, ow, patch) = (s.positions(), s.out_width(), s.patch());
    let mut y = vec![0.0f32; s.batch * s.output_len()];
    // One task per (sample, tile): a batch of one still uses every thread.
    let tiles: Vec<(usize, usize)> = s.tiles().collect();
    let tasks: Vec<(usize, (usize, usize))> = (0..s.batch)
        .flat_map(|n| tiles.iter().map(move |&t| (n, t)))
        .collect();
    let phased: Vec<std::borrow::Cow<'_, [f32]>> = x
        .par_chunks(s.input_len())
        .map(|xs| phases(s, xs))
        .collect();
    let outputs: Vec<(usize, (usize, usize), Vec<f32>)> = tasks
        .into_par_iter()
        .map_init(Vec::new, |cols: &mut Vec<f32>, (n, (r0, r1))| {
            let tp = (r1 - r0) * ow;
            cols.resize(patch * tp, 0.0);
            im2col(s, &phased[n], (r0, r1), cols);
            // Each filter's rows start at its bias (a plain fill: a flat_map collect here
            // was a fifth of the first layer's time).
            let mut out = Vec::with_capacity(s.filters * tp);
            for &bias in b {
                out.resize(out.len() + tp, bias);
            }
            matmul(
                &mut out,
                Mat::row_major(s.filters, tp),
                true,
                w,
                Mat::row_major(s.filters, patch),
                cols,
                Mat::row_major(patch, tp),
            );
            for v in &mut out {
                *v = v.max(0.0);
            }
            (n, (r0, r1), out)
        })
        .collect();
    for (n, (r0, r1), out) in outputs {
        let tp = (r1 - r0) * ow;
        for o in 0..s.filters {
            let at = n * s.output_len() + o * p + r0 * ow;
            y[at..at + tp].copy_from_slice(&out[o * tp..(o + 1) * tp]);
        }
    }
    y
}

/// The gradients of [`conv_relu_forward`]'s output `y` given `dy`.
#[derive(Clone, Debug, PartialEq)]
pub struct ConvGrads {
    /// `[batch, channels, height, width]`, when asked for.
    pub x: Option<Vec<f32>>,
    /// `[filters, channels, kernel, kernel]`.
    pub weight: Vec<f32>,
    /// `[filters]`.
    pub bias: Vec<f32>,
}

/// The backward pass of [`conv_relu_forward`], from its inputs, its output `y` (whose sign
/// is the ReLU's mask) and the output's gradient `dy`.
///
/// # Panics
/// When a slice's length disagrees with `s`.
pub fn conv_relu_backward(
    s: &ConvShape,
    x: &[f32],
    w: &[f32],
    y: &[f32],
    dy: &[f32],
    want_x: bool,
) -> ConvGrads {
    assert!(s.is_valid(), "conv: invalid shape {s:?}");
    assert_eq!(x.len(), s.batch * s.input_len(), "conv: input length");
    assert_eq!(w.len(), s.filters * s.patch(), "conv: weight length");
    assert_eq!(y.len(), s.batch * s.output_len(), "conv: output length");
    assert_eq!(dy.len(), y.len(), "conv: output gradient length");
    let (p, ow, patch, il, ol) = (
        s.positions(),
        s.out_width(),
        s.patch(),
        s.input_len(),
        s.output_len(),
    );
    let mut dx = if want_x {
        vec![0.0f32; s.batch * il]
    } else {
        Vec::new()
    };
    let blocks = s.batch.div_ceil(GRADIENT_BLOCK);
    let block = |bi: usize, dx_block: &mut [f32]| -> (Vec<f32>, Vec<f32>) {
        let mut dw = vec![0.0f32; s.filters * patch];
        let mut db = vec![0.0f32; s.filters];
        let mut g = vec![0.0f32; ol];
        let mut cols = Vec::new();
        let mut dcols = Vec::new();
        for n in bi * GRADIENT_BLOCK..((bi + 1) * GRADIENT_BLOCK).min(s.batch) {
            let ys = &y[n * ol..(n + 1) * ol];
            let dys = &dy[n * ol..(n + 1) * ol];
            for ((g, &y), &d) in g.iter_mut().zip(ys).zip(dys) {
                *g = if y > 0.0 { d } else { 0.0 };
            }
            for (o, db) in db.iter_mut().enumerate() {
                *db += g[o * p..(o + 1) * p].iter().sum::<f32>();
            }
            let xs = phases(s, &x[n * il..(n + 1) * il]);
            for (r0, r1) in s.tiles() {
                let tp = (r1 - r0) * ow;
                cols.resize(patch * tp, 0.0);
                im2col(s, &xs, (r0, r1), &mut cols);
                let g_tile = Mat {
                    rows: s.filters,
                    cols: tp,
                    offset: r0 * ow,
                    rs: p,
                    cs: 1,
                };
                // dW += g cols^T
                matmul(
                    &mut dw,
                    Mat::row_major(s.filters, patch),
                    true,
                    &g,
                    g_tile,
                    &cols,
                    Mat::row_major(patch, tp).transposed(),
                );
                if want_x {
                    // dcols = W^T g, added back into dx.
                    dcols.resize(patch * tp, 0.0);
                    matmul(
                        &mut dcols,
                        Mat::row_major(patch, tp),
                        false,
                        w,
                        Mat::row_major(s.filters, patch).transposed(),
                        &g,
                        g_tile,
                    );
                    let k = n - bi * GRADIENT_BLOCK;
                    col2im(s, &dcols, (r0, r1), &mut dx_block[k * il..(k + 1) * il]);
                }
            }
        }
        (dw, db)
    };
    let partial: Vec<(Vec<f32>, Vec<f32>)> = if want_x {
        dx.par_chunks_mut(GRADIENT_BLOCK * il)
            .enumerate()
            .map(|(bi, dxb)| block(bi, dxb))
            .collect()
    } else {
        (0..blocks)
            .into_par_iter()
            .map(|bi| block(bi, &mut []))
            .collect()
    };
    let mut weight = vec![0.0f32; s.filters * patch];
    let mut bias = vec![0.0f32; s.filters];
    for (dw, db) in partial {
        for (a, v) in weight.iter_mut().zip(&dw) {
            *a += v;
        }
        for (a, v) in bias.iter_mut().zip(&db) {
            *a += v;
        }
    }
    ConvGrads {
        x: want_x.then_some(dx),
        weight,
        bias,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The (input index, weight index) pairs that output `(n, o, oy, ox)` sums over.
    fn taps(
        s: &ConvShape,
        n: usize,
        o: usize,
        oy: usize,
        ox: usize,
    ) -> impl Iterator<Item = (usize, usize)> + '_ {
        let k = s.kernel;
        (0..s.channels).flat_map(move |c| {
            (0..k * k).map(move |t| {
                let (ky, kx) = (t / k, t % k);
                let xi = ((n * s.channels + c) * s.height + oy * s.stride + ky) * s.width
                    + ox * s.stride
                    + kx;
                (xi, ((o * s.channels + c) * k + ky) * k + kx)
            })
        })
    }

    /// The convolution written as its definition.
    fn direct(s: &ConvShape, x: &[f32], w: &[f32], b: &[f32]) -> Vec<f32> {
        let (oh, ow) = (s.out_height(), s.out_width());
        let mut y = vec![0.0; s.batch * s.output_len()];
        for n in 0..s.batch {
            for o in 0..s.filters {
                for oy in 0..oh {
                    for ox in 0..ow {
                        let mut acc = f64::from(b[o]);
                        for (xi, wi) in taps(s, n, o, oy, ox) {
                            acc += f64::from(x[xi]) * f64::from(w[wi]);
                        }
                        y[((n * s.filters + o) * oh + oy) * ow + ox] = acc.max(0.0) as f32;
                    }
                }
            }
        }
        y
    }

    fn values(n: usize, seed: u32) -> Vec<f32> {
        (0..n)
            .map(|i| {
                let h = (i as u32).wrapping_mul(2_654_435_761).wrapping_add(seed) >> 8;
                (h % 2001) as f32 / 1000.0 - 1.0
            })
            .collect()
    }

    fn shapes() -> [ConvShape; 3] {
        [
            ConvShape {
                batch: 5,
                channels: 3,
                height: 15,
                width: 17,
                filters: 4,
                kernel: 7,
                stride: 2,
            },
            ConvShape {
                batch: 6,
                channels: 5,
                height: 9,
                width: 8,
                filters: 3,
                kernel: 5,
                stride: 1,
            },
            ConvShape {
                batch: 1,
                channels: 2,
                height: 5,
                width: 5,
                filters: 2,
                kernel: 5,
                stride: 1,
            },
        ]
    }

    #[test]
    fn forward_matches_the_definition() {
        let (mut clipped, mut passed) = (false, false);
        for s in shapes() {
            let x = values(s.batch * s.input_len(), 1);
            let w = values(s.filters * s.patch(), 2);
            let b = values(s.filters, 3);
            let y = conv_relu_forward(&s, &x, &w, &b);
            let want = direct(&s, &x, &w, &b);
            for (a, e) in y.iter().zip(&want) {
                assert!((a - e).abs() < 1e-4, "{s:?}: {a} vs {e}");
            }
            clipped |= y.contains(&0.0);
            passed |= y.iter().any(|&v| v > 0.0);
        }
        assert!(clipped && passed, "the ReLU's both sides are exercised");
    }

    /// The backward pass written as its definition, in f64: each output position's masked
    /// gradient `g` adds `g * x` to its weights, `g` to its bias and `g * w` to its inputs.
    fn direct_backward(
        s: &ConvShape,
        x: &[f32],
        w: &[f32],
        y: &[f32],
        dy: &[f32],
    ) -> [Vec<f64>; 3] {
        let (oh, ow) = (s.out_height(), s.out_width());
        let mut dx = vec![0.0; x.len()];
        let mut dw = vec![0.0; w.len()];
        let mut db = vec![0.0; s.filters];
        for n in 0..s.batch {
            for (o, db) in db.iter_mut().enumerate() {
                for oy in 0..oh {
                    for ox in 0..ow {
                        let yi = ((n * s.filters + o) * oh + oy) * ow + ox;
                        let g = if y[yi] > 0.0 { f64::from(dy[yi]) } else { 0.0 };
                        *db += g;
                        for (xi, wi) in taps(s, n, o, oy, ox) {
                            dw[wi] += g * f64::from(x[xi]);
                            dx[xi] += g * f64::from(w[wi]);
                        }
                    }
                }
            }
        }
        [dx, dw, db]
    }

    fn assert_close(s: &ConvShape, name: &str, got: &[f32], want: &[f64]) {
        assert_eq!(got.len(), want.len(), "{s:?} {name}: length");
        for (i, (a, e)) in got.iter().zip(want).enumerate() {
            assert!(
                (f64::from(*a) - e).abs() < 1e-4 * (1.0 + e.abs()),
                "{s:?} {name}[{i}]: {a} vs {e}"
            );
        }
    }

    #[test]
    fn backward_matches_the_definition() {
        for s in shapes() {
            let x = values(s.batch * s.input_len(), 4);
            let w = values(s.filters * s.patch(), 5);
            let b = values(s.filters, 6);
            let dy = values(s.batch * s.output_len(), 7);
            let y = conv_relu_forward(&s, &x, &w, &b);
            let grads = conv_relu_backward(&s, &x, &w, &y, &dy, true);
            let [dx, dw, db] = direct_backward(&s, &x, &w, &y, &dy);
            assert!(dx.iter().any(|v| v.abs() > 0.1), "{s:?}: a trivial case");
            assert_close(&s, "x", grads.x.as_deref().unwrap_or(&[]), &dx);
            assert_close(&s, "weight", &grads.weight, &dw);
            assert_close(&s, "bias", &grads.bias, &db);
            let without_x = conv_relu_backward(&s, &x, &w, &y, &dy, false);
            assert_eq!(without_x.x, None);
            assert_eq!(without_x.weight, grads.weight);
            assert_eq!(without_x.bias, grads.bias);
        }
    }

    /// The same bytes on one thread as on several: the weight and bias gradients are
    /// summed in fixed blocks, whatever the pool.
    #[test]
    fn results_do_not_depend_on_the_number_of_threads() {
        let s = ConvShape {
            batch: 11,
            channels: 4,
            height: 12,
            width: 13,
            filters: 3,
            kernel: 5,
            stride: 1,
        };
        let x = values(s.batch * s.input_len(), 8);
        let w = values(s.filters * s.patch(), 9);
        let b = values(s.filters, 10);
        let dy = values(s.batch * s.output_len(), 11);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap_or_else(|e| panic!("a pool of {threads} threads: {e}"));
            pool.install(|| {
                let y = conv_relu_forward(&s, &x, &w, &b);
                let g = conv_relu_backward(&s, &x, &w, &y, &dy, true);
                (y, g)
            })
        };
        let one = run(1);
        for threads in [2, 3, 8] {
            assert!(run(threads) == one, "{threads} threads differ from one");
        }
    }
}
