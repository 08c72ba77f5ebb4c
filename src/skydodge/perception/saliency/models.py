"""The learned saliency detectors: skydodge's small-target CNN and the U²-NetP reference.

Both are fully convolutional: any input size whose sides are multiples of :data:`STRIDE` (the
inference code pads to that), one saliency logit per input pixel. ``forward`` returns a list of
logit maps at input resolution — the final map first, then the side outputs that deep
supervision trains (the side outputs cost nothing at inference: the exported graph keeps only
the first).

``SmallTargetNet`` — why it looks the way it does
    A flying obstacle at detection range covers a few pixels to a few dozen, against sky, cloud
    edges, sun glare, the horizon and textured ground. Generic salient-object networks start
    with a stride-2 convolution and a stride-2 pool, so a 3-pixel target is gone before the
    first feature is computed, and their salient objects fill a third of the frame; this
    network is built the other way round:

    * **The classical cue, built in.** Black and white morphological top-hats of the
      luminance (5 and 11 px elements, :class:`TopHats`) join the RGB input: the operator of
      infrared small-target detection, which answers exactly where a learned filter has the
      fewest examples (targets of a few pixels), left for the network to weigh against clutter.
    * **A full-resolution path.** Two stride-1 stages (8 and 16 channels) see every input
      pixel; their features are fed straight to the last decoder stage, so a 1–3 px target's
      contrast reaches the output without ever being subsampled. They are narrow, because at
      full resolution every channel costs 77 k multiply-adds per output channel at 320×240:
      this path, the last decoder stage and the head are 40% of the multiply-adds.
    * **A context path.** Four stride-2 stages (1/2 … 1/16) with dilated convolutions at the
      two coarsest give a receptive field of ~350 px: enough to tell a small dark blob in open
      sky (an obstacle) from the same blob inside a forest, a road or a cloud's ragged edge
      (clutter). This is where false alarms are rejected.
    * **A light U-Net decoder**: each stage upsamples the coarser one by 2, adds the skip of
      its resolution (addition, not concatenation, to stay cheap) and refines with one
      separable 3×3 convolution; three side outputs (1/8, 1/4, 1/2) are deeply supervised,
      which trains the context path directly instead of through the full-resolution
      bottleneck.
    * **Cheap where it can be**: depthwise-separable convolutions everywhere but the first
      two full-resolution stages (where the channel counts are too low for them to pay),
      BatchNorm (folded into the convolutions by ONNX Runtime) and ReLU; 88 k parameters,
      0.47 GMAC at 320×240.

``U2NetP`` — the strong learned baseline
    U²-Net's small configuration (Qin et al., "U²-Net: Going Deeper with Nested U-Structure for
    Salient Object Detection", Pattern Recognition 2020): six encoder stages of residual
    U-blocks (RSU-7, 6, 5, 4 and two dilated RSU-4F, each a small U-Net of 16 inner channels and
    64 outer ones), five decoder stages, six side outputs fused by a 1×1 convolution; ~1.1 M
    parameters. Built from the paper's description; trained by skydodge's training command on
    the same data, with the same loss and schedule as ``SmallTargetNet``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

STRIDE = 16  # inputs are padded to multiples of this (SmallTargetNet halves them four times)
MEAN, STD = 0.45, 0.25  # input normalisation of pixels / 255, the same for every channel


class ConvBNReLU(nn.Sequential):
    """k×k convolution (optionally strided, dilated), BatchNorm, ReLU."""

    def __init__(self, c_in: int, c_out: int, stride: int = 1, dilation: int = 1, k: int = 3):
        padding = dilation * (k - 1) // 2
        super().__init__(
            nn.Conv2d(c_in, c_out, k, stride, padding, dilation, bias=False),
            nn.BatchNorm2d(c_out),
            nn.ReLU(inplace=True),
        )


class SeparableConv(nn.Sequential):
    """Depthwise 3×3 (optionally strided, dilated) then pointwise 1×1, each with BN + ReLU."""

    def __init__(self, c_in: int, c_out: int, stride: int = 1, dilation: int = 1):
        super().__init__(
            nn.Conv2d(c_in, c_in, 3, stride, dilation, dilation, groups=c_in, bias=False),
            nn.BatchNorm2d(c_in),
            nn.ReLU(inplace=True),
            ConvBNReLU(c_in, c_out, k=1),
        )


def upsample_to(x: Tensor, like: Tensor) -> Tensor:
    return F.interpolate(x, size=like.shape[2:], mode="bilinear", align_corners=False)


class DecoderStage(nn.Module):
    """Upsample the coarser features, project them to the skip's width, add, refine."""

    def __init__(self, c_coarse: int, c_skip: int, separable: bool = True) -> None:
        super().__init__()
        self.project = ConvBNReLU(c_coarse, c_skip, k=1)
        self.refine = SeparableConv(c_skip, c_skip) if separable else ConvBNReLU(c_skip, c_skip)

    def forward(self, coarse: Tensor, skip: Tensor) -> Tensor:
        # Project before upsampling: the 1×1 convolution then runs at the coarse resolution.
        # A constant factor of 2 (inputs are multiples of STRIDE, so every stage is exactly
        # half the one above) rather than the skip's size: ONNX Runtime then keeps the resize
        # in its blocked memory layout, one layout change less per stage on each side.
        coarse = F.interpolate(
            self.project(coarse), scale_factor=2.0, mode="bilinear", align_corners=False
        )
        return self.refine(coarse + skip)


