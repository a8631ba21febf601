"""Experiments: training, evaluation, tuning, figures, benchmarks and the paper protocols."""
