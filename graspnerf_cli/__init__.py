"""graspnerf: grasp pose optimization on a NeRF that approximates grasp success."""

__version__ = "0.2.0"

# The code version that backbone fingerprints hash (training/pretrain.py: run_fingerprint). It stays at the
# version the committed runs were made with, so that a release does not retrain or refuse them; change it
# only together with a change that is meant to make every pretraining run's fingerprint new.
FINGERPRINT_CODE_VERSION = "0.1.0"
