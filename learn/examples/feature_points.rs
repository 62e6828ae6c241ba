//! Does a trained policy's vision see where the task's object is? For every successful
//! episode of the datasets, the model's feature points `f_t` on the episode's first frame
//! are compared with where the demonstration first closed the gripper (the mean of its
//! three points at the first tick the demonstrated command is closed): per feature point
//! the correlation of its x and y with that place's x and y across episodes, and how much
//! of the place a least-squares fit from all feature points explains on episodes it was
//! not fitted on (R^2, even episodes fit, odd ones scored). A policy whose first frame
//! carries no news of the grasp's place can only go to the demonstrations' mean. Then the
//! first tick's linear velocity, as demonstrated and as the model gives it on that frame:
//! how each follows the place, and how much of the demonstrated one the feature points
//! explain.
//!
//! With `--score DATASET_DIR...` after them, the fits are made on the first datasets and
//! scored on these (say the train split's demonstrations, then scripted ones from the test
//! split's states): does what the vision knows, and what the model does, carry over to
//! states no demonstration started from?
//!
//! `feature_points MODEL_DIR DATASET_DIR... [--score DATASET_DIR...]` (prints one JSON
//! object).
use burn::tensor::Device;
use nalgebra::{DMatrix, DVector};
use vril_learn::policy::{Network, PolicyMeta, load_weights};
use vril_learn::train::TrainingData;

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    if saa <= 0.0 || sbb <= 0.0 {
        0.0
    } else {
        sab / (saa * sbb).sqrt()
    }
}

/// R^2 on the odd rows of a ridge least-squares fit of `y` from `x` on the even rows.
fn held_out_r2(x: &[Vec<f64>], y: &[f64]) -> f64 {
    let rows = |odd: bool| -> Vec<usize> { (0..y.len()).filter(|i| (i % 2 == 1) == odd).collect() };
    let pick = |idx: &[usize]| -> (Vec<Vec<f64>>, Vec<f64>) {
        (
            idx.iter().map(|&i| x[i].clone()).collect(),
            idx.iter().map(|&i| y[i]).collect(),
        )
    };
    let ((fx, fy), (sx, sy)) = (pick(&rows(false)), pick(&rows(true)));
    fit_scored_r2(&fx, &fy, &sx, &sy)
}

/// R^2 on `(score_x, score_y)` of a ridge least-squares fit of `fit_y` from `fit_x`.
fn fit_scored_r2(fit_x: &[Vec<f64>], fit_y: &[f64], score_x: &[Vec<f64>], score_y: &[f64]) -> f64 {
    let k = fit_x[0].len() + 1;
    let design = |x: &[Vec<f64>]| {
        DMatrix::from_fn(x.len(), k, |r, c| if c == 0 { 1.0 } else { x[r][c - 1] })
    };
    let a = design(fit_x);
    let b = DVector::from_column_slice(fit_y);
    let gram = a.transpose() * &a + DMatrix::identity(k, k) * 1e-6;
    let Some(w) = gram.cholesky().map(|c| c.solve(&(a.transpose() * b))) else {
        return f64::NAN;
    };
    let pred = design(score_x) * w;
    let mean = score_y.iter().sum::<f64>() / score_y.len() as f64;
    let (mut res, mut tot) = (0.0, 0.0);
    for (r, y) in score_y.iter().enumerate() {
        res += (y - pred[r]).powi(2);
        tot += (y - mean).powi(2);
    }
    1.0 - res / tot
}

/// What the model gives on one set of episodes.
#[derive(Default)]
struct Collected {
    /// The feature points on each episode's first frame.
    feats: Vec<Vec<f64>>,
    /// Where each episode first closes the gripper (x, y, normalised).
    place: Vec<[f64; 2]>,
    /// The first tick's linear velocity (x, y), demonstrated and as the model gives it.
    shown: Vec<[f64; 2]>,
    given: Vec<[f64; 2]>,
    /// The same at later ticks, where the history has the motion too.
    shown_at: Vec<Vec<[f64; 2]>>,
    given_at: Vec<Vec<[f64; 2]>>,
    /// Every sample's (omega, v), demonstrated and given.
    all_shown: Vec<Vec<f64>>,
    all_given: Vec<Vec<f64>>,
}

const TICKS: [usize; 4] = [0, 2, 5, 10];

