# PPO-LSTM hyperparameters found by `geomagnav tune` on a reduced budget (100,000 steps a trial); see docs/tuning.md.
# Study 'ppo-lstm-100k', 30 trials (13 complete, 17 pruned), best = trial 29: held-out SR 0.695, SPL 0.400 on
# 200 random tasks (eval seed 1000003), training seed 0. Tuned for 100k steps: at 1M steps, compare before adopting.
# Loaded by PPOLSTMConfig.from_yaml; train with: geomagnav train --algo ppo-lstm --config configs/ppo_lstm_tuned.yaml
policy:
  lstm_hidden_size: 128
  n_lstm_layers: 1
  shared_lstm: false
  enable_critic_lstm: true
  net_arch_pi:
  - 128
  - 128
  net_arch_vf:
  - 128
  - 128
  activation: relu
  log_std_init: -1.2428204937741671
  ortho_init: false
ppo:
  gamma: 0.995
  gae_lambda: 0.9
  clip_range: 0.2
  clip_range_vf: null
  normalize_advantage: true
  learning_rate: 0.0013287557957322046
  adam_eps: 1.0e-05
  ent_coef: 2.1859723653281918e-07
  vf_coef: 0.8427085986775258
  max_grad_norm: 0.8
  n_epochs: 10
  n_steps: 2048
  batch_size: 1024
  bptt_len: 64
  target_kl: null
normalization:
  normalize_obs: true
  clip_obs: 10.0
  norm_epsilon: 1.0e-08
run:
  total_timesteps: 100000
  num_envs: 32
  seed: 0
  num_threads: 1
  checkpoint_every: 50
  checkpoint_dir: null
