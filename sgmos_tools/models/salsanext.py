"""SalsaNext (Cortinhal et al. 2020) as published, parameterised by input channels, classes and width.

method.md section 4. A unit is conv (with bias) -> LeakyReLU(0.01) -> BatchNorm2d; the network ends with a softmax
over classes. Every LeakyReLU acts in place on its convolution's output, which nothing else reads (the same
numbers, one allocation and pass fewer). Module and layer names follow the published code (downCntx, resBlock1,
upBlock1, logits; inside the blocks conv1.., act1.., bn1.., dropout, pool, dropout1..3), so released SalsaNext
state_dicts load unchanged.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F  # noqa: N812 (the usual torch alias)

DROPOUT = 0.2
PUBLISHED_WIDTH = 32


def cpu_layout(x: torch.Tensor) -> torch.Tensor:
    """``x`` channels-last on the CPU, where oneDNN's convolutions and pooling run 15-25 % faster in that layout
    (one thread, 64 x 512); unchanged on other devices. The convolutions follow the input's layout."""
    return x.contiguous(memory_format=torch.channels_last) if x.device.type == "cpu" else x


def _conv(cin: int, cout: int, k: int = 3, dilation: int = 1, padding: int = 0) -> nn.Conv2d:
    return nn.Conv2d(cin, cout, kernel_size=(k, k), dilation=dilation, padding=padding)


class ResContextBlock(nn.Module):
    """Context block: 1x1 shortcut, then 3x3 and dilated 3x3 units added to it."""

    def __init__(self, in_filters: int, out_filters: int) -> None:
        super().__init__()
        self.conv1 = _conv(in_filters, out_filters, 1)
        self.act1 = nn.LeakyReLU(inplace=True)
        self.conv2 = _conv(out_filters, out_filters, 3, padding=1)
        self.act2 = nn.LeakyReLU(inplace=True)
        self.bn1 = nn.BatchNorm2d(out_filters)
        self.conv3 = _conv(out_filters, out_filters, 3, dilation=2, padding=2)
        self.act3 = nn.LeakyReLU(inplace=True)
        self.bn2 = nn.BatchNorm2d(out_filters)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shortcut = self.act1(self.conv1(x))
        a = self.bn1(self.act2(self.conv2(shortcut)))
        b = self.bn2(self.act3(self.conv3(a)))
        return shortcut + b


