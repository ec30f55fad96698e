"""Table 1 of the paper and its figures, from eval runs (labels read from their manifests)."""

from .runs import EvalRun, load_eval_runs
from .table import Table1, build_tables, render

__all__ = ["EvalRun", "Table1", "build_tables", "load_eval_runs", "render"]
