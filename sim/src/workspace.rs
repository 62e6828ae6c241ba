//! The reachable workspace of an arm's tool point, derived from its kinematics: joint
//! configurations sampled inside the joint limits are pushed through forward kinematics
//! and the tool points they reach mark cells of a voxel grid. The safety governor clamps
//! targets to the nearest reachable cell.

use std::collections::VecDeque;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

use crate::kinematics::{ARM_DOF, ArmKinematics, ArmVector};
use crate::memo::Memo;

/// Voxel map of the tool points an arm reaches.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Workspace {
    origin: [f64; 3],
    cell: f64,
    dims: [usize; 3],
    /// For every cell, the index of the nearest reachable cell (itself if reachable).
    nearest: Vec<u32>,
    reachable: Vec<bool>,
}

/// Maps already built in this process, by (arm kinematics, samples, cell size): building
/// one takes ~50 ms and every world needs two, so episodes and tests reuse them.
static CACHE: Memo<Workspace> = Memo::new(8);

impl Workspace {
    /// [`Workspace::from_kinematics`], reusing a map this process already built for the
    /// same kinematics and settings (the result is identical: the sampling is seeded).
    pub fn cached(kin: &ArmKinematics, samples: usize, cell: f64) -> Self {
        let key = format!("{kin:?}|{samples}|{cell}");
        let Ok(ws) = CACHE.get_or_try::<std::convert::Infallible>(key, || {
            Ok(Self::from_kinematics(kin, samples, cell))
        });
        ws
    }

    /// Samples `samples` configurations (seeded, so the map is the same on every run)
    /// and builds the map with cells of `cell` metres.
    pub fn from_kinematics(kin: &ArmKinematics, samples: usize, cell: f64) -> Self {
        let mut rng = Pcg64Mcg::seed_from_u64(0x005e_ed0f_a7a5);
        let mut points = Vec::with_capacity(samples);
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for _ in 0..samples {
            let mut q = ArmVector::zeros();
            for i in 0..ARM_DOF {
                let (a, b) = kin.joints[i]
                    .limits
                    .unwrap_or((-std::f64::consts::PI, std::f64::consts::PI));
                q[i] = rng.random_range(a..=b);
            }
            let p = kin.forward(&q).translation.vector;
            lo = lo.inf(&p);
            hi = hi.sup(&p);
            points.push(p);
        }
        let lo = lo - Vector3::repeat(cell);
        let hi = hi + Vector3::repeat(cell);
        let dims = [0, 1, 2].map(|k| (((hi[k] - lo[k]) / cell).ceil() as usize).max(1));
        let n = dims[0] * dims[1] * dims[2];
        let mut reachable = vec![false; n];
        let mut ws = Self {
            origin: [lo.x, lo.y, lo.z],
            cell,
            dims,
            nearest: vec![u32::MAX; n],
            reachable: Vec::new(),
        };
        for p in &points {
            if let Some(i) = ws.index_of(p) {
                reachable[i] = true;
            }
        }
        // Multi-source breadth-first search: every cell learns its nearest reachable cell
        // (in 6-connected steps, then refined by Euclidean distance among neighbours).
        let mut queue = VecDeque::new();
        for (i, &r) in reachable.iter().enumerate() {
            if r {
                ws.nearest[i] = i as u32;
                queue.push_back(i);
            }
        }
        while let Some(i) = queue.pop_front() {
            let src = ws.nearest[i] as usize;
            let neighbours: Vec<usize> = ws.neighbours(i).collect();
            for j in neighbours {
                let better = match ws.nearest[j] {
                    u32::MAX => true,
                    cur => ws.dist2(j, src) < ws.dist2(j, cur as usize),
                };
                if better {
                    let fresh = ws.nearest[j] == u32::MAX;
                    ws.nearest[j] = src as u32;
                    if fresh {
                        queue.push_back(j);
                    }
                }
            }
        }
        ws.reachable = reachable;
        ws
    }

    /// Whether the point (base frame) lies in a reachable cell.
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        self.index_of(p).is_some_and(|i| self.reachable[i])
    }

    /// Fraction of the grid's cells that are reachable (for reports).
    pub fn reachable_volume_m3(&self) -> f64 {
        self.reachable.iter().filter(|r| **r).count() as f64 * self.cell.powi(3)
    }

    /// The point itself if reachable, else the centre of the nearest reachable cell.
    pub fn clamp(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let i = match self.index_of(p) {
            Some(i) => i,
            None => {
                // Outside the grid: clamp into it first.
                let q = Vector3::new(
                    p.x.clamp(
                        self.origin[0],
                        self.origin[0] + self.cell * (self.dims[0] as f64 - 1e-6),
                    ),
                    p.y.clamp(
                        self.origin[1],
                        self.origin[1] + self.cell * (self.dims[1] as f64 - 1e-6),
                    ),
                    p.z.clamp(
                        self.origin[2],
                        self.origin[2] + self.cell * (self.dims[2] as f64 - 1e-6),
                    ),
                );
                match self.index_of(&q) {
                    Some(i) => i,
                    None => return *p,
                }
            }
        };
        if self.reachable[i] {
            return *p;
        }
        match self.nearest[i] {
            u32::MAX => *p,
            n => self.centre(n as usize),
        }
    }

    fn index_of(&self, p: &Vector3<f64>) -> Option<usize> {
        let mut c = [0usize; 3];
        for k in 0..3 {
            let f = (p[k] - self.origin[k]) / self.cell;
            if !(f >= 0.0 && f < self.dims[k] as f64) {
                return None;
            }
            c[k] = f as usize;
        }
        Some(c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2]))
    }

    fn coords(&self, i: usize) -> [usize; 3] {
        [
            i % self.dims[0],
            (i / self.dims[0]) % self.dims[1],
            i / (self.dims[0] * self.dims[1]),
        ]
    }

    fn centre(&self, i: usize) -> Vector3<f64> {
        let c = self.coords(i);
        Vector3::new(
            self.origin[0] + (c[0] as f64 + 0.5) * self.cell,
            self.origin[1] + (c[1] as f64 + 0.5) * self.cell,
            self.origin[2] + (c[2] as f64 + 0.5) * self.cell,
        )
    }

    fn dist2(&self, a: usize, b: usize) -> usize {
        let (x, y) = (self.coords(a), self.coords(b));
        (0..3).map(|k| x[k].abs_diff(y[k]).pow(2)).sum()
    }

    fn neighbours(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        let c = self.coords(i);
        let d = self.dims;
        (0..6).filter_map(move |n| {
            let (k, up) = (n / 2, n % 2 == 1);
            let mut c2 = c;
            if up {
                if c2[k] + 1 >= d[k] {
                    return None;
                }
                c2[k] += 1;
            } else {
                c2[k] = c2[k].checked_sub(1)?;
            }
            Some(c2[0] + d[0] * (c2[1] + d[1] * c2[2]))
        })
    }
}
