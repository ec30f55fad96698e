"""Transfer-training throughput: frozen backbone (only Ψ trains, cached Ω features) vs the joint no-NeRF
step (Ω, Φ, Ψ train; Ω runs every step), at one preset, in one process.

Frozen and joint steps, each in fp32 and under bf16 autocast, are timed in turn (medians), so that
all four see the same machine load. Prints one JSON document: candidates scored per second in frozen
training, its achieved GFLOP/s as a fraction of the fp32 matmul peak measured here, the step times,
the joint/frozen ratio, and bf16's speed-up of each step (with both matmul peaks, and whether this
CPU runs bf16 natively: without AMX/AVX512-BF16 it is emulated and slower).

    python bench/transfer_throughput.py [--preset cpu] [--steps 5] [--image-size 128x160]
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import torch
import torch.nn.functional as F
from peak import matmul_peak  # bench/ is on sys.path when a script here runs

from graspnerf_cli.common.precision import native_bf16
from graspnerf_cli.model import ModelConfig, VisionNeRF
from graspnerf_cli.model.encoding import encoded_dim
from graspnerf_cli.model.grasp_head import GraspSuccessModel, images_to_tensor
from graspnerf_cli.presets import resolve


def mlp_flops_per_step(cfg: ModelConfig, model: GraspSuccessModel, points: int) -> float:
    """Matmul FLOPs of one frozen step: Φ forward, Ψ forward + backward (2x forward) per point."""
    w = cfg.mlp_width
    phi_in = encoded_dim(cfg.pe_freqs) + encoded_dim(cfg.pe_freqs_dir) + cfg.feature_dim
    phi = phi_in * w + cfg.mlp_blocks * 2 * w * w + w * 4
    head = model.head
    wh = head.lin_in.out_features
    psi = head.in_dim * wh + len(head.blocks) * 2 * wh * wh + wh
    return 2.0 * points * (phi + 3 * psi)


def setup(preset: str, image_size: tuple[int, int], frozen: bool, seed: int = 0):
    torch.manual_seed(seed)
    pcfg = resolve("pretrain", preset)
    cfg = ModelConfig.model_validate({**pcfg.model.model_dump(), "image_size": image_size})
    tcfg = resolve("transfer", preset)
    model = GraspSuccessModel(VisionNeRF(cfg), tcfg.head)
    if frozen:
        model.freeze_backbone()
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=tcfg.lr)
    B, N = tcfg.obs_per_step, tcfg.candidates
    rgb = torch.randint(0, 256, (B, *image_size, 3), dtype=torch.uint8)
    K = torch.tensor([[200.0, 0, image_size[1] / 2 - 0.5], [0, 200.0, image_size[0] / 2 - 0.5], [0, 0, 1]]).expand(
        B, 3, 3
    )
    E = torch.eye(4).clone()
    E[:3, :3] = torch.tensor([[0.0, -1, 0], [-1, 0, 0], [0, 0, -1]])
    E[:3, 3] = -E[:3, :3] @ torch.tensor([0.5, 0.0, 0.6])
    E = E.expand(B, 4, 4)
    return cfg, tcfg, model, opt, rgb, K, E, B, N


def step_fn(model, opt, rgb, K, E, B, N, feats_cache, bf16: bool = False):
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        _step(model, opt, rgb, K, E, B, N, feats_cache)


def _step(model, opt, rgb, K, E, B, N, feats_cache):
    x = torch.rand(B, N, 3) * torch.tensor([0.4, 0.4, 0.12]) + torch.tensor([0.3, -0.2, 0.0])
    d = torch.tensor([0.0, 0.0, -1.0]).expand_as(x)
    feats = feats_cache if feats_cache is not None else model.encode(images_to_tensor(rgb, "cpu"))
    logits = model.theta(feats, K, E, x, d)
    loss = F.cross_entropy(logits, torch.zeros(B, dtype=torch.long))
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()


def interleaved_medians(fns, steps: int, warmup: int = 1) -> list[float]:
    """Median seconds per call of each fn, calling them in turn so that they share the machine's load."""
    import statistics

    for fn in fns:
        for _ in range(warmup):
            fn()
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(steps):
        for i, fn in enumerate(fns):
            t = time.perf_counter()
            fn()
            times[i].append(time.perf_counter() - t)
    return [statistics.median(t) for t in times]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="cpu", choices=["smoke", "cpu", "paper"])
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--image-size", default="128x160")
    args = ap.parse_args()
    image_size = tuple(int(v) for v in args.image_size.lower().split("x"))
    warnings.simplefilter("ignore", RuntimeWarning)  # bf16 without native support: measured anyway

    peak = matmul_peak()
    peak16 = matmul_peak(torch.bfloat16)
    cfg, tcfg, model, opt, rgb, K, E, B, N = setup(args.preset, image_size, frozen=True)
    with torch.no_grad():
        t = time.perf_counter()
        feats = model.encode(images_to_tensor(rgb, "cpu"))
        encode_s = time.perf_counter() - t
    flops = mlp_flops_per_step(cfg, model, B * N * tcfg.head.points)
    _, _, jmodel, jopt, *_ = setup(args.preset, image_size, frozen=False)
    frozen_s, joint_s, frozen16_s, joint16_s = interleaved_medians(
        [
            lambda: step_fn(model, opt, rgb, K, E, B, N, feats),
            lambda: step_fn(jmodel, jopt, rgb, K, E, B, N, None),
            lambda: step_fn(model, opt, rgb, K, E, B, N, feats, bf16=True),
            lambda: step_fn(jmodel, jopt, rgb, K, E, B, N, None, bf16=True),
        ],
        args.steps,
    )
    print(
        json.dumps(
            {
                "preset": args.preset,
                "image_size": list(image_size),
                "threads": torch.get_num_threads(),
                "observations_per_step": B,
                "candidates_per_observation": N,
                "matmul_peak_gflops_fp32": round(peak, 1),
                "frozen_step_s": round(frozen_s, 4),
                "frozen_candidates_per_s": round(B * N / frozen_s, 1),
                "frozen_gflops": round(flops / frozen_s / 1e9, 1),
                "frozen_fraction_of_peak": round(flops / frozen_s / 1e9 / peak, 3),
                "encode_once_s_per_observation": round(encode_s / B, 4),
                "joint_step_s": round(joint_s, 4),
                "joint_over_frozen": round(joint_s / frozen_s, 2),
                "target_joint_over_frozen": 3.0,
                "matmul_peak_gflops_bf16": round(peak16, 1),
                "native_bf16": " ".join(map(str, native_bf16("cpu"))),
                "frozen_step_bf16_s": round(frozen16_s, 4),
                "joint_step_bf16_s": round(joint16_s, 4),
                "bf16_speedup_frozen": round(frozen_s / frozen16_s, 2),
                "bf16_speedup_joint": round(joint_s / joint16_s, 2),
                "target_bf16_speedup": 2.0,
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
