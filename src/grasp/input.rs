//! The grasp networks' per-object inputs, built on the backend by
//! [`crate::backend::Backend::mask_d`] from device masks, and the batched pass through the
//! network that both the cascade and `ssgd grasp --mask` take.

use crate::backend::Backend;
use crate::core::error::Result;
use crate::core::sampling::Crop;
use crate::core::shapes::{MaskD, SliceAxis};
use crate::core::tensor::Tensor;
use crate::frame::RgbdFrame;
use crate::models::GraspNetwork;

/// Fails when one of the grasp network's four maps holds a NaN or an infinity.
fn check_maps(maps: &[Tensor]) -> Result<()> {
    for (t, name) in maps.iter().zip(["quality (pos)", "cos 2θ", "sin 2θ", "width"]) {
        t.check_finite("grasp network", || format!("its {name} map"))?;
    }
    Ok(())
}

/// The crops as a `[K, 3]` tensor of (x0, y0, scale).
pub fn crops_tensor(crops: &[Crop]) -> Tensor {
    Tensor::new(&[crops.len(), 3], crops.iter().flat_map(|c| [c.x0, c.y0, c.scale]).collect())
        .expect("three values per crop")
}

/// The frame as `mask_d`'s `[1, 4, H, W]` operand: RGB planes (0-255), then `depth` (m).
pub fn frame_tensor(frame: &RgbdFrame, depth: &[f32]) -> Tensor {
    let n = frame.width * frame.height;
    Tensor::from_fn(&[1, 4, frame.height, frame.width], |i| {
        if i < 3 * n {
            frame.rgb[(i % n) * 3 + i / n] as f32
        } else {
            depth[i - 3 * n]
        }
    })
}

/// Each object's input built on the backend from its device mask (`masks`, as `p.source`
/// says; `boxes` `[K, 4]` the masks' boxes), then one pass of `net` over the batch, read back
/// and checked finite: pos, cos, sin and width `[K, 1, S, S]`, the crop masks `[K, 1, S, S]`,
/// and with `keep_input` the input `[K, 4, S, S]`.
#[allow(clippy::too_many_arguments)]
pub fn batched_maps<B: Backend>(
    b: &B,
    net: &GraspNetwork<B>,
    frame: &RgbdFrame,
    depth: &[f32],
    masks: &B::Tensor,
    boxes: &Tensor,
    crops: &[Crop],
    p: &MaskD,
    keep_input: bool,
) -> Result<Vec<Tensor>> {
    let batch = b.mask_d(
        &b.upload(&frame_tensor(frame, depth))?,
        masks,
        &b.upload(boxes)?,
        &b.upload(&crops_tensor(crops))?,
        p,
    )?;
    let input = b.slice(&batch, SliceAxis { dim: 1, start: 0, end: 4, step: 1 })?;
    let crop_masks = b.slice(&batch, SliceAxis { dim: 1, start: 4, end: 5, step: 1 })?;
    let extra = if keep_input { vec![&crop_masks, &input] } else { vec![&crop_masks] };
    forward_and_read(b, net, &input, &extra)
}

/// One pass of `net` over `input` on the backend: its maps pos, cos, sin and width read back,
/// checked finite, with the tensors of `extra` after them in one readback.
pub fn forward_and_read<B: Backend>(
    b: &B,
    net: &GraspNetwork<B>,
    input: &B::Tensor,
    extra: &[&B::Tensor],
) -> Result<Vec<Tensor>> {
    let maps = net.forward(b, input)?;
    let reads: Vec<&B::Tensor> = maps.as_array().iter().copied().chain(extra.iter().copied()).collect();
    let host = b.download(&reads)?;
    check_maps(&host[..4])?;
    Ok(host)
}
