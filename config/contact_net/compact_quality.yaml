# contact_net experiment config of the issue-16 fine-tune of the shipped 'compact' checkpoint (started from its
# weights with `contact_net train --init`; see contact_net/checkpoints/MODEL_CARD.md). Against the posterior
# collapse of the shipped run (held-out KL 0.5 nats, prior and posterior heatmaps equally good: the decoder ignored
# z): free bits (kl_free_bits nats per latent dimension are not penalised) with the KL weight ramped again from
# ~0; against the gap to the robot's one-camera clouds: half of the rigid samples cut to a random single view
# (partial_view_prob). Lengths in normalised object units (the cloud inside [-1, 1]^3).
net:
  name: compact
  num_points: 2048
  physics_hidden: 16
  physics_dim: 10
  object_sa:
  - npoint: 256
    radius: 0.2
    nsample: 16
    mlp: [64, 128]
  - npoint: 64
    radius: 0.4
    nsample: 32
    mlp: [128, 256]
  - npoint: 0
    radius: 0.0
    nsample: 0
    mlp: [256, 512]
  object_fp: [[256, 256], [256, 128], [128, 64]]
  object_dim: 64
  hand_hidden: 32
  hand_dim: 16
  posterior_sa:
  - npoint: 256
    radius: 0.2
    nsample: 16
    mlp: [32, 32, 64]
  - npoint: 64
    radius: 0.4
    nsample: 32
    mlp: [64, 64, 128]
  - npoint: 0
    radius: 0.0
    nsample: 0
    mlp: [128, 128, 256]
  posterior_fc: [256, 128]
  posterior_dim: 64
  posterior_dropout: 0.2
  latent_hidden: 128
  latent_dim: 64
  decoder_hidden: 32
  motion_normalisation: max_norm
train:
  steps: 800
  batch_size: 16
  lr: 0.0005
  lr_final_fraction: 0.1
  warmup_steps: 50
  weight_decay: 0.0
  grad_clip: 5.0
  seed: 666
  heatmap_weight: 100.0
  force_weight: 100.0
  heatmap_pos_weight: 10.0
  kl_coef: 0.05
  kl_start: 1.0e-07
  kl_warmup_steps: 400
  kl_free_bits: 0.05
  hint_prob: 0.3
  region_all_ones_prob: 0.0
  physics_dropout: 0.1
  partial_view_prob: 0.5
  partial_view_distance: [2.0, 4.0]
  log_every: 20
  eval_every: 400
  save_every: 100
  eval_examples: 256
  val_fraction: 0.1
  optimizer_dtype: float32
  device: auto
  num_threads: 0
