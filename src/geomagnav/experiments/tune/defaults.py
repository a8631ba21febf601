"""Defaults of ``geomagnav tune`` / ``sweep`` (a light module: the CLI's parser reads them without
importing Optuna or torch)."""

DEFAULT_STORAGE = "sqlite:///results/tune/optuna.db"
#: Seed of the held-out evaluation tasks and of their env; no training seed may equal it.
EVAL_SEED = 1_000_003
EVAL_TASKS = 200
#: Seconds between a worker's heartbeats; a trial silent for twice as long is failed and retried.
HEARTBEAT_S = 30
#: The algorithms a study can train.
ALGOS = ("ppo", "ppo-lstm")
