"""`graspnerf evaluate`: optimise on every scene of a labelled test dataset and measure the errors.

For every scene and recorded step: best-success (error of the top-1 by Θ) and lowest-from-5 (the
lowest error of the top five), in mm, plus the mean error of a uniformly random candidate. The eval
run folder holds manifest.json (EvalManifest, written last) and results.jsonl (SceneResult lines).

While it runs, a single process appends every finished scene to the run's journal,
results.partial.jsonl (common/journal.py: one line per scene, flushed and fsynced; a line torn by a
kill is recognised and dropped). A re-run with the same fingerprint continues at the first missing
scene, and since scene i's seed is ``seed + i`` whatever came before, results.jsonl is the
uninterrupted run's, byte for byte: the kept scenes' lines are copied from the journal verbatim. A
journal of another fingerprint is refused (RunDir.prepare) and never read. Under torchrun nothing is
journaled and every scene is evaluated.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from ... import __version__
from ...common.atomic import fingerprint, write_text_atomic
from ...common.errors import DataCorruptionError, UsageError, ValidationError
from ...common.journal import Journal, read_journal
from ...common.precision import resolve_precision
from ...common.progress import TrainingProgress
from ...common.runs import run_path, runs_root
from ...common.stage import StageResult, StageRun, manifest_doc, run_stage
from ...data.store import check_name
from ..lineage import DatasetInfo, read_lineage
from ..search.config import OptimizeConfig
from .eval_manifest import RESULTS_FILE, SCHEMA_VERSION, TIMINGS_FILE, EvalManifest, SceneResult
from .eval_results import journal_entry, parse_journal_entry, scene_result, summarise
from .metrics import scene_quads


def _select_scenes(n: int, scenes: Sequence[int] | None) -> list[int]:
    if scenes is None:
        return list(range(n))
    bad = [s for s in scenes if not 0 <= s < n]
    if bad:
        raise UsageError(f"--scenes {bad[0]} is outside the dataset's 0..{n - 1}")
    return list(scenes)


@dataclass
class EvaluateRequest:
    """What `graspnerf evaluate` was asked to do (the CLI fills it; usable from Python)."""

    model: Path  # the grasp model run folder
    data: str  # the labelled test dataset REF
    config: OptimizeConfig
    out: Path | None = None
    preset: str = "cpu"
    scenes: Sequence[int] | None = None  # None: every scene
    force: bool = False
    device: str = "auto"
    store: Path | None = None
    log: Callable[[str], None] = print
    progress: bool = False


def evaluate(req: EvaluateRequest) -> StageResult:
    """Evaluate ``req.config.method`` with grasp model ``req.model`` on dataset ``req.data``.

    Returns a `StageResult` ("evaluated" or "skipped"; common/stage.py). An eval run with the same fingerprint is reused. Under
    torchrun the scenes are split over the ranks (rank r takes every world-size-th scene from the
    r-th) and rank 0 writes the one run; its results.jsonl is the single-process one, byte for byte
    (at equal threads per process). ``req.progress`` draws a bar on stderr when it is a terminal.
    """
    from ...common import ddp
    from ...common.torch_utils import stage_device

    dev = stage_device(req.device)
    info = ddp.init_distributed(dev)
    try:
        return _evaluate(req, ddp.local_device(dev, info), info)
    finally:
        ddp.shutdown(info)


def _evaluate(req: EvaluateRequest, dev, info) -> StageResult:
    from ...common import ddp
    from ...data import open_dataset

    model_dir, cfg, log = req.model, req.config, req.log
    lineage = read_lineage(model_dir)  # broken lineage fails here, before any work
    precision = resolve_precision(cfg.precision, dev)
    cfg = cfg.model_copy(update={"precision": precision.name})  # the manifest says what ran
    with open_dataset(req.data, store=req.store, verify_bytes=True) as ds:
        c = ds.manifest.config
        info_ds = DatasetInfo(
            ref=str(ds.ref),
            path=str(ds.path),
            fingerprint=ds.fingerprint,
            task=c.task,
            set=c.set,
            split=c.split,
            scenes=len(ds),
        )
        chosen = _select_scenes(len(ds), req.scenes)
        out = Path(req.out) if req.out is not None else default_eval_dir(model_dir, info_ds, cfg)
        fp = fingerprint(
            {
                "schema": SCHEMA_VERSION,
                "model": lineage.fingerprint,
                "dataset": info_ds.fingerprint,
                "scenes": chosen,
                "config": cfg.model_dump(mode="json"),
            }
        )
        job = _EvalJob(
            ds, info_ds, chosen, model_dir, lineage, cfg, precision, dev, info, req.preset, log, req.progress
        )
        return run_stage(
            out,
            fp,
            kind="eval",
            manifest=EvalManifest,
            done="evaluated",
            setup=job.prepare,
            body=job.run,
            describe=manifest_doc,
            force=req.force,
            main=info.is_main,
            share=lambda action: ddp.broadcast_object(action, info),  # every rank follows rank 0's decision
            on_skip=lambda run: log(
                f"evaluate: {run} is up to date (same model, dataset and config); skipped (--force redoes it)"
            ),
        )


@dataclass
class _EvalJob:
    """The evaluate stage's work on a fresh run: every chosen scene (this rank's share), then rank 0's outputs."""

    ds: Any
    info_ds: DatasetInfo
    chosen: list[int]
    model_dir: Path
    lineage: Any
    cfg: OptimizeConfig
    precision: Any
    dev: Any
    info: Any
    preset: str
    log: Callable[[str], None]
    progress: bool
    _state: Any = field(default=None, init=False)  # the journal a resumed run continues (`_kept`)

    def prepare(self) -> tuple[dict[int, Any], Any]:
        """(ground truth, model), and every check that they fit the dataset and the config: `run_stage`'s
        setup, so a refusal leaves no run folder (imports torch)."""
        import torch

        from ...inference.load import load_grasp_model
        from ..search.checks import check_query, check_views

        self.dev = torch.device(self.dev)
        quads = self._ground_truth()
        model, _ = load_grasp_model(Path(self.model_dir), self.dev)
        check_views(self.cfg, self.ds[self.chosen[0]].rgb.shape[0], f"dataset {self.info_ds.ref}")
        check_query(model, self.cfg, self.ds.workspace)
        return quads, model

    def run(self, sr: StageRun) -> EvalManifest:
        from ...common import ddp

        quads, model = sr.setup
        chosen, info, log = self.chosen, self.info, self.log
        if self.info_ds.split != "test" and info.is_main:
            log(
                f"evaluate: note: {self.info_ds.ref} is a '{self.info_ds.split}' split; the paper evaluates on test splits"
            )
        # One process keeps every finished scene in the journal and continues after the last one on a re-run;
        # under torchrun every scene is evaluated again and nothing is journaled.
        kept = self._kept(sr) if not info.enabled else {}
        journal = Journal.open(sr.run.journal_path, "eval", sr.fingerprint, self._state) if not info.enabled else None
        todo = [i for i in chosen if i not in kept]
        mine = todo[info.rank :: info.world_size]
        if info.is_main:
            log(self.precision.log_line("evaluate"))
        if info.enabled:
            if info.is_main and sr.resume:
                log(f"evaluate: the scenes kept in {sr.run.journal_path} are not reused over several processes")
            log(f"evaluate: rank {info.rank}/{info.world_size}: {len(mine)} of {len(chosen)} scenes")
            if not mine:
                log(f"evaluate: rank {info.rank} is idle: {len(chosen)} scenes for {info.world_size} ranks")
        t0 = time.perf_counter()
        results = self._optimise(model, mine, quads, journal, len(kept))
        gathered = ddp.gather_objects(results, info)
        if not info.is_main:
            ddp.barrier(info)
            return sr.run.load_manifest(EvalManifest)  # type: ignore[return-value]
        manifest = self._manifest(sr, gathered, kept, t0)
        sr.finish(manifest)
        sr.run.journal_path.unlink(missing_ok=True)  # the run is complete: results.jsonl holds every scene
        ddp.barrier(info)
        return manifest

    def _ground_truth(self) -> dict[int, Any]:
        """Every chosen scene's top faces, first: a dataset without them fails before any optimisation."""
        quads = {}
        for i in self.chosen:
            q = scene_quads(self.ds[i])
            if q.shape[0] == 0:
                raise ValidationError(
                    f"dataset {self.info_ds.ref} scene {i} has no ground-truth top faces",
                    hint="evaluate needs a labelled test dataset written by gen-scenes",
                )
            quads[i] = q
        return quads

    def _optimise(
        self, model: Any, mine: list[int], quads: dict[int, Any], journal: Journal | None, done: int
    ) -> list[tuple[SceneResult, float]]:
        """Optimise on this process's scenes, each finished one journaled (one process); (result, seconds) each."""
        import torch

        from ..search.predict import optimize_observation

        ds, cfg, dev, log = self.ds, self.cfg, self.dev, self.log
        results: list[tuple[SceneResult, float]] = []
        last = cfg.record[-1]
        try:
            with TrainingProgress(len(mine), "evaluate", plain=not self.progress or None) as bar:
                say = log if bar.plain else bar.log
                for n, i in enumerate(mine, 1):
                    scene = ds[i]
                    t = time.perf_counter()
                    res = optimize_observation(
                        model,
                        scene.rgb,
                        scene.intrinsics,
                        scene.extrinsics,
                        ds.workspace,
                        cfg,
                        seed=cfg.seed + i,  # a function of the scene index alone: a resumed run draws the same
                        depth=scene.depth,
                    )
                    if dev.type == "cuda":
                        torch.cuda.synchronize()
                    r = scene_result(i, scene, quads[i], res)
                    seconds = time.perf_counter() - t
                    if journal is not None:
                        journal.append_line(journal_entry(r, seconds))
                    results.append((r, seconds))
                    rec = r.records[str(last)]
                    say(
                        f"evaluate: scene {done + n}/{done + len(mine)} (#{i}): step {last} best-success "
                        f"{rec.best_success_mm:.1f} mm, lowest-from-5 {rec.lowest_from_5_mm:.1f} mm ({seconds:.1f} s)"
                    )
                    if not bar.plain:
                        bar.update(n, best_mm=round(rec.best_success_mm, 2))
        except KeyboardInterrupt:
            if journal is not None:
                journal.close()
                state = read_journal(journal.path, "eval")  # what is on disk, whenever the signal came
                kept_now = len(state.entries) if state else 0
                log(f"evaluate: interrupted; {kept_now} of {len(self.chosen)} scenes kept in {journal.path}")
            raise
        finally:
            if journal is not None:
                journal.close()
        return results

    def _manifest(self, sr: StageRun, gathered: list, kept: dict, t0: float) -> EvalManifest:
        """results.jsonl and timings in scene order (the kept scenes as the journal wrote them), and the manifest."""
        cfg, out = self.cfg, sr.run.path
        order = {s: k for k, s in enumerate(self.chosen)}
        lines = {r.scene: (r.model_dump_json(), sec) for part in gathered for r, sec in part}
        lines.update({i: (raw, sec) for i, (_, raw, sec) in kept.items()})  # kept scenes: the journal's bytes
        scene_results = {r.scene: r for part in gathered for r, _ in part} | {i: r for i, (r, _, _) in kept.items()}
        ordered = sorted(lines, key=order.__getitem__)
        seconds = [lines[i][1] for i in ordered]
        write_text_atomic(
            out / TIMINGS_FILE, "".join(json.dumps({"scene": i, "seconds": lines[i][1]}) + "\n" for i in ordered)
        )
        write_text_atomic(out / RESULTS_FILE, "".join(lines[i][0] + "\n" for i in ordered))
        ordered_results = [scene_results[i] for i in ordered]
        return EvalManifest(
            graspnerf_version=__version__,
            fingerprint=sr.fingerprint,
            created_utc=datetime.now(timezone.utc).isoformat(timespec="seconds"),
            model=self.lineage,
            dataset=self.info_ds,
            task_label=self.info_ds.label,
            method=cfg.method,
            views=cfg.views,
            preset=self.preset,
            config=cfg,
            scenes=self.chosen,
            summary=summarise(ordered_results, cfg, seconds),
            device=str(self.dev),
            precision_reason=self.precision.reason,
            world_size=self.info.world_size,
            wall_time_s=time.perf_counter() - t0,
        )

    def _kept(self, sr: StageRun) -> dict[int, tuple[SceneResult, str, float]]:
        """The scenes a resumed run keeps from its journal, by index: (result, its exact line, seconds).
        Also remembers the journal's state for `Journal.open`; a fresh run starts a new journal."""
        self._state = None
        if not sr.resume:
            return {}
        state = read_journal(sr.run.journal_path, "eval")
        if state is None or state.fingerprint != sr.fingerprint:  # prepare checked this under the lock
            raise ValidationError(f"{sr.run.journal_path} changed while {sr.run.path} was locked")
        kept: dict[int, tuple[SceneResult, str, float]] = {}
        for number, line in enumerate(state.entries, 2):
            result, raw, seconds = parse_journal_entry(line, sr.run.journal_path, number)
            scene = result.scene
            if scene not in self.chosen or scene in kept:
                raise DataCorruptionError(
                    f"{sr.run.journal_path} line {number}: scene {scene} is not one of this run's or is repeated",
                    hint="delete the file or pass --force to start over",
                )
            kept[scene] = (result, raw, seconds)
        self._state = state
        first = next((k for k, i in enumerate(self.chosen) if i not in kept), len(self.chosen))
        torn = "; discarded a torn last line (a scene cut off mid-write is evaluated again)" if state.torn_tail else ""
        where = (
            f"starting at scene {first + 1}/{len(self.chosen)} (#{self.chosen[first]})"
            if first < len(self.chosen)
            else "none left to evaluate"
        )
        self.log(
            f"evaluate: continuing {sr.run.path}: {len(kept)} of {len(self.chosen)} scenes kept in "
            f"{sr.run.journal_path.name}, {where}{torn}"
        )
        return kept


