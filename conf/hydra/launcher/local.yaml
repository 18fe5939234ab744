# Local parallel jobs in worker processes (hydra-joblib-launcher); the default launcher of
# the conf/exp/fig3* sweeps.  uav-hier train -m +exp=fig3d hydra.launcher.n_jobs=2
# Extends the plugin's `joblib` schema; a job trains with train.torch_threads (default 1)
# torch threads, so one job per core.
defaults:
  - joblib

n_jobs: -1                # concurrent jobs; -1 = one per CPU core
timeout: null             # per job [s]; null = no limit
