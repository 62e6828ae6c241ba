//! The losses of Eqs. 4 to 8, each the mean over the batch of a per-sample value.

use burn::tensor::Tensor;
use burn::tensor::activation::relu;

use super::config::LossWeights;

/// Keeps `arccos` away from its infinite slope at +-1.
const COS_LIMIT: f32 = 1.0 - 1e-6;
/// Below this product of norms the direction is undefined and the loss is taken as the
/// angle to a zero-gradient constant (pi / 2 for a zero vector).
const NORM_FLOOR: f32 = 1e-8;

/// Eq. 4, l2: `||a - b||^2` per sample, averaged.
pub fn l2(a: Tensor<2>, b: Tensor<2>) -> Tensor<1> {
    (a - b).powi_scalar(2).sum_dim(1).mean()
}

/// Eq. 4, l1: `||a - b||_1` per sample, averaged.
pub fn l1(a: Tensor<2>, b: Tensor<2>) -> Tensor<1> {
    (a - b).abs().sum_dim(1).mean()
}

/// Eq. 5: `arccos(a.b / (|a| |b|))` per sample, in [0, pi], averaged. Where either vector
/// is zero the cosine is taken as 0 (the angle pi / 2) with a finite gradient, and the
/// cosine is clamped inside (-1, 1) so the slope of `arccos` stays finite.
pub fn direction(predicted: Tensor<2>, demonstrated: Tensor<2>) -> Tensor<1> {
    let dot = (predicted.clone() * demonstrated.clone()).sum_dim(1);
    let na = (predicted.powi_scalar(2).sum_dim(1))
        .add_scalar(NORM_FLOOR * NORM_FLOOR)
        .sqrt();
    let nb = (demonstrated.powi_scalar(2).sum_dim(1))
        .add_scalar(NORM_FLOOR * NORM_FLOOR)
        .sqrt();
    let cos = (dot / (na * nb)).clamp(-COS_LIMIT, COS_LIMIT);
    cos.acos().mean()
}

/// Eq. 6: sigmoid cross-entropy of logits against 0/1 labels, in the stable form
/// `max(x, 0) - x z + log(1 + exp(-|x|))`, averaged.
pub fn gripper_cross_entropy(logit: Tensor<2>, closed: Tensor<2>) -> Tensor<1> {
    let softplus = logit.clone().abs().neg().exp().add_scalar(1.0).log();
    (relu(logit.clone()) - logit * closed + softplus)
        .sum_dim(1)
        .mean()
}

/// Eq. 8 with a mask: `||a - b||^2` per sample where `mask` is 1, averaged over the
/// samples that have the label (0 when none has).
pub fn masked_l2(a: Tensor<2>, b: Tensor<2>, mask: Tensor<2>) -> Tensor<1> {
    let per = (a - b).powi_scalar(2).sum_dim(1) * mask.clone();
    let count = mask.sum().clamp_min(1.0);
    per.sum() / count
}

/// Every term of Eq. 7 for one batch, and their weighted sum.
#[derive(Clone, Debug)]
pub struct LossTerms {
    /// The weighted total (what is minimised).
    pub total: Tensor<1>,
    /// `L_l2` of the velocities.
    pub l2: Tensor<1>,
    /// `L_l1` of the velocities.
    pub l1: Tensor<1>,
    /// `L_c`.
    pub direction: Tensor<1>,
    /// `L_g`.
    pub gripper: Tensor<1>,
    /// `L_aux` per head, in the network's head order (mm^2).
    pub aux: Vec<Tensor<1>>,
}

/// Eq. 7 from the control output `[n, 7]` and the demonstrated `[n, 7]` (velocities and a
/// 0/1 gripper), plus `(prediction_mm, label_mm, mask)` per auxiliary head.
pub fn total(
    weights: &LossWeights,
    control: Tensor<2>,
    demonstrated: Tensor<2>,
    aux: Vec<(Tensor<2>, Tensor<2>, Tensor<2>)>,
) -> LossTerms {
    let u_hat = control.clone().narrow(1, 0, 6);
    let u = demonstrated.clone().narrow(1, 0, 6);
    let g_hat = control.narrow(1, 6, 1);
    let g = demonstrated.narrow(1, 6, 1);
    let (l2v, l1v) = match weights.control_dims {
        // Scaling both sides scales the error.
        Some(dims) => {
            let s = Tensor::<1>::from_data(
                burn::tensor::TensorData::new(dims.to_vec(), [6]),
                &u.device(),
            )
            .reshape([1, 6]);
            let (a, b) = (u_hat.clone() * s.clone(), u.clone() * s);
            (l2(a.clone(), b.clone()), l1(a, b))
        }
        None => (l2(u_hat.clone(), u.clone()), l1(u_hat.clone(), u.clone())),
    };
    let c = direction(u_hat, u);
    let gce = gripper_cross_entropy(g_hat, g);
    let aux: Vec<Tensor<1>> = aux
        .into_iter()
        .map(|(a, b, m)| masked_l2(a, b, m))
        .collect();
    let mut sum = l2v.clone().mul_scalar(weights.l2)
        + l1v.clone().mul_scalar(weights.l1)
        + c.clone().mul_scalar(weights.direction)
        + gce.clone().mul_scalar(weights.gripper);
    for a in &aux {
        sum = sum + a.clone().mul_scalar(weights.aux);
    }
    LossTerms {
        total: sum,
        l2: l2v,
        l1: l1v,
        direction: c,
        gripper: gce,
        aux,
    }
}
