# PPO-LSTM with back-propagation through 256 steps and the learning rate falling linearly from
# Table 1's 1.0881e-4 to 1e-5 over the run's total_timesteps (everything else: Table 1).
# Every constant-rate run at 100 nT stalled after 0.5-1M steps (CHANGELOG.md); this tries annealing.
ppo:
  bptt_len: 256
  learning_rate_final: 1.0e-5
run:
  total_timesteps: 1000000
