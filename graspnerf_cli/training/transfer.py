"""`graspnerf transfer`: train the grasp-success head Ψ (paper section 3.1, "Training").

With a backbone run, Ω and Φ are loaded and frozen; the features of every observation (scene ×
camera) are computed once, cached, and reused every epoch, so a step costs Φ's forward pass and
Ψ's forward and backward pass only. With ``backbone=None`` (``--backbone none``, the paper's
no-NeRF baseline) Ω, Φ and Ψ start from the ViT initialisation only and train jointly.

Loss: for each observation, 2048 candidates with the same d = (0, 0, -1): index 0 a point drawn
afresh on the demonstrated object's top face, 2047 uniform in the workspace; cross-entropy with
target 0. The held-out metric scores fixed candidates on held-out scenes: the rank of the positive
(1 = best) and the share of observations where it ranks first.
"""

from __future__ import annotations

import datetime as _dt
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from .. import __version__
from ..common.atomic import fingerprint as json_fingerprint
from ..common.errors import TrainingDivergedError, UsageError, ValidationError
from ..common.precision import resolve_precision
from ..common.progress import TrainingProgress
from ..common.run_manifest import DatasetLink
from ..common.runs import RunDir, run_path, runs_root
from ..common.stage import SKIPPED, StageResult, StageRun, run_stage
from ..common.torch_utils import pick_device, seed_everything
from ..data.store import check_name
from ..model.config import ModelConfig
from ..model.grasp_head import GraspSuccessModel, images_to_tensor
from ..model.load import encode_observations
from ..model.visionnerf import VisionNeRF
from ..model.vit_weights import VitInit
from .backbone_manifest import load_backbone
from .candidates import DOWN, demonstrated_faces, on_top_faces, other_top_faces, sample_candidates
from .grasp_manifest import BackboneLink, GraspModelManifest, HeldoutMetrics
from .multi_data import open_training_data
from .transfer_config import TransferConfig

__all__ = [
    "ObservationSet",
    "TransferRequest",
    "TransferTrainer",
    "execute",
    "run_transfer",
]

HELDOUT_SEED = 1_000_003  # held-out candidates use their own stream: the same for every run
VIEW_SUBSET_STREAM = 7_000_001  # a fused step draws its view subset from its own stream


