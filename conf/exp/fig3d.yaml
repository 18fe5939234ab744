# @package _global_
# Fig. 3d: handover probability vs number of UAVs M = 5 ... 30, at B = 4 TBSs.
#   uav-hier train -m +exp=fig3d      -> 5 methods x 6 UAV counts x 3 seeds = 90 training jobs + 72 reference jobs (evaluation only, seconds each)
defaults:
  - override /hydra/launcher: local

scenario:
  num_tbs: 4              # B

hydra:
  sweep:
    dir: multirun/fig3d/${now:%Y-%m-%d}/${now:%H-%M-%S}
    # short job directory names: override_dirname can pass the 255-character file-name limit
    subdir: ${hydra.job.num}_${method.name}_M${scenario.num_uavs}_B${scenario.num_tbs}_s${seed}
  sweeper:
    params:
      method: ddqn,envelope,hier_llm,edge_only,haps_only,scripted,scripted_naive,hover_best_node,random
      scenario.num_uavs: 5,10,15,20,25,30
      seed: 0,1,2
