"""graspnerf: grasp pose optimization on a NeRF that approximates grasp success."""

__version__ = "0.1.0"
