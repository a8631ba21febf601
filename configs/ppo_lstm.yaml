# PPO-LSTM (recurrent PPO), the paper's Table 1 (Zhang et al., Sensors 2025).
# Loaded by geomagnav.agents.ppo_lstm.PPOLSTMConfig.from_yaml; unknown sections or keys are errors.
# Field meanings and units: see the comments in src/geomagnav/agents/ppo_lstm/config.py.

policy:                      # sb3-contrib RecurrentActorCriticPolicy layout
  lstm_hidden_size: 64       # units per LSTM layer
  n_lstm_layers: 1
  shared_lstm: false         # sb3-contrib default: separate actor and critic LSTMs
  enable_critic_lstm: true
  net_arch_pi: [64, 64]      # actor MLP on the LSTM output
  net_arch_vf: [64, 64]      # critic MLP on the LSTM output
  activation: relu
  log_std_init: -2.0         # state-independent Gaussian log std
  ortho_init: false

ppo:
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  clip_range_vf: null        # no value clipping
  normalize_advantage: true  # per minibatch
  learning_rate: 1.0881e-4   # constant unless learning_rate_final is set
  learning_rate_final: null  # set: linear decay to it over total_timesteps
  adam_eps: 1.0e-5           # SB3's Adam epsilon
  ent_coef: 3.65e-6
  vf_coef: 0.462
  max_grad_norm: 0.8
  n_epochs: 20
  n_steps: 2048              # samples per update, all envs together
  batch_size: 512            # samples per minibatch
  bptt_len: 64               # longest back-propagated sequence (steps); null = rollout length
  target_kl: null

normalization:               # SB3 VecNormalize, observations only
  normalize_obs: true
  clip_obs: 10.0
  norm_epsilon: 1.0e-8

run:
  total_timesteps: 1000000
  num_envs: 32               # must equal the env's num_envs and divide n_steps (32: fastest, see config.py)
  seed: 0
  num_threads: 1             # torch threads; 1 measured faster than 2
  lstm_kernel: numba         # update's sequence LSTM: numba (packed, faster) or onednn (nn.LSTM, padded)
  checkpoint_every: 50       # updates; 0 = only on SIGINT/SIGTERM
  checkpoint_dir: null       # folder for checkpoint.pt; null = no automatic checkpoints