def dilate(x: Tensor, k: int) -> Tensor:
    """Grey-level dilation by a k×k square (k odd); erosion is ``-dilate(-x, k)``."""
    return F.max_pool2d(x, k, 1, k // 2)


class TopHats(nn.Module):
    """Morphological top-hats of the luminance: the classical small-target cue, built in.

    A black top-hat (closing − image) answers where something is darker than everything
    around it within the structuring element (an aircraft against the sky), a white top-hat
    (image − opening) where it is brighter (a sunlit wing, a light against dusk); targets
    larger than the element give nothing, so two sizes (5 and 11 px) cover the sizes where a
    learned filter has the fewest pixels to learn from. Max-pooling makes them exact grey-level
    morphology with a square element, cheap and exportable. The network learns what to make
    of them: clouds and roads have top-hat responses too.
    """

    sizes = (5, 11)
    channels = 2 * len(sizes)

    def forward(self, x: Tensor) -> Tensor:
        luminance = x[:, 0:1] * 0.299 + x[:, 1:2] * 0.587 + x[:, 2:3] * 0.114
        responses = []
        for k in self.sizes:
            closing = -dilate(-dilate(luminance, k), k)
            opening = dilate(-dilate(-luminance, k), k)
            responses += [closing - luminance, luminance - opening]
        return torch.cat(responses, 1)


class SmallTargetNet(nn.Module):
    """skydodge's saliency CNN for tiny flying obstacles (module docstring)."""

    widths = (8, 16, 32, 48, 64, 96)  # full res, full res, 1/2, 1/4, 1/8, 1/16

    def __init__(self) -> None:
        super().__init__()
        w0, w1, w2, w3, w4, w5 = self.widths
        self.top_hats = TopHats()
        self.full_res = nn.Sequential(ConvBNReLU(3 + TopHats.channels, w0), ConvBNReLU(w0, w1))
        self.half_res = nn.Sequential(ConvBNReLU(w1, w2, stride=2), SeparableConv(w2, w2))
        self.quarter_res = nn.Sequential(ConvBNReLU(w2, w3, stride=2), SeparableConv(w3, w3))
        self.eighth_res = nn.Sequential(
            SeparableConv(w3, w4, stride=2),
            SeparableConv(w4, w4),
            SeparableConv(w4, w4, dilation=2),
        )
        self.sixteenth_res = nn.Sequential(
            SeparableConv(w4, w5, stride=2),
            SeparableConv(w5, w5, dilation=2),
            SeparableConv(w5, w5, dilation=4),
        )
        self.up_eighth = DecoderStage(w5, w4)
        self.up_quarter = DecoderStage(w4, w3)
        self.up_half = DecoderStage(w3, w2)
        self.up_full = DecoderStage(w2, w1)
        self.head = nn.Sequential(SeparableConv(w1, w1), nn.Conv2d(w1, 1, 1))
        self.side_heads = nn.ModuleList(nn.Conv2d(w, 1, 1) for w in (w4, w3, w2))

    def forward(self, x: Tensor) -> list[Tensor]:
        full = self.full_res(torch.cat([x, self.top_hats(x)], 1))
        half = self.half_res(full)
        quarter = self.quarter_res(half)
        eighth = self.eighth_res(quarter)
        d_eighth = self.up_eighth(self.sixteenth_res(eighth), eighth)
        d_quarter = self.up_quarter(d_eighth, quarter)
        d_half = self.up_half(d_quarter, half)
        d_full = self.up_full(d_half, full)
        final = self.head(d_full)
        if not self.training:
            return [final]
        sides = [
            head(f) for head, f in zip(self.side_heads, (d_eighth, d_quarter, d_half), strict=True)
        ]
        return [final, *(upsample_to(side, x) for side in sides)]


# ------------------------------------------------------------------------------- U²-NetP


class RSU(nn.Module):
    """Residual U-block RSU-L: a small U-Net of ``depth`` levels inside a residual connection.

    ``dilated`` is the paper's RSU-4F: no pooling, dilations 1, 2, 4, 8 instead (used where the
    features are already coarse and pooling would lose what is left).
    """

    def __init__(self, depth: int, c_in: int, c_mid: int, c_out: int, dilated: bool = False):
        super().__init__()
        self.dilated = dilated
        self.inp = ConvBNReLU(c_in, c_out)
        dilations = [2**i for i in range(depth)] if dilated else [1] * (depth - 1) + [2]
        self.down = nn.ModuleList(
            ConvBNReLU(c_out if i == 0 else c_mid, c_mid, dilation=d)
            for i, d in enumerate(dilations)
        )
        self.up = nn.ModuleList(
            ConvBNReLU(2 * c_mid, c_out if i == 0 else c_mid, dilation=d)
            for i, d in enumerate(dilations[:-1])
        )

    def forward(self, x: Tensor) -> Tensor:
        x_in = self.inp(x)
        skips, h = [], x_in
        for i, conv in enumerate(self.down):
            if i > 0 and not self.dilated and i < len(self.down) - 1:
                h = F.max_pool2d(h, 2, ceil_mode=True)
            h = conv(h)
            skips.append(h)
        h = skips.pop()
        for conv in reversed(self.up):
            skip = skips.pop()
            if h.shape[2:] != skip.shape[2:]:
                h = upsample_to(h, skip)
            h = conv(torch.cat([h, skip], 1))
        return h + x_in


class U2NetP(nn.Module):
    """U²-NetP (module docstring): in 3, every RSU 16 inner / 64 outer channels."""

    def __init__(self) -> None:
        super().__init__()
        mid, out = 16, 64
        self.encoders = nn.ModuleList(
            [
                RSU(7, 3, mid, out),
                RSU(6, out, mid, out),
                RSU(5, out, mid, out),
                RSU(4, out, mid, out),
                RSU(4, out, mid, out, dilated=True),
                RSU(4, out, mid, out, dilated=True),
            ]
        )
        self.decoders = nn.ModuleList(
            [
                RSU(4, 2 * out, mid, out, dilated=True),
                RSU(4, 2 * out, mid, out),
                RSU(5, 2 * out, mid, out),
                RSU(6, 2 * out, mid, out),
                RSU(7, 2 * out, mid, out),
            ]
        )
        self.side_heads = nn.ModuleList(nn.Conv2d(out, 1, 3, padding=1) for _ in range(6))
        self.fuse = nn.Conv2d(6, 1, 1)

    def forward(self, x: Tensor) -> list[Tensor]:
        features, h = [], x
        for i, encoder in enumerate(self.encoders):
            if i > 0:
                h = F.max_pool2d(h, 2, ceil_mode=True)
            h = encoder(h)
            features.append(h)
        decoded = [features.pop()]
        for decoder in self.decoders:
            skip = features.pop()
            decoded.append(decoder(torch.cat([upsample_to(decoded[-1], skip), skip], 1)))
        # Side outputs from the finest decoder to the deepest encoder stage, as in the paper.
        sides = [
            upsample_to(head(f), x) for head, f in zip(self.side_heads, decoded[::-1], strict=True)
        ]
        final = self.fuse(torch.cat(sides, 1))
        return [final, *sides] if self.training else [final]


class PixelsToSaliency(nn.Module):
    """A network as it is deployed: RGB pixels in [0, 255] in, the final map's sigmoid out."""

    def __init__(self, network: nn.Module) -> None:
        super().__init__()
        self.network = network

    def forward(self, pixels: Tensor) -> Tensor:
        return torch.sigmoid(self.network(normalise(pixels))[0])


def normalise(pixels: Tensor) -> Tensor:
    return (pixels / 255.0 - MEAN) / STD


ARCHITECTURES: dict[str, type[nn.Module]] = {"cnn": SmallTargetNet, "u2netp": U2NetP}


def build(architecture: str) -> nn.Module:
    """A freshly initialised network by its method name (``cnn`` or ``u2netp``)."""
    from skydodge.perception import PerceptionError

    if architecture not in ARCHITECTURES:
        raise PerceptionError(
            f"unknown architecture {architecture!r}; choose {', '.join(ARCHITECTURES)}"
        )
    return ARCHITECTURES[architecture]()
