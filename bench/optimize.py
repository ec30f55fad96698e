"""Grasp-optimisation throughput and gradient ascent vs CEM, in one process.

Times gradient ascent (2^13 candidates, 16 steps, 3 views by default) on Θ of a grasp model at the
`cpu` preset in four variants: fp32, bf16 autocast, and each with successive halving (--halving).
For each: the time per scene, the achieved GFLOP/s (matmul FLOPs of one optimisation, counted with
torch's FlopCounterMode) as a fraction of the matmul peak of its dtype measured in this process,
and the speed-up over fp32; then the fp32 time for 2^10 .. 2^14 candidates (linearity: seconds per
1000 candidates should stay flat). It also says whether this CPU runs bf16 natively. With --model and
--data it also runs gradient ascent and CEM at equal Θ evaluations on real scenes and reports
which reaches the lower error. Without --model the network is the cpu preset with random weights
(enough for timing). Prints one JSON document.

    python bench/optimize.py [--model RUN --data REF --scenes 5] [--candidates 8192] [--views 3]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch
from peak import matmul_peak  # bench/ is on sys.path when a script here runs
from torch.utils.flop_counter import FlopCounterMode

from graspnerf_cli.common.precision import native_bf16
from graspnerf_cli.grasping import make_config
from graspnerf_cli.grasping.evaluation.metrics import MM, scene_quads, translation_error
from graspnerf_cli.grasping.search.methods import run_method
from graspnerf_cli.grasping.search.objective import ThetaObjective
from graspnerf_cli.grasping.search.predict import optimize_observation


def random_model(image_size: tuple[int, int]):
    from graspnerf_cli.model import ModelConfig, VisionNeRF
    from graspnerf_cli.model.grasp_head import GraspSuccessModel
    from graspnerf_cli.presets import resolve

    torch.manual_seed(0)
    cfg = ModelConfig.model_validate({**resolve("pretrain", "cpu").model.model_dump(), "image_size": image_size})
    model = GraspSuccessModel(VisionNeRF(cfg), resolve("transfer", "cpu").head).eval()
    for p in model.parameters():
        p.requires_grad_(False)
    model.backbone_frozen = True
    return model


def synthetic_observation(image_size):
    """Three cameras looking at a box workspace (timing only; the pixels do not matter)."""
    h, w = image_size
    K = np.array([[w, 0, (w - 1) / 2], [0, w, (h - 1) / 2], [0, 0, 1.0]])
    E = np.stack([np.eye(4)] * 3)
    E[:, 2, 3] = 1.0
    rgb = np.random.default_rng(0).integers(0, 256, (3, h, w, 3), dtype=np.uint8)
    return rgb, np.stack([K] * 3), E, (np.array([0.3, -0.2, 0.0]), np.array([0.7, 0.2, 0.12]))


def time_scene(model, rgb, K, E, ws, cfg, reps: int = 1) -> float:
    """Seconds for one scene through the real path (encode + optimise), best of ``reps``."""
    best = float("inf")
    for _ in range(reps):
        t = time.perf_counter()
        optimize_observation(model, rgb, K, E, ws, cfg, seed=0)
        best = min(best, time.perf_counter() - t)
    return best


def count_flops(model, rgb, K, E, ws, cfg, probe: int = 512) -> float:
    """Matmul FLOPs of one optimisation: Ω once plus Θ's share, which is exactly linear in the Θ
    evaluations (cfg.evaluations, halving included), counted at ``probe`` candidates and scaled."""
    from graspnerf_cli.inference.load import encode_observations

    with FlopCounterMode(display=False) as enc:
        feats = encode_observations(model, rgb, K, E)
    small = make_config(**{**cfg.model_dump(), "candidates": probe, "chunk": probe, "halving": (), "precision": "fp32"})
    with FlopCounterMode(display=False) as opt:
        run_method(ThetaObjective(model, feats, K, E, range(cfg.views), cfg.direction), ws, small, seed=0)
    per_eval = float(opt.get_total_flops()) / small.evaluations
    return float(enc.get_total_flops()) + per_eval * cfg.evaluations


def compare_methods(model, data: str, scenes: int, cfg_kw: dict) -> dict:
    from graspnerf_cli.data import open_dataset
    from graspnerf_cli.inference.load import encode_observations

    out: dict[str, list[float]] = {"gradient": [], "cem": [], "random": []}
    with open_dataset(data) as ds:
        idx = np.linspace(0, len(ds) - 1, min(scenes, len(ds))).round().astype(int)
        for i in idx:
            sc = ds[int(i)]
            feats = encode_observations(model, sc.rgb, sc.intrinsics, sc.extrinsics)
            quads = scene_quads(sc)
            for method in out:
                cfg = make_config(**cfg_kw, method=method)
                obj = ThetaObjective(model, feats, sc.intrinsics, sc.extrinsics, range(cfg.views), cfg.direction)
                res = run_method(obj, ds.workspace, cfg, seed=int(i))
                rec = res.records[cfg.record[-1]]
                out[method].append(float(translation_error(rec.positions[:1], quads)[0] * MM))
    means = {m: float(np.mean(v)) for m, v in out.items()}
    return {"scenes": len(out["gradient"]), "best_success_mean_mm": means,
            "lower_error": min(("gradient", "cem"), key=means.get),
            "per_scene_mm": out}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, help="grasp-model run (default: cpu-preset network, random weights)")
    ap.add_argument("--data", help="dataset REF for the gradient-vs-CEM comparison (needs --model)")
    ap.add_argument("--scenes", type=int, default=5)
    ap.add_argument("--candidates", type=int, default=8192)
    ap.add_argument("--steps", type=int, default=16)
    ap.add_argument("--views", type=int, default=3)
    ap.add_argument("--chunk", type=int, default=4096)
    ap.add_argument("--halving", default="2,4,6,8", help="halving steps of the halving variants")
    ap.add_argument("--image-size", default="128x160")
    ap.add_argument("--sweep", default="10,11,12,13,14", help="log2 candidate counts for the linearity sweep (fp32)")
    args = ap.parse_args()

    if args.model is not None:
        from graspnerf_cli.inference.load import load_grasp_model

        model, _ = load_grasp_model(args.model, "cpu")
        image_size = tuple(model.nerf.cfg.image_size)
    else:
        image_size = tuple(int(v) for v in args.image_size.split("x"))
        model = random_model(image_size)
    rgb, K, E, ws = synthetic_observation(image_size)
    kw = dict(steps=args.steps, views=args.views, chunk=args.chunk, record=(args.steps // 2, args.steps))
    halving = tuple(int(v) for v in args.halving.split(","))
    variants = {
        "fp32": dict(precision="fp32"),
        "bf16": dict(precision="bf16"),
        "fp32+halving": dict(precision="fp32", halving=halving),
        "bf16+halving": dict(precision="bf16", halving=halving),
    }
    native, why = native_bf16("cpu")
    peaks = {"fp32": matmul_peak(torch.float32), "bf16": matmul_peak(torch.bfloat16)}
    print(f"matmul peaks: {peaks} GFLOP/s; native bf16: {native} ({why})", file=sys.stderr)
    results = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # bf16 without native support: measured anyway
        for name, over in variants.items():
            cfg = make_config(candidates=args.candidates, **kw, **over)
            time_scene(model, rgb, K, E, ws, make_config(**{**cfg.model_dump(), "candidates": 256, "halving": ()}))
            flops = count_flops(model, rgb, K, E, ws, cfg)
            t = time_scene(model, rgb, K, E, ws, cfg)
            peak = peaks[cfg.precision]
            results[name] = {
                "seconds_per_scene": t,
                "theta_evaluations": cfg.evaluations,
                "gflop_per_scene": flops / 1e9,
                "achieved_gflops": flops / t / 1e9,
                "matmul_peak_gflops": peak,
                "fraction_of_peak": flops / t / 1e9 / peak,
            }
            print(f"{name}: {t:.1f} s/scene, {flops / t / 1e9:.1f} GFLOP/s of {peak:.0f}", file=sys.stderr)
    fp32_t = results["fp32"]["seconds_per_scene"]
    for r in results.values():
        r["speedup_over_fp32"] = fp32_t / r["seconds_per_scene"]
    cfg = make_config(candidates=args.candidates, precision="fp32", **kw)
    sweep = {args.candidates: fp32_t}
    for k in (int(s) for s in args.sweep.split(",")):
        if 2**k not in sweep:
            sweep[2**k] = time_scene(model, rgb, K, E, ws, make_config(**{**cfg.model_dump(), "candidates": 2**k}))
            print(f"fp32, {2**k} candidates: {sweep[2**k]:.1f} s", file=sys.stderr)
    sweep = dict(sorted(sweep.items()))
    per_k = {n: s / n * 1000 for n, s in sweep.items()}
    result = {
        "threads": torch.get_num_threads(),
        "model": str(args.model) if args.model else "cpu preset, random weights",
        "image_size": image_size,
        "candidates": args.candidates,
        "steps": args.steps,
        "views": args.views,
        "halving": halving,
        "native_bf16": native,
        "native_bf16_evidence": why,
        "matmul_peak_gflops": peaks,
        "bf16_over_fp32_matmul_peak": peaks["bf16"] / peaks["fp32"],
        "variants": results,
        "fp32_seconds_by_candidates": sweep,
        "fp32_ms_per_1000_candidates": per_k,
        "linearity_max_over_min_of_largest_three": max(list(per_k.values())[-3:]) / min(list(per_k.values())[-3:]),
    }
    if args.model is not None and args.data:
        result["gradient_vs_cem"] = compare_methods(
            model, args.data, args.scenes, {**kw, "candidates": args.candidates}
        )
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
