# PPO-LSTM with back-propagation through 256 steps and LSTMs of 128 units instead of Table 1's 64
# (everything else: Table 1). Asks whether the 100 nT path length (CHANGELOG.md) is a matter of
# the policy's capacity.
policy:
  lstm_hidden_size: 128
ppo:
  bptt_len: 256
