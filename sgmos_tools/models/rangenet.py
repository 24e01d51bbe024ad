"""RangeNet++ (Milioto et al. 2019): lidar-bonnetal's DarkNet53 encoder-decoder, parameterised by inputs, classes
and width, with the same interface as ``SalsaNext`` so either can be the semantic or the MOS module.

Structure as in lidar-bonnetal (backbones/darknet.py, decoders/darknet.py, modules/segmentator.py; written from its
description, not copied): a bias-free 3x3 stem conv -> BN -> LeakyReLU(0.1); five encoder stages, each a bias-free
3x3 conv that halves the width only (stride (1, 2)) -> BN -> LeakyReLU(0.1), then 1, 2, 8, 8, 4 residual blocks
(bias-free 1x1 down to half the channels, 3x3 back up, BN and LeakyReLU after each, input added); Dropout2d after
each stage. Five decoder stages: ConvTranspose2d (1, 4) stride (1, 2) with bias -> BN -> LeakyReLU -> one residual
block, plus the encoder feature of the same resolution (a skip added, detached as in lidar-bonnetal); Dropout2d;
head Dropout2d then a 3x3 conv with bias. Width 32 gives the published channels 32..1024. Only W is down-sampled
(by 32), so W must be a multiple of 32; H is free.
"""

from __future__ import annotations

from collections import OrderedDict

import torch
from torch import nn
from torch.nn import functional as F  # noqa: N812 (the usual torch alias)

PUBLISHED_WIDTH = 32
DARKNET53_BLOCKS = (1, 2, 8, 8, 4)
DROPOUT = 0.01
BN_MOMENTUM = 0.01


def _bn(channels: int) -> nn.BatchNorm2d:
    return nn.BatchNorm2d(channels, momentum=BN_MOMENTUM)


class BasicBlock(nn.Module):
    """Residual block: 1x1 (channels -> mid) and 3x3 (mid -> channels), each BN + LeakyReLU(0.1), input added."""

    def __init__(self, channels: int, mid: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(channels, mid, kernel_size=1, bias=False)
        self.bn1 = _bn(mid)
        self.relu1 = nn.LeakyReLU(0.1)
        self.conv2 = nn.Conv2d(mid, channels, kernel_size=3, padding=1, bias=False)
        self.bn2 = _bn(channels)
        self.relu2 = nn.LeakyReLU(0.1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.relu1(self.bn1(self.conv1(x)))
        return self.relu2(self.bn2(self.conv2(out))) + x


def _encoder_stage(cin: int, cout: int, blocks: int) -> nn.Sequential:
    layers: list[tuple[str, nn.Module]] = [
        ("conv", nn.Conv2d(cin, cout, kernel_size=3, stride=(1, 2), padding=1, bias=False)),
        ("bn", _bn(cout)),
        ("relu", nn.LeakyReLU(0.1)),
    ]
    layers += [(f"residual_{i}", BasicBlock(cout, cin)) for i in range(blocks)]
    return nn.Sequential(OrderedDict(layers))


def _decoder_stage(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(
        OrderedDict(
            [
                ("upconv", nn.ConvTranspose2d(cin, cout, kernel_size=(1, 4), stride=(1, 2), padding=(0, 1))),
                ("bn", _bn(cout)),
                ("relu", nn.LeakyReLU(0.1)),
                ("residual", BasicBlock(cout, cin)),
            ]
        )
    )


class RangeNet(nn.Module):
    """RangeNet++ DarkNet53: (B, in_channels, H, W) -> (B, n_classes, H, W) softmax probabilities; W % 32 == 0."""

    def __init__(self, in_channels: int = 5, n_classes: int = 20, width: int = PUBLISHED_WIDTH) -> None:
        super().__init__()
        if in_channels < 1 or n_classes < 1:
            raise ValueError(f"in_channels ({in_channels}) and n_classes ({n_classes}) must be positive")
        if width < 2 or width % 2:
            raise ValueError(f"width must be a positive even number (published: 32), got {width}")
        self.in_channels, self.n_classes, self.width = in_channels, n_classes, width
        ch = [width * 2**i for i in range(6)]  # 32, 64, 128, 256, 512, 1024 at the published width
        self.conv1 = nn.Conv2d(in_channels, ch[0], kernel_size=3, padding=1, bias=False)
        self.bn1 = _bn(ch[0])
        self.relu1 = nn.LeakyReLU(0.1)
        self.encoder = nn.ModuleList(_encoder_stage(ch[i], ch[i + 1], n) for i, n in enumerate(DARKNET53_BLOCKS))
        self.decoder = nn.ModuleList(_decoder_stage(ch[i + 1], ch[i]) for i in reversed(range(5)))
        self.dropout = nn.Dropout2d(DROPOUT)
        self.head = nn.Sequential(nn.Dropout2d(DROPOUT), nn.Conv2d(ch[0], n_classes, kernel_size=3, padding=1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.softmax(self.forward_logits(x), dim=1)

    def forward_logits(self, x: torch.Tensor) -> torch.Tensor:
        """The scores before the softmax (for a numerically stable loss)."""
        if x.ndim != 4 or x.shape[1] != self.in_channels:
            raise ValueError(f"RangeNet expects (B, {self.in_channels}, H, W), got {tuple(x.shape)}")
        if x.shape[3] % 32:
            raise ValueError(f"W must be a multiple of 32 for RangeNet++, got {x.shape[3]}")
        x = self.relu1(self.bn1(self.conv1(x)))
        skips = []
        for stage in self.encoder:
            skips.append(x.detach())  # lidar-bonnetal keeps detached skips
            x = self.dropout(stage(x))
        for stage in self.decoder:
            x = stage(x) + skips.pop()
        return self.head(self.dropout(x))
