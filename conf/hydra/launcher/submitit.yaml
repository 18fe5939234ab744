# Alias: hydra/launcher=submitit is hydra/launcher=slurm (SLURM through submitit).
defaults:
  - slurm
