//! [`conv`](super::conv)'s kernels as a burn operation with its own backward pass: a burn
//! backend extension for `flex` and for autodiff over `flex`, called through
//! [`conv_relu`] on ordinary tensors.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::tensor::FloatTensor;
use burn::backend::{
    Autodiff, Backend, Dispatch, DispatchDevice, Flex, TensorMetadata, backend_extension,
};
use burn::tensor::activation::relu;
use burn::tensor::module::conv2d;
use burn::tensor::ops::ConvOptions;
use burn::tensor::{DType, Tensor, TensorData};

use super::conv::{ConvShape, conv_relu_backward, conv_relu_forward};

/// `relu(conv(x, weight) + bias)`, valid padding, square stride.
#[backend_extension(Flex, Autodiff)]
pub trait ConvReluBackend: Backend {
    /// `x` `[batch, in, h, w]`, `weight` `[out, in, k, k]`, `bias` `[out]`.
    fn conv_relu(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        stride: usize,
    ) -> FloatTensor<Self>;
}

type FlexTensor = FloatTensor<Flex>;

/// The shape of the convolution of `x` by `weight`.
///
/// # Panics
/// When the tensors' ranks or channels disagree: the network's layers fix both.
fn shape_of(x: &FlexTensor, weight: &FlexTensor, stride: usize) -> ConvShape {
    let xs = x.shape();
    let ws = weight.shape();
    assert!(
        xs.num_dims() == 4 && ws.num_dims() == 4 && xs[1] == ws[1] && ws[2] == ws[3],
        "conv_relu: input {xs:?} and weight {ws:?} do not fit"
    );
    ConvShape {
        batch: xs[0],
        channels: xs[1],
        height: xs[2],
        width: xs[3],
        filters: ws[0],
        kernel: ws[2],
        stride,
    }
}

/// A tensor's floats, contiguous (a copy only when its layout is not).
fn floats(t: &FlexTensor) -> std::borrow::Cow<'_, [f32]> {
    assert_eq!(t.dtype(), DType::F32, "conv_relu: f32 tensors only");
    match t.as_slice::<f32>() {
        Some(s) => std::borrow::Cow::Borrowed(s),
        None => std::borrow::Cow::Owned(
            t.to_contiguous()
                .as_slice::<f32>()
                .map(<[f32]>::to_vec)
                .unwrap_or_default(),
        ),
    }
}

fn tensor(values: Vec<f32>, shape: Vec<usize>) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape))
}

impl ConvReluBackend for Flex {
    fn conv_relu(x: FlexTensor, weight: FlexTensor, bias: FlexTensor, stride: usize) -> FlexTensor {
        let s = shape_of(&x, &weight, stride);
        let y = conv_relu_forward(&s, &floats(&x), &floats(&weight), &floats(&bias));
        tensor(y, vec![s.batch, s.filters, s.out_height(), s.out_width()])
    }
}

/// The backward step: the inputs and the output (the ReLU's mask) kept from the forward.
#[derive(Debug)]
struct ConvReluStep;

impl Backward<Flex, 3> for ConvReluStep {
    type State = (FlexTensor, FlexTensor, FlexTensor, usize);

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_weight, node_bias] = ops.parents;
        let dy = grads.consume::<Flex>(&ops.node);
        let (x, weight, y, stride) = ops.state;
        let s = shape_of(&x, &weight, stride);
        let g = conv_relu_backward(
            &s,
            &floats(&x),
            &floats(&weight),
            &floats(&y),
            &floats(&dy),
            node_x.is_some(),
        );
        if let (Some(node), Some(dx)) = (node_x, g.x) {
            grads.register::<Flex>(node.id, tensor(dx, x.shape().to_vec()));
        }
        if let Some(node) = node_weight {
            grads.register::<Flex>(node.id, tensor(g.weight, weight.shape().to_vec()));
        }
        if let Some(node) = node_bias {
            grads.register::<Flex>(node.id, tensor(g.bias, vec![s.filters]));
        }
    }
}

impl<C: CheckpointStrategy> ConvReluBackend for Autodiff<Flex, C> {
    fn conv_relu(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        stride: usize,
    ) -> FloatTensor<Self> {
        match ConvReluStep
            .prepare::<C>([x.node(), weight.node(), bias.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let (xp, wp) = (x.primitive().clone(), weight.primitive().clone());
                let y = Flex::conv_relu(
                    x.into_primitive(),
                    weight.into_primitive(),
                    bias.into_primitive(),
                    stride,
                );
                prep.finish((xp, wp, y.clone(), stride), y)
            }
            OpsKind::UnTracked(prep) => prep.finish(Flex::conv_relu(
                x.into_primitive(),
                weight.into_primitive(),
                bias.into_primitive(),
                stride,
            )),
        }
    }
}

/// `relu(conv(x, weight) + bias)` on tensors of any device: on `flex` (with or without
/// autodiff) vril's kernels, through the extension; on any other device (the `wgpu`
/// build's GPU) burn's own `relu(conv2d(..))`, which is what the extension's kernels are
/// tested against.
pub fn conv_relu(x: Tensor<4>, weight: Tensor<4>, bias: Tensor<1>, stride: usize) -> Tensor<4> {
    if !on_flex(&x) {
        let options = ConvOptions::new([stride, stride], [0, 0], [1, 1], 1);
        return relu(conv2d(x, weight, Some(bias), options));
    }
    Tensor::from_dispatch(<Dispatch as ConvReluBackend>::conv_relu(
        x.into_dispatch(),
        weight.into_dispatch(),
        bias.into_dispatch(),
        stride,
    ))
}

/// Whether a tensor lives on `flex`, with or without autodiff.
fn on_flex(x: &Tensor<4>) -> bool {
    matches!(
        x.device().as_dispatch().clone().inner(),
        DispatchDevice::Flex(_)
    )
}