fn collect(
    network: &Network,
    set: &TrainingData,
    device: &Device,
) -> Result<Collected, Box<dyn std::error::Error>> {
    let mut c = Collected {
        shown_at: vec![Vec::new(); TICKS.len()],
        given_at: vec![Vec::new(); TICKS.len()],
        all_shown: vec![Vec::new(); 6],
        all_given: vec![Vec::new(); 6],
        ..Collected::default()
    };
    let mut start = 0;
    for source in &set.sources {
        let range: Vec<usize> = (start..start + source.samples).collect();
        start += source.samples;
        let batch = set.batch(&range, device);
        let control = batch.control.into_data().as_slice::<f32>()?.to_vec();
        let points = batch
            .inputs
            .points
            .clone()
            .into_data()
            .as_slice::<f32>()?
            .to_vec();
        let width = points.len() / range.len();
        let Some(t) = (0..range.len()).find(|&t| control[t * 7 + 6] >= 0.5) else {
            continue;
        };
        // p_t's three points, x then y: the newest tick comes first (normalised, which
        // is affine per axis and leaves the correlations as they are).
        let row = &points[t * width..t * width + 9];
        let mean = |axis: usize| f64::from(row[axis] + row[3 + axis] + row[6 + axis]) / 3.0;
        c.place.push([mean(0), mean(1)]);
        let out = network.forward(batch.inputs.clone());
        let u = out.control.into_data().as_slice::<f32>()?.to_vec();
        for (k, &tick) in TICKS.iter().enumerate() {
            let t = tick.min(range.len() - 1);
            c.shown_at[k].push([f64::from(control[t * 7 + 3]), f64::from(control[t * 7 + 4])]);
            c.given_at[k].push([f64::from(u[t * 7 + 3]), f64::from(u[t * 7 + 4])]);
        }
        for t in 0..range.len() {
            for d in 0..6 {
                c.all_shown[d].push(f64::from(control[t * 7 + d]));
                c.all_given[d].push(f64::from(u[t * 7 + d]));
            }
        }
        c.shown.push([f64::from(control[3]), f64::from(control[4])]);
        c.given.push([f64::from(u[3]), f64::from(u[4])]);
        let f = out
            .features
            .narrow(0, 0, 1)
            .into_data()
            .as_slice::<f32>()?
            .to_vec();
        c.feats
            .push(f.into_iter().map(f64::from).collect::<Vec<f64>>());
    }
    Ok(c)
}

/// The fits of the fitted episodes scored on `dirs`' episodes (null without `--score`).
#[allow(clippy::too_many_arguments)]
fn scored_section(
    network: &Network,
    dirs: &[std::path::PathBuf],
    meta: &PolicyMeta,
    device: &Device,
    feats: &[Vec<f64>],
    px: &[f64],
    py: &[f64],
    shown: &[[f64; 2]],
) -> Result<serde_json::Value, Box<dyn std::error::Error>> {
    if dirs.is_empty() {
        return Ok(serde_json::Value::Null);
    }
    let c = collect(network, &load(dirs, meta)?, device)?;
    if c.feats.len() < 2 {
        return Err(format!("only {} scored episodes close the gripper", c.feats.len()).into());
    }
    let axis = |v: &[[f64; 2]], a: usize| v.iter().map(|p| p[a]).collect::<Vec<f64>>();
    let (sx, sy) = (
        c.place.iter().map(|p| p[0]).collect::<Vec<f64>>(),
        c.place.iter().map(|p| p[1]).collect::<Vec<f64>>(),
    );
    let mean_abs = |a: &[f64], b: &[f64]| {
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f64>() / a.len() as f64
    };
    Ok(serde_json::json!({
        "datasets": dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>(),
        "episodes": c.feats.len(),
        "r2_place_x_fit_on_first": fit_scored_r2(feats, px, &c.feats, &sx),
        "r2_place_y_fit_on_first": fit_scored_r2(feats, py, &c.feats, &sy),
        "r2_shown_vx_fit_on_first": fit_scored_r2(feats, &axis(shown, 0), &c.feats, &axis(&c.shown, 0)),
        "r2_shown_vy_fit_on_first": fit_scored_r2(feats, &axis(shown, 1), &c.feats, &axis(&c.shown, 1)),
        "first_velocity": {
            "r_shown_vx_place_x": correlation(&axis(&c.shown, 0), &sx),
            "r_shown_vy_place_y": correlation(&axis(&c.shown, 1), &sy),
            "r_given_vx_place_x": correlation(&axis(&c.given, 0), &sx),
            "r_given_vy_place_y": correlation(&axis(&c.given, 1), &sy),
            "r_given_shown_vx": correlation(&axis(&c.given, 0), &axis(&c.shown, 0)),
            "r_given_shown_vy": correlation(&axis(&c.given, 1), &axis(&c.shown, 1)),
            "mean_abs_given_minus_shown_vx_vy": [
                mean_abs(&axis(&c.given, 0), &axis(&c.shown, 0)),
                mean_abs(&axis(&c.given, 1), &axis(&c.shown, 1)),
            ],
        },
        "given_against_shown_by_tick": TICKS.iter().enumerate().map(|(k, t)| serde_json::json!({
            "tick": t,
            "r_vx": correlation(&axis(&c.given_at[k], 0), &axis(&c.shown_at[k], 0)),
            "r_vy": correlation(&axis(&c.given_at[k], 1), &axis(&c.shown_at[k], 1)),
        })).collect::<Vec<_>>(),
        "all_samples_r_given_shown_omega_v": (0..6)
            .map(|d| correlation(&c.all_given[d], &c.all_shown[d]))
            .collect::<Vec<_>>(),
    }))
}

