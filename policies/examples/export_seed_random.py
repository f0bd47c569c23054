"""Export the seed paper's architecture with random weights, for speed measurements
(`roadtest bench eval --policy seed_random.onnx`); it does not drive. 1,358,211 parameters:
per-frame RGB and LiDAR encoders (three stride-2 3x3 convolutions 32/64/128 + global
average pooling), 32-unit dense layers on waypoints and telemetry, projection to 256 plus a
fixed positional code, two post-norm Transformer blocks (4 heads, key dim 64, feed-forward
512), head 128 -> 3 on the last frame.

    .venv/bin/python policies/examples/export_seed_random.py /tmp/seed_random.onnx
"""

import math
import sys

import torch
from torch import nn

K = 5


def encoder(channels: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(channels, 32, 3, stride=2, padding=1), nn.ReLU(),
        nn.Conv2d(32, 64, 3, stride=2, padding=1), nn.ReLU(),
        nn.Conv2d(64, 128, 3, stride=2, padding=1), nn.ReLU(),
        nn.AdaptiveAvgPool2d(1), nn.Flatten(),
    )


class Block(nn.Module):
    def __init__(self):
        super().__init__()
        self.att = nn.MultiheadAttention(256, 4, batch_first=True)
        self.ff = nn.Sequential(nn.Linear(256, 512), nn.ReLU(), nn.Linear(512, 256))
        self.n1, self.n2 = nn.LayerNorm(256), nn.LayerNorm(256)

    def forward(self, x):
        x = self.n1(x + self.att(x, x, x, need_weights=False)[0])
        return self.n2(x + self.ff(x))


class Seed(nn.Module):
    def __init__(self):
        super().__init__()
        self.rgb, self.lidar = encoder(3), encoder(1)
        self.wp, self.tel = nn.Linear(75, 32), nn.Linear(5, 32)
        self.proj = nn.Linear(320, 256)
        pos = torch.zeros(K, 256)
        for t in range(K):
            for i in range(0, 256, 2):
                pos[t, i] = math.sin(t / 10000 ** (i / 256))
                pos[t, i + 1] = math.cos(t / 10000 ** (i / 256))
        self.register_buffer("pos", pos)
        self.blocks = nn.Sequential(Block(), Block())
        self.head = nn.Sequential(nn.Linear(256, 128), nn.ReLU(), nn.Linear(128, 3))

    def forward(self, rgb, lidar, telemetry, waypoints):
        b = rgb.shape[0]
        r = self.rgb(rgb.reshape(b * K, 96, 96, 3).permute(0, 3, 1, 2)).reshape(b, K, 128)
        l = self.lidar(lidar.reshape(b * K, 64, 64, 1).permute(0, 3, 1, 2)).reshape(b, K, 128)
        w = torch.relu(self.wp(waypoints.reshape(b, K, 75)))
        t = torch.relu(self.tel(telemetry))
        x = self.proj(torch.cat([r, l, w, t], dim=2)) + self.pos
        x = self.blocks(x)
        a = self.head(x[:, -1])
        return torch.cat([torch.sigmoid(a[:, :2]), torch.tanh(a[:, 2:])], dim=1)


if __name__ == "__main__":
    torch.manual_seed(0)
    m = Seed().eval()
    print("parameters:", sum(p.numel() for p in m.parameters()))
    names = ["rgb", "lidar", "telemetry", "waypoints"]
    args = (torch.rand(1, K, 96, 96, 3), torch.rand(1, K, 64, 64, 1), torch.rand(1, K, 5), torch.rand(1, K, 25, 3))
    torch.onnx.export(m, args, sys.argv[1], input_names=names, output_names=["action"],
                      dynamic_axes={n: {0: "batch"} for n in names + ["action"]}, opset_version=17, dynamo=False)
    print("wrote", sys.argv[1])
