"""Measuring grasps: translation errors and seals against a scene's top faces (`metrics`), `graspnerf
evaluate` over a labelled test dataset, `graspnerf execute` of one grasp and `graspnerf declutter`, with
their run manifests. Evaluation calls the search (grasping/search/); the search never imports this."""
