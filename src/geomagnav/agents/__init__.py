"""Navigators: learned (PPO, PPO-LSTM) and classical (MPSC, DE), behind one predict() interface."""
