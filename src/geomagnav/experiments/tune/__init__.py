"""`geomagnav tune` and `geomagnav sweep`: Optuna studies over the training of PPO and PPO-LSTM.

**Tune** (:mod:`.study`). One trial = one training run with hyperparameters drawn by the algorithm's
search space (:data:`.samplers.SAMPLERS`, rl-baselines3-zoo style) on a fixed budget and training
seed; its objective is the success rate (SR) of the trained model on a fixed held-out set of random
evaluation tasks, drawn and run with a seed (:data:`.defaults.EVAL_SEED`) that no training run uses.
During training the success rate of the last 100 training episodes is reported about
:data:`.trials.REPORTS_PER_TRIAL` times, and Optuna's ``MedianPruner`` stops trials that fall below
the median of earlier trials at the same step. The best finished trial is exported as a YAML config
that ``geomagnav train --algo A --config`` accepts.

**Sweep** (:mod:`.sweep`). One trial = one training seed of a fixed config (a ``GridSampler`` over the
seeds); the report is the mean and Student-t 95 % confidence interval of SR and SPL over the seeds.

**Storage and workers** (:mod:`.storage`, :mod:`.workers`). Every study lives in an Optuna RDB
storage: an SQLite file by default (:data:`.defaults.DEFAULT_STORAGE`), or any SQLAlchemy URL
(``postgresql://user@host/db``) that many workers on many machines share: each worker runs the same
command with the same ``--storage`` and ``--study``. Workers record a heartbeat; a trial whose
worker died (no heartbeat for ``2 * heartbeat`` seconds) is marked FAIL and re-queued with the same
parameters (``RetryHeartbeatStaleTrialCallback``), so a killed worker loses at most its running
trial. A study of N trials is done when N trials are COMPLETE or PRUNED in total, however many
workers ran them: a worker starts a trial only while finished + running trials are fewer than N,
and waits (instead of leaving) while others' trials still run, so that it can take over one whose
worker died. Ctrl-C stops a worker: its running trial is marked FAIL, the study stays in the
storage, and the same command continues it. Database passwords never appear in a message.

This ``__init__`` imports nothing, so that the CLI's parser can read :mod:`.defaults` without
loading Optuna or torch.
"""
