# PPO-LSTM fine-tuning of a trained actor (`geomagnav train --algo ppo-lstm --init MODEL`), e.g. a DAgger
# student: the critic learns alone for the first 25 updates (51,200 samples), then PPO goes on at a
# quarter of Table 1's learning rate, back-propagating through 256 steps as the noisy runs do.
ppo:
  actor_warmup_updates: 25
  learning_rate: 2.5e-5
  bptt_len: 256
