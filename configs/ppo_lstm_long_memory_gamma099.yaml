# PPO-LSTM with back-propagation through 256 steps and a shorter horizon: γ 0.99 instead of Table 1's
# 0.995 (everything else: Table 1). At 100 nT the paths are 2.4× the straight distance
# (CHANGELOG.md, the learned navigators' trials); a goal reward discounted faster pays more for
# arriving sooner.
ppo:
  bptt_len: 256
  gamma: 0.99
