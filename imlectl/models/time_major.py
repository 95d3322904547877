"""The U-Net and value function forwards in the time-major layout: activations (B, H, C), convolutions as GEMMs.

A Conv1d of kernel k, stride s and padding p over x (B, H, C) is one matrix product and a shifted sum:
Z = x (B*H, C) @ W (C, k*C_out), then y[h] = b + sum_j Z[s*h + j - p, j] (Z is zero outside 0..H-1). A
ConvTranspose1d with k - 2p = s (the U-Net's upsampling, k 4, s 2, p 1) is the same product scattered the other
way: output phase r of y[s*m + r] sums the taps j = r + p (mod s) of Z[m + (r + p - j) / s]. The product is one
large GEMM (MKL / oneDNN with AMX in bfloat16) instead of a direct convolution, with no im2col copy; the
shifted sums, GroupNorm, FiLM and Mish are elementwise and fuse under torch.compile.

A residual block's first convolution and its 1x1 residual convolution read the same rows, so they are one
GEMM with the weights side by side, and all FiLM layers of a network, which read the same condition, are one
GEMM with theirs stacked: the compiled graph stacks the weights once (imlectl/models/frozen.py), which at
batch 1 saves a third of the GEMM calls.

Where it pays (docs/benchmarks.md): under the compiled graph, with its weights frozen in, at every batch size
measured, most for wide layers in bfloat16 (the locomotion generator's 512-channel levels); eagerly the shifted
sums are separate ops and it is slower, and in training (the backward of the shifted sums)
oneDNN's convolutions are as fast or faster, so this is a run-time layout choice, like channels-last. The
weights are the same nn.Conv1d / nn.ConvTranspose1d parameters; nothing is saved differently. A forward given
a `wide_dtype` (the network's `wide_gemm_dtype`, set by precision "mixed", imlectl/models/precision.py) runs the
products of the convolutions with at least WIDE_CHANNELS input channels in that dtype.
"""

from __future__ import annotations

from typing import Final

import torch
import torch.nn.functional as F
from torch import nn

from imlectl.models.activations import mish
from imlectl.models.conditioning import per_sample

WIDE_CHANNELS: Final = 128  # convolutions with at least this many input channels multiply in `wide_dtype`


def conv(
    module: nn.Conv1d | nn.ConvTranspose1d, x: torch.Tensor, wide_dtype: torch.dtype | None = None
) -> torch.Tensor:
    """The (transposed) convolution `module` on x (B, H, C) -> (B, H_out, C_out), as a GEMM and a shifted sum;
    the product in `wide_dtype` when given and the convolution is wide (WIDE_CHANNELS)."""
    batch, length, channels = _check(module, x)
    rows = x.reshape(batch * length, channels)
    if isinstance(module, nn.ConvTranspose1d):
        return _transposed(module, rows, batch, length, wide_dtype)
    taps = _product(module, rows, _taps_weight(module), wide_dtype).view(batch, length, module.kernel_size[0], -1)
    return _shifted_sum(module, taps)


