//! An optional structured-light sensor model (in the spirit of a Primesense camera),
//! off by default: depth quantised in disparity so steps grow with the square of the
//! distance, Gaussian disparity noise, and missing returns at grazing angles and at
//! depth edges. Seeded: the same seed and tick give the same frame.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg32;
use vril_sim::CameraIntrinsics;

use crate::target::RgbdFrame;

/// Parameters of the sensor model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorNoise {
    /// Seed of the generator (mixed with the frame's tick).
    pub seed: u64,
    /// Projector-camera baseline (m); Carmine: 7.5 cm.
    pub baseline_m: f64,
    /// Disparity quantisation step (pixels); Primesense: 1/8.
    pub disparity_step_px: f64,
    /// Standard deviation of disparity noise (pixels).
    pub disparity_sigma_px: f64,
    /// A surface seen more obliquely than this from its normal (rad) gives no return.
    pub grazing_limit_rad: f64,
    /// Pixels next to a depth jump bigger than this (m) lose their return with
    /// `edge_dropout` probability.
    pub edge_jump_m: f64,
    /// Probability of losing a return next to a depth edge.
    pub edge_dropout: f64,
}

impl SensorNoise {
    /// The noise model of episode `(task, split, seed)`: every driver of that episode
    /// (scripted, a person, a policy in `vril eval` or through Python) sees the same
    /// noisy frames.
    pub fn for_episode(
        task: vril_sim::tasks::TaskName,
        split: vril_sim::tasks::Split,
        seed: u64,
    ) -> Self {
        Self {
            seed: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(
                task.index() as u64 * 2 + u64::from(split == vril_sim::tasks::Split::Test),
            ),
            ..Self::default()
        }
    }
}

impl Default for SensorNoise {
    fn default() -> Self {
        Self {
            seed: 0,
            baseline_m: 0.075,
            disparity_step_px: 0.125,
            disparity_sigma_px: 0.05,
            grazing_limit_rad: 80f64.to_radians(),
            edge_jump_m: 0.03,
            edge_dropout: 0.5,
        }
    }
}

/// Standard normal sample (Box-Muller).
fn gaussian(rng: &mut Pcg32) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-12);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

impl SensorNoise {
    /// Applies the model to `frame` (depth only; colour is left as rendered). `tick`
    /// decorrelates frames: pass the scene's tick.
    pub fn apply(&self, frame: &mut RgbdFrame, k: &CameraIntrinsics, tick: u64) {
        let (w, h) = (frame.width as usize, frame.height as usize);
        if w < 3 || h < 3 || frame.depth_m.len() != w * h {
            return;
        }
        let mut rng = Pcg32::seed_from_u64(self.seed ^ tick.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let src = frame.depth_m.clone();
        let at = |x: usize, y: usize| f64::from(src[y * w + x]);
        let cos_limit = self.grazing_limit_rad.cos();
        let fb = k.fx * self.baseline_m;
        for y in 0..h {
            for x in 0..w {
                let z = at(x, y);
                if z <= 0.0 {
                    continue;
                }
                let interior = x > 0 && y > 0 && x + 1 < w && y + 1 < h;
                let mut drop = false;
                if interior {
                    let n = [at(x - 1, y), at(x + 1, y), at(x, y - 1), at(x, y + 1)];
                    if n.iter()
                        .any(|&d| d <= 0.0 || (d - z).abs() > self.edge_jump_m)
                    {
                        drop = rng.random::<f64>() < self.edge_dropout;
                    } else {
                        // Surface normal from central differences of back-projected points.
                        let p = |u: usize, v: usize| {
                            let d = at(u, v);
                            nalgebra::Vector3::new(
                                (u as f64 + 0.5 - k.cx) / k.fx * d,
                                (v as f64 + 0.5 - k.cy) / k.fy * d,
                                d,
                            )
                        };
                        let dx = p(x + 1, y) - p(x - 1, y);
                        let dy = p(x, y + 1) - p(x, y - 1);
                        let n = dx.cross(&dy);
                        let ray = p(x, y);
                        if n.norm() > 0.0 {
                            let cos = (n.dot(&ray) / (n.norm() * ray.norm())).abs();
                            drop = cos < cos_limit;
                        }
                    }
                }
                let out = &mut frame.depth_m[y * w + x];
                if drop {
                    *out = 0.0;
                    continue;
                }
                let disparity = fb / z + self.disparity_sigma_px * gaussian(&mut rng);
                let q = (disparity / self.disparity_step_px).round() * self.disparity_step_px;
                let zq = if q > 0.0 { fb / q } else { 0.0 };
                *out = if zq >= k.min_depth_m && zq <= k.max_depth_m {
                    zq as f32
                } else {
                    0.0
                };
            }
        }
    }
}
