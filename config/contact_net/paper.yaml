# contact_net experiment config 'paper' (contact_net.core.network.config); lengths in
# normalised object units (the cloud inside [-1, 1]^3). Written by save_config.
net:
  name: paper
  num_points: 2048
  physics_hidden: 16
  physics_dim: 10
  object_sa:
  - npoint: 512
    radius: 0.2
    nsample: 32
    mlp: [128, 256]
  - npoint: 128
    radius: 0.4
    nsample: 64
    mlp: [256, 512]
  - npoint: 0
    radius: 0.0
    nsample: 0
    mlp: [512, 1024]
  object_fp: [[1024, 512], [512, 256], [256, 128]]
  object_dim: 128
  hand_hidden: 128
  hand_dim: 16
  posterior_sa:
  - npoint: 512
    radius: 0.08
    nsample: 32
    mlp: [64, 64, 128]
  - npoint: 128
    radius: 0.16
    nsample: 64
    mlp: [128, 128, 256]
  - npoint: 0
    radius: 0.0
    nsample: 0
    mlp: [256, 256, 512]
  posterior_fc: [256, 128]
  posterior_dim: 128
  posterior_dropout: 0.2
  latent_hidden: 256
  latent_dim: 64
  decoder_hidden: 128
  motion_normalisation: max_norm
train:
  steps: 20000
  batch_size: 64
  lr: 0.0001
  lr_final_fraction: 1.0
  warmup_steps: 0
  weight_decay: 0.0
  grad_clip: 5.0
  seed: 666
  heatmap_weight: 100.0
  force_weight: 100.0
  heatmap_pos_weight: 0.0
  kl_coef: 0.05
  kl_start: 1.0e-07
  kl_warmup_steps: 20000
  hint_prob: 0.3
  region_all_ones_prob: 0.0
  physics_dropout: 0.1
  log_every: 20
  eval_every: 1000
  save_every: 1000
  eval_examples: 256
  val_fraction: 0.1
  optimizer_dtype: float32
  device: auto
  num_threads: 0
