"""ROS-free core: importable and testable without rclpy or DDS.

- ``synthesis``: the data synthesis (rigid and deformable generators, object models, validation) and the
  on-disk dataset with its derived-example cache and training stream;
- ``network``: the heatmap network (model, configuration, checkpoints, kernels) and the inference predictor;
- shared by both: ``example`` (the training example), ``record`` (a generator's stored record), ``hands``
  (hand models and clouds) and ``surface`` (point-cloud sensing, geodesic heatmaps).
"""
