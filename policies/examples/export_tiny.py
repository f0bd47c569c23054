"""Export the small ONNX policies the tests use, from PyTorch, with the contract's
input and output names and a dynamic batch axis (roadtest.obs.v1, channels last).

    python -m venv .venv && .venv/bin/pip install torch onnx
    .venv/bin/python policies/examples/export_tiny.py policies/examples/

Writes:
  tiny.onnx      a hand-weighted waypoint follower: steers towards the lane waypoints
                 6-12 m ahead, holds about 8 m/s from telemetry; small convolution
                 branches read the camera and the LiDAR BEV so every input is used.
  tiny_nan.onnx  the same network with sqrt(-1 - |x|) added to its output: always NaN.
The tests never run Python; they load these committed files.
"""

import sys

import torch
from torch import nn

K = 5


class Tiny(nn.Module):
    def __init__(self, nan: bool = False):
        super().__init__()
        self.nan = nan
        # Camera and LiDAR branches: per-frame stride-4 convolutions, global average
        # pooling, then a projection whose weights are small, so they nudge throttle.
        self.rgb_conv = nn.Conv2d(3, 4, kernel_size=3, stride=4)
        self.lidar_conv = nn.Conv2d(1, 4, kernel_size=3, stride=4)
        self.img_proj = nn.Linear(8, 1)
        with torch.no_grad():
            self.img_proj.weight.mul_(1e-3)
            self.img_proj.bias.zero_()

    def forward(self, rgb, lidar, telemetry, waypoints):
        b = rgb.shape[0]
        last_rgb = rgb[:, -1].permute(0, 3, 1, 2)  # [B, 3, 96, 96]
        last_lidar = lidar[:, -1].permute(0, 3, 1, 2)  # [B, 1, 64, 64]
        f_rgb = torch.relu(self.rgb_conv(last_rgb)).mean(dim=(2, 3))
        f_lidar = torch.relu(self.lidar_conv(last_lidar)).mean(dim=(2, 3))
        nudge = self.img_proj(torch.cat([f_rgb, f_lidar], dim=1))[:, 0]
        # Waypoints [B, K, 25, 3] = (x/d, y/d, d/50), y positive to the right: steer
        # (positive right) towards the mean bearing of waypoints 3..6.
        wp = waypoints[:, -1]
        bearing = wp[:, 3:7, 1].mean(dim=1)
        steer = torch.clamp(1.8 * bearing, -1.0, 1.0)
        # Telemetry [B, K, 5]: component 0 is tanh(v / 20).
        t0 = torch.clamp(telemetry[:, -1, 0], -0.999, 0.999)
        speed = 20.0 * 0.5 * torch.log((1 + t0) / (1 - t0))
        throttle = torch.clamp(0.35 * (8.0 - speed) + nudge, 0.0, 0.6)
        brake = torch.clamp(0.3 * (speed - 9.5), 0.0, 1.0)
        action = torch.stack([throttle, brake, steer], dim=1).reshape(b, 3)
        if self.nan:
            action = action + torch.sqrt(-1.0 - telemetry.abs().sum(dim=(1, 2))).unsqueeze(1)
        return action


def export(model: nn.Module, path: str) -> None:
    model.eval()
    args = (
        torch.rand(1, K, 96, 96, 3),
        torch.rand(1, K, 64, 64, 1),
        torch.rand(1, K, 5) * 0.5,
        torch.rand(1, K, 25, 3),
    )
    names = ["rgb", "lidar", "telemetry", "waypoints"]
    torch.onnx.export(
        model,
        args,
        path,
        input_names=names,
        output_names=["action"],
        dynamic_axes={n: {0: "batch"} for n in names + ["action"]},
        opset_version=17,
        dynamo=False,
    )


if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else "."
    torch.manual_seed(0)
    export(Tiny(), f"{out}/tiny.onnx")
    torch.manual_seed(0)
    export(Tiny(nan=True), f"{out}/tiny_nan.onnx")
    print(f"wrote {out}/tiny.onnx and {out}/tiny_nan.onnx")
