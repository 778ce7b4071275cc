"""Part perception beside the network (`models/`): clustering, NMS, voxels and the pixel layout of distillation,
losses."""
