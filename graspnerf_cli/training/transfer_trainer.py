"""The state and steps of one `graspnerf transfer` run: `TransferTrainer` holds Θ, the optimiser, the
training and held-out observations and the feature caches, and takes one training step at a time;
training/transfer.py runs it as a stage: a `TrainerBody` in the loop of common/trainer.py."""

from __future__ import annotations

import math
import time

import numpy as np
import torch
import torch.nn.functional as F

from ..common.errors import ValidationError
from ..common.precision import resolve_precision
from ..common.torch_utils import pick_device, seed_everything
from ..common.trainer import Check, finite_check
from ..model.grasp_head import GraspSuccessModel, images_to_tensor
from ..model.visionnerf import VisionNeRF
from .backbone_manifest import load_backbone
from .candidates import DOWN, on_top_faces, sample_candidates
from .grasp_manifest import HeldoutMetrics
from .transfer_config import grasp_model_fingerprint
from .transfer_data import FeatureCache, ObservationSet, first_episodes, heldout_split, load_observations
from .transfer_plan import TransferPlan, TransferRequest, plan_transfer

HELDOUT_SEED = 1_000_003  # held-out candidates use their own stream: the same for every run
VIEW_SUBSET_STREAM = 7_000_001  # a fused step draws its view subset from its own stream
DIVERGED_HINT = (
    "lower --override lr=... and run again (--resume continues from the last checkpoint, if one was written)"
)


class TransferTrainer:
    """One transfer run's state: model, optimiser, data and caches."""

    def __init__(self, req: TransferRequest, plan: TransferPlan | None = None):
        """``plan``: the request's `plan_transfer` (made here when not given); its datasets are reused."""
        self.req = req
        self.plan = plan = plan if plan is not None else plan_transfer(req)
        self.device = pick_device(req.device)
        self.precision = resolve_precision(req.config.precision, self.device)  # its reason, for the log
        self.cfg = plan.cfg  # with the precision that runs, as the fingerprint has it
        seed_everything(self.cfg.seed)
        self.ds, self.datasets, self.val_ds = plan.ds, plan.datasets, plan.val_ds
        self._build_model()
        self._load_scenes()
        self._plan_steps()
        self.cache = self.held_cache = None
        self.encoder_seconds = 0.0

    def _build_model(self) -> None:
        """Θ on the device: on the backbone run's Ω, Φ (frozen or fine-tuned), or, without one, on a VisionNeRF
        from the ViT initialisation (the no-NeRF baseline); the datasets must have the model's image size."""
        from ..model.vit_weights import load_vit

        req, plan = self.req, self.plan
        self.backbone_manifest = None
        self.vit_init = None
        if req.backbone is not None:  # the plan checked the options and that the backbone fits the preset
            nerf, self.backbone_manifest = load_backbone(req.backbone, "cpu")
            self.model = GraspSuccessModel(nerf, self.cfg.head)
            if self.cfg.backbone_training == "frozen":
                self.model.freeze_backbone()
        else:
            nerf = VisionNeRF(plan.model)
            self.vit_init = load_vit(nerf.encoder, plan.model, plan.vit_init)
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

    def _load_scenes(self) -> None:
        """The training observations and the held-out ones (--val-data, else the last episodes)."""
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

    def _plan_steps(self) -> None:
        """The optimiser and the steps: a fused Θ trains on whole scenes (all their views at once), and
        obs_per_step stays the images per step."""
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
        self.fused = self.model.fused
        self.views = self.train.rgb.shape[1]
        self.batch_units = max(1, self.cfg.obs_per_step // self.views) if self.fused else self.cfg.obs_per_step
        self.units = self.train.scenes if self.fused else self.train.observations
        self.steps_per_epoch = math.ceil(self.units / self.batch_units)
        self.total_steps = self.steps_per_epoch * self.cfg.epochs
        self.dtype = next(self.model.parameters()).dtype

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

    def train_step(self, epoch: int, b: int, perm: np.ndarray, check: Check | None = None) -> float:
        """One optimiser step on batch ``b`` of ``epoch`` (the epoch's order ``perm``); ``check`` (the
        loop's, else one that raises the same error) ends the run on a non-finite loss."""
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
        (check or finite_check("transfer", lambda: DIVERGED_HINT))(loss, f"epoch {epoch} batch {b}")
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
