"""Throughput of VisionNeRF pretraining: training rays/s and Φ's achieved GFLOP/s vs the matmul peak.

    python bench/nerf_throughput.py [--preset cpu] [--reps 5] [--points N]

Prints one JSON document. Peaks are a 4096x4096 matmul in fp32 and in bf16, measured in this process
(so the ratios are meaningful on a noisy, shared machine). Φ's FLOPs count its Linear layers only:
2 * P * in * out per layer forward, twice that backward.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
from peak import matmul_peak  # bench/ is on sys.path when a script here runs
from torch import nn

from graspnerf_cli.model import VisionNeRF
from graspnerf_cli.model.rays import box_rays
from graspnerf_cli.presets import resolve
from graspnerf_cli.training.nerf_eval import RenderStep


def _time(fn, reps: int) -> float:
    fn()  # warm-up
    best = float("inf")
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def linear_flops(module: nn.Module, points: int) -> float:
    per_point = sum(m.in_features * m.out_features for m in module.modules() if isinstance(m, nn.Linear))
    return 2.0 * points * per_point


def mlp_gflops(model: VisionNeRF, points: int, amp: bool, reps: int) -> float:
    h = torch.randn(points, model.mlp.in_dim)

    def step():
        model.mlp.zero_grad(set_to_none=True)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=amp):
            rgb, sigma, _ = model.mlp(h)
        (rgb.sum() + sigma.sum()).backward()

    return 3 * linear_flops(model.mlp, points) / _time(step, reps) / 1e9


def _look_at(eye, target) -> np.ndarray:
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z])
    E = np.eye(4)
    E[:3, :3], E[:3, 3] = R, -R @ eye
    return E


def train_rays_per_s(model: VisionNeRF, cfg, amp: bool, reps: int) -> float:
    """A full pretrain step (encode, render coarse+fine, backward, Adam) on the default front camera."""
    h, w = cfg.model.image_size
    K = np.array([[1.6 * h, 0, (w - 1) / 2], [0, 1.6 * h, (h - 1) / 2], [0, 0, 1.0]])
    E = _look_at([1.0, 0.0, 0.6], [0.5, 0.0, 0.0])
    low, high = np.array([0.28, -0.22, -0.02]), np.array([0.72, 0.22, 0.14])
    o, d, near, far, hit = box_rays(K, E, low, high, (h, w))
    pix = np.flatnonzero(hit.numpy())[: cfg.rays_per_step]
    rays = [r[pix].float()[None] for r in (o, d, near, far)]
    gt = torch.rand(1, len(pix), 3)
    step_module = RenderStep(model, cfg.render)
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-5)
    image = torch.rand(1, 3, h, w)
    Kt, Et = torch.from_numpy(K).float()[None], torch.from_numpy(E).float()[None]

    def step():
        opt.zero_grad(set_to_none=True)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=amp):
            out = step_module(image, Kt, Et, *rays, perturb=True)
        loss = ((out.rgb_coarse.float() - gt) ** 2).mean() + ((out.rgb_fine.float() - gt) ** 2).mean()
        loss.backward()
        opt.step()

    return len(pix) / _time(step, reps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="cpu", choices=["smoke", "cpu", "paper"])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--points", type=int, default=None, help="Φ batch; default rays_per_step * samples per ray")
    args = ap.parse_args()
    cfg = resolve("pretrain", args.preset)
    torch.manual_seed(0)
    model = VisionNeRF(cfg.model)
    points = args.points or cfg.rays_per_step * (cfg.render.n_coarse + cfg.render.n_fine)
    peak32 = matmul_peak(torch.float32, reps=args.reps)
    peak16 = matmul_peak(torch.bfloat16, reps=args.reps)
    mlp32 = mlp_gflops(model, points, False, args.reps)
    mlp16 = mlp_gflops(model, points, True, args.reps)
    rays32 = train_rays_per_s(model, cfg, False, args.reps)
    rays16 = train_rays_per_s(model, cfg, True, args.reps)
    print(
        json.dumps(
            {
                "preset": args.preset,
                "threads": torch.get_num_threads(),
                "mlp_points": points,
                "mlp_width": cfg.model.mlp_width,
                "matmul_peak_gflops": {"fp32": round(peak32, 1), "bf16": round(peak16, 1)},
                "mlp_gflops": {"fp32": round(mlp32, 1), "bf16": round(mlp16, 1)},
                "mlp_fraction_of_peak": {"fp32": round(mlp32 / peak32, 3), "bf16": round(mlp16 / peak16, 3)},
                "train_rays_per_s": {"fp32": round(rays32, 1), "bf16": round(rays16, 1)},
                "bf16_speedup": round(rays16 / rays32, 2),
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