fn load(
    dirs: &[std::path::PathBuf],
    meta: &PolicyMeta,
) -> Result<TrainingData, Box<dyn std::error::Error>> {
    let mut set = TrainingData::load(dirs, &meta.network, 0.0, 0)?;
    set.normalizer = meta.normalizer.clone();
    Ok(set)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<std::path::PathBuf> = std::env::args_os().skip(1).map(Into::into).collect();
    const USAGE: &str = "usage: feature_points MODEL_DIR DATASET_DIR... [--score DATASET_DIR...]";
    let [model, rest @ ..] = args.as_slice() else {
        return Err(USAGE.into());
    };
    let split = rest.iter().position(|a| a.as_os_str() == "--score");
    let (data, scored) = match split {
        Some(i) => (&rest[..i], &rest[i + 1..]),
        None => (rest, &rest[..0]),
    };
    if data.is_empty() || (split.is_some() && scored.is_empty()) {
        return Err(USAGE.into());
    }
    let device = Device::flex();
    let meta = PolicyMeta::read(model)?;
    let network = load_weights(
        Network::new(&meta.network, &meta.heads, 0, &device),
        &model.join("weights.bpk"),
    )?;
    let Collected {
        feats,
        place,
        shown,
        given,
        shown_at,
        given_at,
        all_shown,
        all_given,
    } = collect(&network, &load(data, &meta)?, &device)?;
    if feats.len() < 4 {
        return Err(format!("only {} episodes close the gripper", feats.len()).into());
    }
    let k = feats[0].len() / 2;
    let column = |j: usize| feats.iter().map(|f| f[j]).collect::<Vec<f64>>();
    let target = |a: usize| place.iter().map(|p| p[a]).collect::<Vec<f64>>();
    let (px, py) = (target(0), target(1));
    let axis = |v: &[[f64; 2]], a: usize| v.iter().map(|p| p[a]).collect::<Vec<f64>>();
    let mut per_point = Vec::new();
    for i in 0..k {
        let (fx, fy) = (column(i), column(k + i));
        let sd = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            (v.iter().map(|a| (a - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
        };
        per_point.push(serde_json::json!({
            "point": i,
            "spread_xy": [sd(&fx), sd(&fy)],
            "r_fx_place_x": correlation(&fx, &px),
            "r_fx_place_y": correlation(&fx, &py),
            "r_fy_place_x": correlation(&fy, &px),
            "r_fy_place_y": correlation(&fy, &py),
        }));
    }
    let command = std::iter::once("cargo run -p vril-learn --example feature_points --".to_owned())
        .chain(args.iter().map(|a| a.display().to_string()))
        .collect::<Vec<_>>()
        .join(" ");
    let out = serde_json::json!({
        "command": command,
        "model": model.display().to_string(),
        "episodes": feats.len(),
        "softmax_gains": network.softmax_gains(),
        "held_out_r2_place_x": held_out_r2(&feats, &px),
        "held_out_r2_place_y": held_out_r2(&feats, &py),
        "first_velocity": {
            "r_shown_vx_place_x": correlation(&axis(&shown, 0), &px),
            "r_shown_vy_place_y": correlation(&axis(&shown, 1), &py),
            "r_given_vx_place_x": correlation(&axis(&given, 0), &px),
            "r_given_vy_place_y": correlation(&axis(&given, 1), &py),
            "r_given_shown_vx": correlation(&axis(&given, 0), &axis(&shown, 0)),
            "r_given_shown_vy": correlation(&axis(&given, 1), &axis(&shown, 1)),
            "held_out_r2_shown_vx_from_points": held_out_r2(&feats, &axis(&shown, 0)),
            "held_out_r2_shown_vy_from_points": held_out_r2(&feats, &axis(&shown, 1)),
        },
        "given_against_shown_by_tick": TICKS.iter().enumerate().map(|(k, t)| serde_json::json!({
            "tick": t,
            "r_vx": correlation(&axis(&given_at[k], 0), &axis(&shown_at[k], 0)),
            "r_vy": correlation(&axis(&given_at[k], 1), &axis(&shown_at[k], 1)),
        })).collect::<Vec<_>>(),
        "all_samples_r_given_shown_omega_v": (0..6)
            .map(|d| correlation(&all_given[d], &all_shown[d]))
            .collect::<Vec<_>>(),
        "all_samples_mean_abs_shown_omega_v": (0..6)
            .map(|d| all_shown[d].iter().map(|a| a.abs()).sum::<f64>() / all_shown[d].len() as f64)
            .collect::<Vec<_>>(),
        "points": per_point,
        "scored": scored_section(&network, scored, &meta, &device, &feats, &px, &py, &shown)?,
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
