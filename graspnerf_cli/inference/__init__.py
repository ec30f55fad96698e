"""Inference on trained runs, kept apart from training (as VGN's detection.py is).

- `load`: a run folder of any grasp-model kind -> its model and manifest (one registry of loaders).
- `heatmap`: Θ over a grid of positions on one observation (`graspnerf heatmap`).
- `render_views`: novel views rendered by a backbone (`graspnerf render`).

Layering: inference sits above `model`, `training` and `baselines` (whose runs it loads) and below
`grasping`, `reporting` and `commands`.
"""
