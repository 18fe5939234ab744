# Jobs as Ray tasks (hydra-ray-launcher; pip install "hetnet-uav[ray]").
#   local:   uav-hier train -m +exp=fig3d hydra/launcher=ray_cluster      (starts Ray here)
#   cluster: uav-hier train -m +exp=fig3d hydra/launcher=ray_cluster hydra.launcher.ray.init.address=auto
# On a cluster the sweep directory must be on a file system every node sees.
# Extends the plugin's `ray` schema.
defaults:
  - ray

ray:
  init:                   # keyword arguments of ray.init()
    address: null         # null: start a local instance; auto: join the running cluster
    num_cpus: null        # local instance: CPUs Ray may use (null = all)
    include_dashboard: false
  remote:                 # keyword arguments of ray.remote() for each job
    num_cpus: 1           # CPUs reserved per job (a job uses train.torch_threads threads)
    num_gpus: 0           # GPUs per job: 1 with train.device=cuda runs one job per GPU (Ray sets CUDA_VISIBLE_DEVICES)
