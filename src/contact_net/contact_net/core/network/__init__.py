"""The heatmap network: PointNet++ + CVAE model, its configuration, checkpoints, compiled kernels and the
inference predictor."""