class ResBlock(nn.Module):
    """Encoder block: three chained units (3x3, dilated 3x3, dilated 2x2) concatenated, fused, plus a shortcut.

    With pooling it returns (dropout + avg-pooled output, skip); without, the (dropped-out) output only.
    """

    def __init__(self, in_filters: int, out_filters: int, pooling: bool = True, drop_out: bool = True) -> None:
        super().__init__()
        self.pooling = pooling
        self.drop_out = drop_out
        self.conv1 = _conv(in_filters, out_filters, 1)
        self.act1 = nn.LeakyReLU(inplace=True)
        self.conv2 = _conv(in_filters, out_filters, 3, padding=1)
        self.act2 = nn.LeakyReLU(inplace=True)
        self.bn1 = nn.BatchNorm2d(out_filters)
        self.conv3 = _conv(out_filters, out_filters, 3, dilation=2, padding=2)
        self.act3 = nn.LeakyReLU(inplace=True)
        self.bn2 = nn.BatchNorm2d(out_filters)
        self.conv4 = _conv(out_filters, out_filters, 2, dilation=2, padding=1)
        self.act4 = nn.LeakyReLU(inplace=True)
        self.bn3 = nn.BatchNorm2d(out_filters)
        self.conv5 = _conv(3 * out_filters, out_filters, 1)
        self.act5 = nn.LeakyReLU(inplace=True)
        self.bn4 = nn.BatchNorm2d(out_filters)
        self.dropout = nn.Dropout2d(p=DROPOUT)
        if pooling:
            self.pool = nn.AvgPool2d(kernel_size=(3, 3), stride=2, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        shortcut = self.act1(self.conv1(x))
        a1 = self.bn1(self.act2(self.conv2(x)))
        a2 = self.bn2(self.act3(self.conv3(a1)))
        a3 = self.bn3(self.act4(self.conv4(a2)))
        skip = shortcut + self.bn4(self.act5(self.conv5(torch.cat((a1, a2, a3), dim=1))))
        out = self.dropout(skip) if self.drop_out else skip
        if self.pooling:
            return self.pool(out), skip
        return out


class UpBlock(nn.Module):
    """Decoder block: pixel-shuffle x2, concatenate the encoder skip, three chained units, fuse."""

    def __init__(self, in_filters: int, out_filters: int, drop_out: bool = True) -> None:
        super().__init__()
        self.drop_out = drop_out
        self.in_filters = in_filters
        self.out_filters = out_filters
        self.dropout1 = nn.Dropout2d(p=DROPOUT)
        self.dropout2 = nn.Dropout2d(p=DROPOUT)
        self.conv1 = _conv(in_filters // 4 + 2 * out_filters, out_filters, 3, padding=1)
        self.act1 = nn.LeakyReLU(inplace=True)
        self.bn1 = nn.BatchNorm2d(out_filters)
        self.conv2 = _conv(out_filters, out_filters, 3, dilation=2, padding=2)
        self.act2 = nn.LeakyReLU(inplace=True)
        self.bn2 = nn.BatchNorm2d(out_filters)
        self.conv3 = _conv(out_filters, out_filters, 2, dilation=2, padding=1)
        self.act3 = nn.LeakyReLU(inplace=True)
        self.bn3 = nn.BatchNorm2d(out_filters)
        self.conv4 = _conv(3 * out_filters, out_filters, 1)
        self.act4 = nn.LeakyReLU(inplace=True)
        self.bn4 = nn.BatchNorm2d(out_filters)
        self.dropout3 = nn.Dropout2d(p=DROPOUT)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        up = F.pixel_shuffle(x, 2)
        if self.drop_out:
            up = self.dropout1(up)
        up = torch.cat((up, skip), dim=1)
        if self.drop_out:
            up = self.dropout2(up)
        e1 = self.bn1(self.act1(self.conv1(up)))
        e2 = self.bn2(self.act2(self.conv2(e1)))
        e3 = self.bn3(self.act3(self.conv3(e2)))
        out = self.bn4(self.act4(self.conv4(torch.cat((e1, e2, e3), dim=1))))
        if self.drop_out:
            out = self.dropout3(out)
        return out


class SalsaNext(nn.Module):
    """SalsaNext: (B, in_channels, H, W) -> (B, n_classes, H, W) softmax probabilities; H, W multiples of 16.

    ``width`` scales every layer (published: 32); a smaller even width gives a quick demo network.
    """

    def __init__(self, in_channels: int = 5, n_classes: int = 20, width: int = PUBLISHED_WIDTH) -> None:
        super().__init__()
        if in_channels < 1 or n_classes < 1:
            raise ValueError(f"in_channels ({in_channels}) and n_classes ({n_classes}) must be positive")
        if width < 2 or width % 2:
            raise ValueError(f"width must be a positive even number (published: 32), got {width}")
        self.in_channels = in_channels
        self.n_classes = n_classes
        self.width = width
        w = width
        self.downCntx = ResContextBlock(in_channels, w)
        self.downCntx2 = ResContextBlock(w, w)
        self.downCntx3 = ResContextBlock(w, w)
        self.resBlock1 = ResBlock(w, 2 * w, pooling=True, drop_out=False)
        self.resBlock2 = ResBlock(2 * w, 4 * w, pooling=True)
        self.resBlock3 = ResBlock(4 * w, 8 * w, pooling=True)
        self.resBlock4 = ResBlock(8 * w, 8 * w, pooling=True)
        self.resBlock5 = ResBlock(8 * w, 8 * w, pooling=False)
        self.upBlock1 = UpBlock(8 * w, 4 * w)
        self.upBlock2 = UpBlock(4 * w, 4 * w)
        self.upBlock3 = UpBlock(4 * w, 2 * w)
        self.upBlock4 = UpBlock(2 * w, w, drop_out=False)
        self.logits = nn.Conv2d(w, n_classes, kernel_size=(1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.softmax(self.forward_logits(x), dim=1)

    def forward_logits(self, x: torch.Tensor) -> torch.Tensor:
        """The scores before the softmax (for a numerically stable loss)."""
        if x.ndim != 4 or x.shape[1] != self.in_channels:
            raise ValueError(f"SalsaNext expects (B, {self.in_channels}, H, W), got {tuple(x.shape)}")
        if x.shape[2] % 16 or x.shape[3] % 16:
            raise ValueError(f"H and W must be multiples of 16, got {tuple(x.shape[2:])}")
        c = self.downCntx3(self.downCntx2(self.downCntx(cpu_layout(x))))
        d0, s0 = self.resBlock1(c)
        d1, s1 = self.resBlock2(d0)
        d2, s2 = self.resBlock3(d1)
        d3, s3 = self.resBlock4(d2)
        d5 = self.resBlock5(d3)
        u = self.upBlock1(d5, s3)
        u = self.upBlock2(u, s2)
        u = self.upBlock3(u, s1)
        u = self.upBlock4(u, s0)
        return self.logits(u).contiguous()


def count_trainable(module: nn.Module) -> int:
    """Number of trainable parameters (the faithfulness check of method.md section 4)."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)