@dataclass
class ObservationSet:
    """All scenes of a split in memory: each scene gives three observations (its cameras).

    rgb (S, 3, H, W, 3) uint8, K (S, 3, 3, 3), E (S, 3, 4, 4), faces[s] (F, 4, 3) of the demonstrated
    object; scene_ids are indices into the dataset.
    """

    rgb: np.ndarray
    K: np.ndarray
    E: np.ndarray
    faces: list[np.ndarray]
    scene_ids: list[int]
    others: list[np.ndarray] = field(default_factory=list)  # other objects' top faces (G, 4, 3) per scene

    @property
    def scenes(self) -> int:
        return len(self.scene_ids)

    @property
    def observations(self) -> int:
        return self.scenes * self.rgb.shape[1]

    def split(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Observation indices -> (scene, camera) index arrays."""
        V = self.rgb.shape[1]
        return obs // V, obs % V


def load_observations(ds: Any, indices: list[int]) -> ObservationSet:
    """Read the scenes ``indices`` of an open dataset; every one must record a demonstrated grasp."""
    rgb, K, E, faces, others = [], [], [], [], []
    for i in indices:
        scene = ds[i]
        try:
            faces.append(demonstrated_faces(scene.top_faces, scene.top_face_count, scene.grasp_object))
        except ValidationError as exc:
            raise ValidationError(
                f"dataset {ds.ref}: scene {i} has no demonstrated grasp (grasp_object={scene.grasp_object})",
                hint="transfer needs scenes with demonstrated grasps (gen-scenes writes them for every task)",
            ) from exc
        others.append(other_top_faces(scene.top_faces, scene.top_face_count, scene.obj_count, scene.grasp_object))
        rgb.append(scene.rgb)
        K.append(scene.intrinsics)
        E.append(scene.extrinsics)
    return ObservationSet(np.stack(rgb), np.stack(K), np.stack(E), faces, list(indices), others)


def heldout_split(episodes: list[int], fraction: float, max_scenes: int) -> tuple[list[int], list[int]]:
    """(train, held-out) scene indices; whole episodes are held out (the last ones), so that no
    held-out scene shares its objects and poses with a training scene."""
    unique = sorted(set(episodes))
    n_out = math.ceil(len(unique) * fraction) if fraction > 0 else 0
    if n_out >= len(unique):
        n_out = len(unique) - 1  # always keep something to train on
    out_eps = set(unique[len(unique) - n_out :]) if n_out > 0 else set()
    train = [i for i, e in enumerate(episodes) if e not in out_eps]
    held = [i for i, e in enumerate(episodes) if e in out_eps][:max_scenes]
    return train, held


class FeatureCache:
    """Ω's output for every observation of an ObservationSet, computed once (frozen backbone)."""

    def __init__(self, model: GraspSuccessModel, obs: ObservationSet, dtype: torch.dtype, device: torch.device):
        self.device = device
        feats = []
        for s in range(obs.scenes):  # one scene (3 views) per encoder call keeps memory bounded
            f = encode_observations(model, obs.rgb[s], obs.K[s], obs.E[s])
            feats.append(f.to(dtype))
        self.feats = torch.stack(feats)  # (S, V, C, h, w)

    def get(self, scene: np.ndarray, cam: np.ndarray, dtype: torch.dtype) -> torch.Tensor:
        return self.feats[torch.as_tensor(scene), torch.as_tensor(cam)].to(self.device, dtype)

    @property
    def nbytes(self) -> int:
        return self.feats.element_size() * self.feats.nelement()


@dataclass
class TransferRequest:
    """What `graspnerf transfer` was asked to do (the CLI fills it; usable from Python)."""

    data: str | list[str]  # one REF, or several: their scenes are concatenated (training/multi_data.py)
    backbone: Path | None  # None = the no-NeRF baseline
    config: TransferConfig
    out: Path | None = None
    val_data: str | None = None
    vit_weights: Path | None = None
    resume: bool = False
    force: bool = False
    device: str = "auto"
    plain: bool | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def default_out(req: TransferRequest, data_ref: str) -> Path:
    bb = Path(req.backbone).absolute().name if req.backbone is not None else "none"
    name, _, version = data_ref.partition("@")
    return run_path(runs_root() / "grasp", f"{check_name(name)}-{version}--{bb}--{req.config.preset}")


def first_episodes(episodes: list[int], n: int | None) -> list[tuple[int, int]]:
    """(scene index, episode) of the scenes in the first ``n`` episodes (in episode order); all for None."""
    scenes = list(enumerate(episodes))
    if n is None:
        return scenes
    order = sorted(set(episodes))
    if n > len(order):
        raise ValidationError(
            f"train_episodes={n} but the training data has {len(order)} episodes",
            hint=f"use train_episodes <= {len(order)}, or generate more episodes",
        )
    keep = set(order[:n])
    return [(i, e) for i, e in scenes if e in keep]


def check_backbone_agrees(model: ModelConfig, joint_model: dict[str, Any], backbone: Path) -> None:
    """A preset's joint_model (its Ω, Φ shapes) must describe the backbone run's model, or the preset's
    other choices were made for another network."""
    have = model.model_dump(mode="json")
    for key, value in joint_model.items():
        if key not in have:
            raise UsageError(f"joint_model key '{key}' is not a model field", hint=f"use one of {', '.join(have)}")
        want = list(value) if isinstance(value, tuple) else value
        if have[key] != want:
            raise UsageError(
                f"the preset's joint_model.{key}={value!r} does not match backbone {backbone} ({key}={have[key]!r})",
                hint="pretrain with the matching pretrain preset (cpu-fused for transfer --preset cpu-fused), "
                "or use --backbone none",
            )


def joint_model_config(
    preset: str, image_size: tuple[int, int], overrides: dict[str, Any] | None = None
) -> ModelConfig:
    """Ω, Φ shapes for the no-NeRF baseline: those the pretrain preset of the same name would use,
    with the transfer config's ``joint_model`` overrides, at the dataset's image size."""
    from .presets import resolve_config

    data = {**resolve_config(preset).model.model_dump(), **(overrides or {})}
    data["image_size"] = tuple(image_size)
    try:
        return ModelConfig.model_validate(data)
    except Exception as exc:  # pydantic: image size not divisible by 16
        raise ValidationError(
            f"no-NeRF model (joint_model {overrides or {}}) at image size {image_size}: {exc}"
        ) from exc


def grasp_model_fingerprint(
    cfg: TransferConfig,
    backbone: str | None,
    vit_init: VitInit | None,
    model: ModelConfig,
    data: str,
    val_data: str | None,
) -> str:
    """A grasp-model run's skip key: its config as fingerprints see it, the backbone run's fingerprint, the
    ViT init, Ω's and Φ's shapes and the training (and --val-data) datasets' fingerprints. No code version:
    a release keeps every trained model's fingerprint."""
    return json_fingerprint(
        {
            "kind": "grasp_model",
            "config": cfg.fingerprint_dump(),
            "backbone": backbone,
            "vit_init": vit_init.model_dump(mode="json") if vit_init else None,
            "model": model.model_dump(mode="json"),
            "data": data,
            "val_data": val_data,
        }
    )


class TransferTrainer:
    """One transfer run's state: model, optimiser, data and caches."""

    def __init__(self, req: TransferRequest):
        from ..data import open_dataset
        from ..model.vit_weights import init_vit

        self.req = req
        self.device = pick_device(req.device)
        self.precision = resolve_precision(req.config.precision, self.device)
        self.cfg = req.config.model_copy(update={"precision": self.precision.name})  # what ran, in the manifest
        seed_everything(self.cfg.seed)
        self.ds, self.datasets = open_training_data(req.data)
        self.val_ds = open_dataset(req.val_data, verify_bytes=True) if req.val_data else None
        if self.val_ds is not None and len(self.val_ds) == 0:
            raise ValidationError(f"--val-data {self.val_ds.ref} is empty", hint="pass a dataset with scenes")
        if self.val_ds is not None and any(d.fingerprint == self.val_ds.fingerprint for d in self.datasets):
            raise UsageError(
                f"--val-data {self.val_ds.ref} is one of the training datasets: its metric would measure the "
                "training scenes",
                hint="pass a dataset of other scenes (gen-scenes --split test --seed S), or leave --val-data out",
            )

        self.backbone_manifest = None
        self.vit_init = None
        if req.backbone is not None:
            if req.vit_weights is not None:
                raise UsageError("--vit-weights only applies to --backbone none", hint="Ω comes from the backbone run")
            nerf, self.backbone_manifest = load_backbone(req.backbone, "cpu")
            check_backbone_agrees(nerf.cfg, self.cfg.joint_model, req.backbone)
            self.model = GraspSuccessModel(nerf, self.cfg.head)
            if self.cfg.backbone_training == "frozen":
                self.model.freeze_backbone()
        else:
            if self.cfg.backbone_training != "frozen":
                raise UsageError(
                    "backbone_training=finetune needs a backbone run", hint="pass --backbone RUN (a pretrain run)"
                )
            model_cfg = joint_model_config(self.cfg.preset, self.ds.image_size, self.cfg.joint_model)
            nerf = VisionNeRF(model_cfg)
            self.vit_init = init_vit(nerf.encoder, model_cfg, file=req.vit_weights)
            self.model = GraspSuccessModel(nerf, self.cfg.head)
        self.model.to(self.device)
        self.frozen = req.backbone is not None and self.cfg.backbone_training == "frozen"
        self.finetune = req.backbone is not None and not self.frozen
        # the manifest's backbone_mode
        self.backbone_mode = "frozen" if self.frozen else "finetuned" if self.finetune else "joint"
        mcfg = self.model.nerf.cfg
        for d in (self.ds, self.val_ds):
            if d is not None and tuple(d.image_size) != tuple(mcfg.image_size):
                raise ValidationError(
                    f"dataset {d.ref} has {d.image_size[0]}x{d.image_size[1]} images but the model expects "
                    f"{mcfg.image_size[0]}x{mcfg.image_size[1]}",
                    hint="use a dataset generated at the backbone's image size",
                )

        self.low, self.high = (np.asarray(a, dtype=np.float64) for a in self.ds.workspace)
        scenes = first_episodes([int(self.ds[i].episode) for i in range(len(self.ds))], self.cfg.train_episodes)
        episodes = [e for _, e in scenes]
        if self.val_ds is None:
            train_pos, held_pos = heldout_split(episodes, self.cfg.heldout_fraction, self.cfg.heldout_max_scenes)
            train_idx, held_idx = [scenes[k][0] for k in train_pos], [scenes[k][0] for k in held_pos]
        else:
            train_idx, held_idx = [i for i, _ in scenes], []
        self.heldout_scenes = held_idx if self.val_ds is None else []
        self.train = load_observations(self.ds, train_idx)
        if self.val_ds is not None:
            n = min(len(self.val_ds), self.cfg.heldout_max_scenes)
            self.held = load_observations(self.val_ds, list(range(n)))
        else:
            self.held = load_observations(self.ds, held_idx) if held_idx else None

        self.trainable = [p for p in self.model.parameters() if p.requires_grad]
        if self.finetune:  # Ω and Φ move at a fraction of Ψ's rate, so the pretrained features are kept
            factor = self.cfg.backbone_lr_factor
            self.optim = torch.optim.Adam(
                [
                    {"params": list(self.model.nerf.parameters()), "lr": self.cfg.lr * factor, "lr_factor": factor},
                    {"params": list(self.model.head.parameters()), "lr": self.cfg.lr, "lr_factor": 1.0},
                ]
            )
        else:
            self.optim = torch.optim.Adam(self.trainable, lr=self.cfg.lr)
        # A fused Θ trains on whole scenes (all their views at once); obs_per_step stays the images per step.
        self.fused = self.model.fused
        self.views = self.train.rgb.shape[1]
        self.batch_units = max(1, self.cfg.obs_per_step // self.views) if self.fused else self.cfg.obs_per_step
        self.units = self.train.scenes if self.fused else self.train.observations
        self.steps_per_epoch = math.ceil(self.units / self.batch_units)
        self.total_steps = self.steps_per_epoch * self.cfg.epochs
        self.dtype = next(self.model.parameters()).dtype
        self.cache = self.held_cache = None
        self.encoder_seconds = 0.0

    # -- identity ------------------------------------------------------------------------------
    def fingerprint(self) -> str:
        return grasp_model_fingerprint(
            self.cfg,
            self.backbone_manifest.fingerprint if self.backbone_manifest else None,
            self.vit_init,
            self.model.nerf.cfg,
            self.ds.fingerprint,
            self.val_ds.fingerprint if self.val_ds else None,
        )

    # -- data ----------------------------------------------------------------------------------
    def build_caches(self) -> None:
        if not self.frozen:
            return
        dtype = getattr(torch, self.cfg.feature_cache_dtype)
        t0 = time.perf_counter()
        self.cache = FeatureCache(self.model, self.train, dtype, self.device)
        if self.held is not None:
            self.held_cache = FeatureCache(self.model, self.held, dtype, self.device)
        self.encoder_seconds = time.perf_counter() - t0

    def batch(
        self,
        obs_set: ObservationSet,
        cache: FeatureCache | None,
        obs: np.ndarray,
        rng_of,
        near: int = 0,
        views: np.ndarray | None = None,
        beside: int = 0,
        holes: int = 0,
    ) -> tuple:
        """feats (B, C, h, w), K (B, 3, 3), E (B, 4, 4), x (B, N, 3), d (B, N, 3) for observations obs.

        Fused: obs are scene indices, and feats (B, V, C, h, w), K (B, V, 3, 3), E (B, V, 4, 4)."""
        scene, cam = (obs, None) if self.fused else obs_set.split(obs)
        x = np.stack(
            [
                sample_candidates(
                    obs_set.faces[s],
                    self.low,
                    self.high,
                    self.cfg.candidates,
                    rng_of(k),
                    near_negatives=near,
                    near_distance=self.cfg.near_distance,
                    other_faces=obs_set.others[s],
                    near_other=self.cfg.near_other,
                    beside_negatives=beside,
                    beside_distance=self.cfg.beside_distance,
                    beside_above=self.cfg.beside_above,
                    positive_margin=self.cfg.positive_margin,
                    hole_negatives=holes,
                    hole_above=self.cfg.hole_above,
                )
                for k, s in enumerate(scene)
            ]
        )
        dev, dt = self.device, self.dtype
        xt = torch.as_tensor(x, device=dev, dtype=dt)
        d = torch.as_tensor(DOWN, device=dev, dtype=dt).expand_as(xt)
        if self.fused:  # observations are scenes: every view, or the subset ``views``
            sel = np.asarray(views if views is not None else range(self.views))
            rgb = obs_set.rgb[scene][:, sel]
            K = torch.as_tensor(obs_set.K[scene][:, sel], device=dev, dtype=dt)
            E = torch.as_tensor(obs_set.E[scene][:, sel], device=dev, dtype=dt)
            if cache is not None:  # a frozen fused backbone: Ω's features of every view, computed once
                feats = cache.feats[torch.as_tensor(scene)][:, torch.as_tensor(sel)]
                return feats.to(dev, dt), K, E, xt, d
            feats = self.model.encode(images_to_tensor(rgb.reshape(-1, *rgb.shape[2:]), dev, dt))
            return feats.view(len(scene), len(sel), *feats.shape[1:]), K, E, xt, d
        K = torch.as_tensor(obs_set.K[scene, cam], device=dev, dtype=dt)
        E = torch.as_tensor(obs_set.E[scene, cam], device=dev, dtype=dt)
        if cache is not None:
            feats = cache.get(scene, cam, dt)
        else:
            feats = self.model.encode(images_to_tensor(obs_set.rgb[scene, cam], dev, dt))
        return feats, K, E, xt, d

    # -- steps ---------------------------------------------------------------------------------
    def lr_at(self, step: int) -> float:
        """The learning rate of 0-based ``step`` (a function of the step alone, so a resumed run matches)."""
        if self.cfg.lr_schedule == "cosine":
            return self.cfg.lr * 0.5 * (1.0 + math.cos(math.pi * step / max(self.total_steps, 1)))
        return self.cfg.lr

    def train_step(self, epoch: int, b: int, perm: np.ndarray) -> float:
        B = self.batch_units
        obs = perm[b * B : (b + 1) * B]
        self.model.train()

        def rng_of(k: int) -> np.random.Generator:
            return np.random.default_rng([self.cfg.seed, epoch, b, k])

        views = None
        if self.fused and self.cfg.view_subsets:
            vr = np.random.default_rng([self.cfg.seed, epoch, b, VIEW_SUBSET_STREAM])
            views = np.sort(vr.choice(self.views, size=int(vr.integers(1, self.views + 1)), replace=False))
        with self.precision.autocast(self.device):
            feats, K, E, x, d = self.batch(
                self.train,
                self.cache,
                obs,
                rng_of,
                near=self.cfg.near_negatives,
                views=views,
                beside=self.cfg.beside_negatives,
                holes=self.cfg.hole_negatives,
            )
            mined = None
            if self.cfg.mined_negatives > 0:
                scenes = obs if self.fused else self.train.split(obs)[0]
                xm, mined = self.mine(feats, K, E, x[:, 1 : 1 + self.cfg.mined_negatives], scenes)
                x = torch.cat([x, xm], dim=1)
                d = torch.as_tensor(DOWN, device=x.device, dtype=x.dtype).expand_as(x)
            logits = self.model.theta(feats, K, E, x, d).float()  # (B, N [+ mined])
        if mined is not None:  # a mined point that ended on a top face is a grasp, not a negative
            others = mined.new_zeros(mined.shape[0], logits.shape[1] - mined.shape[1])
            logits = logits.masked_fill(torch.cat([others, mined], 1), -torch.inf)
        target = torch.zeros(len(obs), dtype=torch.long, device=self.device)
        loss = F.cross_entropy(logits, target)
        if not torch.isfinite(loss):
            raise TrainingDivergedError(
                f"transfer loss became {loss.item()} at epoch {epoch} batch {b}",
                hint="lower --override lr=... and run again (--resume continues from the last checkpoint, if one was written)",
            )
        self.optim.zero_grad(set_to_none=True)
        loss.backward()
        if self.cfg.lr_schedule != "constant":
            for group in self.optim.param_groups:
                group["lr"] = self.lr_at(epoch * self.steps_per_epoch + b) * group.get("lr_factor", 1.0)
        self.optim.step()
        return float(loss.item())

    def mine(
        self, feats: torch.Tensor, K: torch.Tensor, E: torch.Tensor, starts: torch.Tensor, scenes: np.ndarray
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Negatives where the current Θ has its maxima: ``starts`` (B, M, 3) climb Θ for ``mined_steps``
        steps of `optimize`'s Adam (step ``mined_lr``, times 0.8 per step, clamped to the workspace), with
        the features and weights held fixed. -> (the points (B, M, 3), (B, M) True where a point ended on
        a top face of its scene, within ``mined_margin`` of its height: a grasp, not a negative).

        Uniform and near negatives teach Θ where grasps are not, but only where they land; gradient
        ascent at test time goes wherever Θ's maxima are (a U's notch, free air between objects)."""
        low = torch.as_tensor(self.low, device=starts.device, dtype=starts.dtype)
        high = torch.as_tensor(self.high, device=starts.device, dtype=starts.dtype)
        f = feats.detach()
        x = starts.detach().clone().requires_grad_(True)
        d = torch.as_tensor(DOWN, device=x.device, dtype=x.dtype).expand_as(x)
        lr = self.cfg.mined_lr
        opt = torch.optim.Adam([x], lr=lr)
        for _ in range(self.cfg.mined_steps):
            with torch.enable_grad():
                (g,) = torch.autograd.grad(self.model.theta(f, K, E, x, d).sum(), x)
            x.grad = -g
            opt.step()
            lr *= 0.8
            opt.param_groups[0]["lr"] = lr
            with torch.no_grad():
                x.clamp_(min=low, max=high)
        pts = x.detach()
        arr = pts.double().cpu().numpy()
        grasp = np.stack(
            [
                on_top_faces(arr[k], np.concatenate([self.train.faces[s], self.train.others[s]]), self.cfg.mined_margin)
                for k, s in enumerate(scenes)
            ]
        )
        return pts, torch.as_tensor(grasp, device=pts.device)

    @torch.no_grad()
    def heldout(self) -> HeldoutMetrics | None:
        if self.held is None:
            return None
        self.model.eval()
        ranks = []
        n = self.held.scenes if self.fused else self.held.observations
        for start in range(0, n, self.batch_units):
            obs = np.arange(start, min(n, start + self.batch_units))

            def rng_of(k: int, obs=obs) -> np.random.Generator:
                return np.random.default_rng([HELDOUT_SEED, int(obs[k])])

            with self.precision.autocast(self.device):
                feats, K, E, x, d = self.batch(self.held, self.held_cache, obs, rng_of)
                logits = self.model.theta(feats, K, E, x, d)
            ranks.append((1 + (logits[:, 1:] > logits[:, :1]).sum(1)).cpu().numpy())
        r = np.concatenate(ranks).astype(np.float64)
        return HeldoutMetrics(
            observations=len(r),
            top1=float((r == 1).mean()),
            mean_rank=float(r.mean()),
            median_rank=float(np.median(r)),
            random_top1=1.0 / self.cfg.candidates,
        )

    # -- checkpoints ---------------------------------------------------------------------------
    def trainable_state(self) -> dict[str, torch.Tensor]:
        return self.model.head.state_dict() if self.frozen else self.model.state_dict()

    def load_trainable_state(self, state: dict[str, torch.Tensor]) -> None:
        (self.model.head if self.frozen else self.model).load_state_dict(state)


def run_transfer(req: TransferRequest) -> StageResult:
    """Train (or skip, or resume) a grasp-model run (common/stage.py)."""
    return execute(TransferTrainer(req))


def execute(tr: TransferTrainer) -> StageResult:
    """Run a prepared trainer through the stage skeleton: skip-if-identical, resume, train, weights, manifest."""
    req = tr.req
    return run_stage(
        Path(req.out) if req.out is not None else default_out(req, tr.ds.ref),
        tr.fingerprint(),
        kind="grasp_model",
        manifest=GraspModelManifest,
        done="trained",
        body=lambda sr: _train(tr, sr),
        describe=summary,
        force=req.force,
        resume=req.resume,
    )


def _train(tr: TransferTrainer, sr: StageRun) -> GraspModelManifest:
    """The transfer stage's loop, weights and manifest (a fresh or resumed run)."""
    req, run, fp = tr.req, sr.run, sr.fingerprint

    def restore(ckpt: dict[str, Any]) -> int:
        tr.load_trainable_state(ckpt["trainable"])
        tr.optim.load_state_dict(ckpt["optim"])
        return int(ckpt["step"])

    step, _ = sr.resume_from(restore, tr.total_steps)

    t0 = time.perf_counter()
    tr.build_caches()
    held: HeldoutMetrics | None = None
    loss = float("nan")
    desc = {"frozen": "transfer", "finetuned": "transfer (fine-tuning Ω, Φ)", "joint": "transfer (joint, no-NeRF)"}[
        tr.backbone_mode
    ]
    with TrainingProgress(tr.total_steps, desc, plain=req.plain) as progress:
        if tr.cache is not None:
            progress.log(
                f"cached Ω features of {tr.train.observations} training observations "
                f"({tr.cache.nbytes / 2**20:.0f} MiB, {tr.encoder_seconds:.1f} s)"
            )
        progress.log(tr.precision.log_line("transfer"))
        if sr.resume:
            progress.log(f"resuming from step {step}")
        while step < tr.total_steps:
            epoch, b = divmod(step, tr.steps_per_epoch)
            perm = np.random.default_rng([tr.cfg.seed, epoch]).permutation(tr.units)
            loss = tr.train_step(epoch, b, perm)
            step += 1
            record: dict[str, Any] = {"step": step, "epoch": epoch + 1, "loss": loss}
            epoch_done = step % tr.steps_per_epoch == 0
            if epoch_done and ((epoch + 1) % tr.cfg.eval_every_epochs == 0 or step == tr.total_steps):
                held = tr.heldout()
                if held is not None:
                    record.update(heldout_top1=held.top1, heldout_mean_rank=held.mean_rank)
            run.log_metrics(record)
            progress.update(step, epoch=epoch + 1, loss=loss, **({"top1": held.top1} if held else {}))
            if step % tr.cfg.checkpoint_every_steps == 0 or step == tr.total_steps:
                state = {
                    "step": step,
                    "trainable": tr.trainable_state(),
                    "optim": tr.optim.state_dict(),
                    "fingerprint": fp,
                }
                run.save_checkpoint(step, state)
    if held is None:
        held = tr.heldout()
    if not math.isfinite(loss):
        loss = _last_loss(run)

    weights = (
        tr.model.state_dict() if not tr.frozen else {f"head.{k}": v for k, v in tr.model.head.state_dict().items()}
    )
    contents = "head" if tr.frozen else "full"
    meta = {"contents": contents, "fingerprint": fp}
    if tr.backbone_manifest is not None:
        meta["backbone_fingerprint"] = tr.backbone_manifest.fingerprint
    bm = tr.backbone_manifest
    manifest = GraspModelManifest(
        graspnerf_version=__version__,
        fingerprint=fp,
        created_utc=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        backbone_mode=tr.backbone_mode,
        backbone=BackboneLink(
            path=str(Path(req.backbone).resolve()),
            fingerprint=bm.fingerprint,
            datasets=_backbone_datasets(bm),
        )
        if bm is not None
        else None,
        vit_init=tr.vit_init,
        model=tr.model.nerf.cfg,
        dataset=DatasetLink.of(tr.datasets[0]),
        datasets=[DatasetLink.of(d) for d in tr.datasets] if len(tr.datasets) > 1 else None,
        val_dataset=DatasetLink.of(tr.val_ds) if tr.val_ds is not None else None,
        heldout_scenes=tr.heldout_scenes,
        config=tr.cfg,
        weights_contents=contents,
        steps=step,
        epochs=tr.cfg.epochs,
        train_observations=tr.train.observations,
        wall_time_s=time.perf_counter() - t0,
        final_loss=loss,
        heldout=held,
        extra={"encoder_cache_seconds": tr.encoder_seconds, "device": str(tr.device)},
    )
    return sr.finish(manifest, weights, metadata=meta)  # type: ignore[return-value]


def _backbone_datasets(bm: Any) -> list[str]:
    """Refs of the datasets a backbone was pretrained on (for the lineage entry)."""
    for name in ("datasets", "data"):
        value = getattr(bm, name, None)
        if value:
            return [getattr(v, "ref", str(v)) for v in value]
    return []


def _last_loss(run: RunDir) -> float:
    for rec in reversed(run.read_metrics()):
        if "loss" in rec:
            return float(rec["loss"])
    return float("nan")


def summary(status: str, run: Path, m: GraspModelManifest) -> dict[str, Any]:
    """What `transfer --json` prints."""
    return {
        "status": status,
        **({"reason": "identical run exists"} if status == SKIPPED else {}),
        "run": str(run),
        "fingerprint": m.fingerprint,
        "backbone_mode": m.backbone_mode,
        "steps": m.steps,
        "final_loss": m.final_loss,
        "heldout": m.heldout.model_dump() if m.heldout else None,
    }
