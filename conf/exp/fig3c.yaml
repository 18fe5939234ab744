# @package _global_
# Fig. 3c: communication reward vs number of TBSs B = 0 ... 8, at M = 20 UAVs.
#   uav-hier train -m +exp=fig3c      -> 3 methods x 9 TBS counts x 3 seeds = 81 jobs
defaults:
  - override /hydra/launcher: local

scenario:
  num_uavs: 20            # M

hydra:
  sweep:
    dir: multirun/fig3c/${now:%Y-%m-%d}/${now:%H-%M-%S}
    # short job directory names: override_dirname can pass the 255-character file-name limit
    subdir: ${hydra.job.num}_${method.name}_M${scenario.num_uavs}_B${scenario.num_tbs}_s${seed}
  sweeper:
    params:
      method: ddqn,envelope,hier_llm
      scenario.num_tbs: 0,1,2,3,4,5,6,7,8
      seed: 0,1,2
