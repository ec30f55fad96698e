"""Training stages: VisionNeRF pretraining (``pretrain``) and the grasp head (``transfer``)."""
