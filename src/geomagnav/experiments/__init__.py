"""Product commands: evaluation, metrics, training, tuning and seed sweeps, figures, demo, benchmarks."""
