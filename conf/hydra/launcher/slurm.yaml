# One SLURM job per sweep job, submitted as a job array (hydra-submitit-launcher;
# pip install "hetnet-uav[slurm]").  On the cluster's login node:
#   uav-hier train -m +exp=fig3c hydra/launcher=slurm hydra.launcher.partition=cpu
# Extends the plugin's `submitit_slurm` schema (all its fields can be overridden).
defaults:
  - submitit_slurm

timeout_min: 180          # wall-clock limit per job [min]
cpus_per_task: 1          # a job uses train.torch_threads torch threads
mem_gb: 4                 # memory per job [GB]
signal_delay_s: 120       # SIGUSR1 this long before the limit
max_num_timeout: 0        # resubmissions after a timeout
array_parallelism: 256    # jobs of the array running at once
setup: null               # shell lines run before each job, e.g. ["module load python"]