def conv_and_residual(
    module: nn.Conv1d, residual: nn.Conv1d, x: torch.Tensor, wide_dtype: torch.dtype | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """`module` (stride 1) and the 1x1 convolution `residual` on the same x (B, H, C), from one GEMM."""
    batch, length, channels = _check(module, x)
    weight = torch.cat([_taps_weight(module), _taps_weight(residual)], dim=1)  # (C_in, (k + 1) C_out)
    rows = x.reshape(batch * length, channels)
    taps = _product(module, rows, weight, wide_dtype).view(batch, length, -1, module.out_channels)
    skip = taps[:, :, -1]
    return _shifted_sum(module, taps[:, :, :-1]), skip if residual.bias is None else skip + residual.bias


def _check(module: nn.Module, x: torch.Tensor) -> torch.Size:
    if module.dilation != (1,) or module.groups != 1:
        raise ValueError("time-major convolutions support dilation 1 and groups 1 only")
    return x.shape


def _taps_weight(module: nn.Conv1d) -> torch.Tensor:
    """The Conv1d weight (C_out, C_in, k) as the GEMM operand (C_in, k * C_out)."""
    return module.weight.permute(1, 2, 0).reshape(module.in_channels, -1)


def _shifted_sum(module: nn.Conv1d, taps: torch.Tensor) -> torch.Tensor:
    """y[h] = b + sum_j taps[s*h + j - p, j] (zero outside 0..H-1) for taps (B, H, k, C_out) -> (B, H_out, C_out)."""
    (kernel,), (stride,), (padding,) = module.kernel_size, module.stride, module.padding
    length = taps.shape[1]
    if kernel == 1 and stride == 1 and padding == 0:
        y = taps[:, :, 0]
    else:
        taps = F.pad(taps, (0, 0, 0, 0, padding, padding))
        steps = (length + 2 * padding - kernel) // stride + 1
        span = (steps - 1) * stride + 1
        y = sum(taps[:, j : j + span : stride, j] for j in range(kernel))
    return y if module.bias is None else y + module.bias


def _product(
    module: nn.Conv1d | nn.ConvTranspose1d, rows: torch.Tensor, weight: torch.Tensor, wide_dtype: torch.dtype | None
) -> torch.Tensor:
    """rows @ weight, in `wide_dtype` when given and `module` has at least WIDE_CHANNELS input channels."""
    low = wide_dtype if module.in_channels >= WIDE_CHANNELS else None
    if low is None or rows.dtype == low:
        return torch.mm(rows, weight)
    return torch.mm(rows.to(low), weight.to(low)).to(rows.dtype)


def _transposed(
    module: nn.ConvTranspose1d, rows: torch.Tensor, batch: int, length: int, wide_dtype: torch.dtype | None
) -> torch.Tensor:
    """ConvTranspose1d with kernel - 2 padding = stride: (B*H, C) rows -> (B, stride*H, C_out)."""
    (kernel,), (stride,), (padding,) = module.kernel_size, module.stride, module.padding
    if kernel - 2 * padding != stride or module.output_padding != (0,):
        raise ValueError("time-major transposed convolutions need kernel - 2 * padding == stride")
    out = module.out_channels
    weight = module.weight.permute(0, 2, 1).reshape(rows.shape[1], kernel * out)  # (C_in, k * C_out)
    taps = _product(module, rows, weight, wide_dtype).view(batch, length, kernel, out)
    reach = (kernel + stride - 1) // stride  # furthest input offset a tap reaches, either side
    taps = F.pad(taps, (0, 0, 0, 0, reach, reach))
    phases = []
    for phase in range(stride):
        terms = []
        for j in range(kernel):
            offset, rest = divmod(phase + padding - j, stride)
            if rest == 0:  # y[s m + phase] += Z[m + offset, j]
                terms.append(taps[:, reach + offset : reach + offset + length, j])
        phases.append(sum(terms))
    y = torch.stack(phases, dim=2).view(batch, stride * length, out)
    return y if module.bias is None else y + module.bias


def group_norm(norm: nn.GroupNorm, x: torch.Tensor) -> torch.Tensor:
    """`norm` on x (B, H, C): statistics over H and the channels of each group, in float32; x's dtype out."""
    batch, length, channels = x.shape
    groups = x.float().view(batch, length, norm.num_groups, channels // norm.num_groups)
    var, mean = torch.var_mean(groups, dim=(1, 3), keepdim=True, correction=0)
    y = ((groups - mean) * torch.rsqrt(var + norm.eps)).view(batch, length, channels)
    if norm.affine:
        y = y * norm.weight + norm.bias
    return y.to(x.dtype)


def films(blocks: list[nn.Module], cond: torch.Tensor) -> list[torch.Tensor]:
    """Every FiLMResidualBlock's FiLM rows from one GEMM: cond (B_c, cond_dim) -> [(B_c, 4 C_out) per block].

    The blocks share their condition, so their FiLM layers are one Linear with the weights stacked; the
    compiled graph stacks them once (docs/benchmarks.md: 19 small GEMMs fewer in a Maze2D forward).
    """
    weight = torch.cat([block.film.weight for block in blocks])
    bias = torch.cat([block.film.bias for block in blocks])
    return torch.addmm(bias, cond, weight.t()).split([block.film.out_features for block in blocks], dim=1)


def residual_block(
    block: nn.Module, x: torch.Tensor, film: torch.Tensor, wide_dtype: torch.dtype | None = None
) -> torch.Tensor:
    """A FiLMResidualBlock (imlectl/models/unet.py) on x (B, H, C_in) with its FiLM rows (B_c, 4 C_out)."""
    gamma1, beta1, gamma2, beta2 = per_sample(film, x.shape[0])[:, None, :].chunk(4, dim=2)
    if isinstance(block.residual, nn.Identity):
        h, skip = conv(block.conv1, x, wide_dtype), x
    else:
        h, skip = conv_and_residual(block.conv1, block.residual, x, wide_dtype)
    h = mish(torch.addcmul(beta1, gamma1, group_norm(block.norm1, h)))
    h = mish(torch.addcmul(beta2, gamma2, group_norm(block.norm2, conv(block.conv2, h, wide_dtype))))
    return h + skip


def unet_forward(
    unet: nn.Module, x: torch.Tensor, cond: torch.Tensor, wide_dtype: torch.dtype | None = None
) -> torch.Tensor:
    """TemporalUNet.forward in the time-major layout: x (B, C_in, H), cond (B_c, cond_in) -> (B, H, D_out); the
    wide convolutions' products in `wide_dtype` when given (the network's `wide_gemm_dtype`)."""
    w = wide_dtype
    down = [block for level in unet.down for block in level[:2]]
    up = [block for level in unet.up for block in level[:2]]
    film = iter(films([*down, unet.mid1, unet.mid2, *up], unet.cond_encoder(cond)))
    x = x.transpose(1, 2)
    skips = []
    for block1, block2, downsample in unet.down:
        x = residual_block(block2, residual_block(block1, x, next(film), w), next(film), w)
        skips.append(x)
        x = x if isinstance(downsample, nn.Identity) else conv(downsample, x, w)
    x = residual_block(unet.mid2, residual_block(unet.mid1, x, next(film), w), next(film), w)
    for block1, block2, upsample in unet.up:
        x = torch.cat([x, skips.pop()], dim=2)
        x = conv(upsample, residual_block(block2, residual_block(block1, x, next(film), w), next(film), w), w)
    head_conv, head_norm, head_act, head_out = unet.head
    return conv(head_out, head_act(group_norm(head_norm, conv(head_conv, x, w))), w)


def value_features(
    value: nn.Module, x: torch.Tensor, emb: torch.Tensor, wide_dtype: torch.dtype | None = None
) -> torch.Tensor:
    """ValueFunction's convolutional trunk in the time-major layout: x (B, H, D) -> (B, C * L), channel-major; the
    wide convolutions' products in `wide_dtype` when given (the network's `wide_gemm_dtype`)."""
    w = wide_dtype
    block1, down1, block2, down2 = value.mid
    film = iter(films([*(block for level in value.levels for block in level[:2]), block1, block2], emb))
    h = x
    for level1, level2, downsample in value.levels:
        h = conv(downsample, residual_block(level2, residual_block(level1, h, next(film), w), next(film), w), w)
    h = conv(down1, residual_block(block1, h, next(film), w), w)
    h = conv(down2, residual_block(block2, h, next(film), w), w)
    return h.transpose(1, 2).flatten(1)  # the head's weights expect ValueFunction's (C, L) order