def default_eval_dir(model_dir: Path, info: DatasetInfo, cfg: OptimizeConfig) -> Path:
    """$GRASPNERF_RUNS (default runs)/eval/<model folder>--<dataset ref>--<method>-<views>v (labels come from manifests)."""
    ds_name, _, version = info.ref.partition("@")
    name = f"{Path(model_dir).resolve().name}--{check_name(ds_name)}-{version}--{cfg.method}-{cfg.views}v"
    return run_path(runs_root() / "eval", name)


def summary_lines(m: EvalManifest) -> list[str]:
    """A few human lines about an eval run, for the CLI."""
    lines = [
        f"{m.task_label} | {m.model.head} / {m.model.backbone} | {m.method} | {m.views}-view(s) | "
        f"{len(m.scenes)} scenes of {m.dataset.ref}"
    ]
    polished = f", polished ±{m.config.polish_mm:g} mm along d" if m.config.polish_mm else ""
    for s in m.summary.steps:
        label = f"step {s.step:>3}" + (polished if s.step == m.config.steps else "")
        lines.append(
            f"  {label}: best-success mean {s.best_success.mean_mm:7.2f} mm "
            f"(median {s.best_success.median_mm:.2f}, <5mm {s.best_success.under_5mm:.0%}) | "
            f"lowest-from-5 mean {s.lowest_from_5.mean_mm:7.2f} mm"
            + ("" if s.best_height_mean_mm is None else f" | top-1 height {s.best_height_mean_mm:+.2f} mm")
            + ("" if s.seal_rate is None else f" | seal rate {s.seal_rate:.0%} (of 5: {s.seal_rate_of_5:.0%})")
        )
    lines.append(f"  uniformly random candidate: mean {m.summary.random_candidate.mean_mm:.2f} mm")
    return lines


def manifest_json(m: EvalManifest) -> dict:
    return json.loads(m.model_dump_json())
