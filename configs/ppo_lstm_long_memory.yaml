# PPO-LSTM with back-propagation through 256 steps instead of 64 (everything else: Table 1).
# For noisy sensors, where a policy must average its field changes over ~100 steps.
ppo:
  bptt_len: 256
