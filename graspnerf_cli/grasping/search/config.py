"""The optimisation config: every option of `optimize`/`evaluate`, with the paper's defaults."""

from __future__ import annotations

from typing import Any, Literal

import pydantic
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from ...common.errors import UsageError
from ...common.overrides import config_keys

Method = Literal["gradient", "random", "cem"]

GRADIENT_ASCENT = "gradient_ascent"
"""An input-only group of fields that apply with ``method: gradient`` alone (a preset's halving and polish)."""


class OptimizeConfig(BaseModel):
    """Gradient ascent on Θ (paper §3.2) and the baselines that share its budget."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    method: Method = Field("gradient", description="gradient: Adam on x; random: best initial candidate; cem")
    views: Literal[1, 3] = Field(3, description="objective: 1 = Θ(g, o_1); 3 = Σ_i Θ(g, o_i)")
    candidates: int = Field(8192, ge=1, le=1 << 22, description="initial candidates, uniform in the workspace")
    steps: int = Field(16, ge=0, le=1000, description="optimisation steps (CEM: iterations after the first)")
    record: tuple[int, ...] = Field((8, 12, 16), description="steps after which the top-k are kept")
    top_k: int = Field(5, ge=1, le=1024, description="candidates kept per recorded step (lowest-from-5: 5)")
    lr: float = Field(0.05, gt=0, le=1.0, description="Adam learning rate at step 0, metres (at most 1)")
    decay: float = Field(0.8, gt=0, le=1, description="learning rate factor after each step")
    direction: tuple[float, float, float] = Field((0.0, 0.0, -1.0), description="fixed approach direction d")
    seed: int = Field(0, ge=0, lt=1 << 62, description="seed of the initial candidates (per scene: seed + scene index)")
    chunk: int = Field(4096, ge=1, le=1 << 22, description="candidates per forward/backward pass (bounds memory)")
    cem_elite: float = Field(1 / 64, gt=0, lt=1, description="CEM: share of the population kept as elite")
    cem_smoothing: float = Field(0.3, ge=0, lt=1, description="CEM: weight of the old mean/std in each update")
    halving: tuple[int, ...] = Field(
        (), description="successive halving: after each listed step the lower-scoring half is dropped (() = off)"
    )
    nms_mm: float = Field(
        0.0, ge=0, le=1000, description="recorded top-k at least this far apart, mm, greedy by score (0 = the paper)"
    )
    polish_mm: float = Field(
        0.0,
        ge=0,
        le=100,
        description="after the last step, line search Θ along d within ± this many mm (0 = the paper)",
    )
    polish_step_mm: float = Field(0.25, gt=0, le=100, description="spacing of the polish's line search, mm")
    polish_top: int = Field(5, ge=1, le=1024, description="how many of the final best candidates are polished")
    precision: Literal["auto", "fp32", "bf16"] = Field(
        "auto", description="Θ's layers in bf16 autocast or fp32; auto = bf16 where the hardware runs it natively"
    )

    @model_validator(mode="before")
    @classmethod
    def _method_rules(cls, data: Any) -> Any:
        """None: not given (the field's default). The ``gradient_ascent`` group's fields apply under the
        values set outside it, and only to gradient ascent: the other methods share a preset's budget, not
        its halving and polish; its halving keeps the steps before the run's last, so a run of fewer
        ``steps`` keeps the rest of the preset."""
        if not isinstance(data, dict):
            return data
        data = dict(data)
        group = data.pop(GRADIENT_ASCENT, None) or {}
        if data.get("method", cls.model_fields["method"].default) == "gradient":
            steps = data.get("steps")
            for key, value in group.items():
                if key == "halving" and isinstance(steps, int) and isinstance(value, list | tuple):
                    value = tuple(h for h in value if h < steps)
                data.setdefault(key, value)
        return {k: v for k, v in data.items() if v is not None}

    @field_validator("record")
    @classmethod
    def _sorted(cls, v: tuple[int, ...]) -> tuple[int, ...]:
        if not v or any(s < 0 for s in v) or list(v) != sorted(set(v)):
            raise ValueError("record must be increasing, non-negative step numbers, e.g. 8,12,16")
        return v

    @field_validator("halving")
    @classmethod
    def _increasing(cls, v: tuple[int, ...]) -> tuple[int, ...]:
        if list(v) != sorted(set(v)):
            raise ValueError(f"halving steps {','.join(map(str, v))} must be strictly increasing, e.g. 2,4,6,8")
        return v

    @model_validator(mode="after")
    def _fits(self) -> OptimizeConfig:
        if self.halving:
            if self.method != "gradient":
                raise ValueError("halving applies to --method gradient only")
            bad = [h for h in self.halving if not 1 <= h <= self.steps - 1]
            if bad:
                raise ValueError(f"halving step {bad[0]} is outside 1..{self.steps - 1} (steps - 1)")
            if self.candidates >> len(self.halving) < self.top_k:
                raise ValueError(
                    f"{len(self.halving)} halvings leave fewer than the top {self.top_k} of {self.candidates} candidates"
                )
        if self.polish_mm > 0:
            if self.method != "gradient":
                raise ValueError("--polish-mm (the polish) applies to --method gradient only")
            if self.polish_mm / self.polish_step_mm > 1000:
                raise ValueError(
                    f"--polish-mm ±{self.polish_mm:g} mm at {self.polish_step_mm:g} mm spacing is over 2001 points per"
                    " candidate; widen polish_step_mm"
                )
        if self.record[-1] > self.steps:
            raise ValueError(f"--record step {self.record[-1]} is beyond --steps {self.steps}")
        if self.top_k > self.candidates:
            raise ValueError(f"--candidates {self.candidates} is fewer than the top {self.top_k} kept")
        if sum(c * c for c in self.direction) < 1e-12 or max(abs(c) for c in self.direction) > 1e6:
            raise ValueError("direction must be non-zero and finite")
        return self

    @property
    def evaluations(self) -> int:
        """Θ evaluations (candidate points) a run of gradient ascent or CEM spends: N (steps + 1)
        without halving; with it, each step's population (the one after the final step included)."""
        n, total = self.candidates, 0
        for step in range(self.steps + 1):
            total += n
            if step in self.halving:
                n -= n // 2
        return total + min(self.polish_top, n) * self.polish_points

    @property
    def polish_points(self) -> int:
        """Points on each polished candidate's line (the offsets -R..R at the spacing); 0 when off."""
        return 2 * round(self.polish_mm / self.polish_step_mm) + 1 if self.polish_mm > 0 else 0


_FLAGS = {
    "candidates": "--candidates",
    "steps": "--steps",
    "record": "--record",
    "lr": "--lr",
    "decay": "--decay",
    "halving": "--halving",
    "nms_mm": "--nms-mm",
    "polish_mm": "--polish-mm",
    "precision": "--precision",
}


def make_config(**kwargs: object) -> OptimizeConfig:
    """Build an OptimizeConfig from CLI values (None: not given); an unknown key is a UsageError that lists
    the valid ones, a bad value one naming the flag."""
    unknown = [k for k in kwargs if k not in OptimizeConfig.model_fields and k != GRADIENT_ASCENT]
    if unknown:
        raise UsageError(
            f"unknown optimize config key '{unknown[0]}'", hint=f"valid keys: {', '.join(config_keys(OptimizeConfig))}"
        )
    try:
        return OptimizeConfig(**kwargs)
    except pydantic.ValidationError as exc:
        err = exc.errors()[0]
        field = str(err["loc"][0]) if err["loc"] else ""
        msg = err["msg"].removeprefix("Value error, ")
        what = f"invalid {_FLAGS.get(field, '--' + field.replace('_', '-'))}: " if field else "invalid options: "
        raise UsageError(what + msg, hint="see `graspnerf optimize --help`") from exc


def parse_steps(text: str, flag: str = "--record", example: str = "8,12,16") -> tuple[int, ...]:
    """'8,12,16' -> (8, 12, 16); a malformed list is a UsageError naming ``flag``."""
    try:
        return tuple(int(s) for s in text.split(",") if s.strip())
    except ValueError as exc:
        raise UsageError(f"invalid {flag} {text!r}: expected comma-separated steps, e.g. {example}") from exc
