"""The grasp search: the optimiser's config, the search space, the objective Θ(x) of one observation, the
methods (gradient ascent, CEM, random), and the entry points that turn a model and an observation into
ranked grasps (`predict.optimize_observation`, `grasps.optimize_grasps` for `graspnerf optimize`)."""
