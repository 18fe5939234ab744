# @package _global_
# Fig. 3a (and 3b): training curves of the three methods at M = 20 UAVs, B = 4 TBSs.
#   uav-hier train -m +exp=fig3a              -> 5 methods x 3 seeds = 15 training jobs + 4 reference policies x 3 seeds (evaluation only) (joblib launcher, hydra/launcher=local)
#   uav-hier train -m +exp=fig3a seed=0,1,2,3,4     (command-line sweeps replace these lists)
#   uav-hier figures multirun/fig3a/<date>/<time>
defaults:
  - override /hydra/launcher: local

scenario:
  num_uavs: 20            # M
  num_tbs: 4              # B

hydra:
  sweep:
    dir: multirun/fig3a/${now:%Y-%m-%d}/${now:%H-%M-%S}
    # short job directory names: override_dirname can pass the 255-character file-name limit
    subdir: ${hydra.job.num}_${method.name}_M${scenario.num_uavs}_B${scenario.num_tbs}_s${seed}
  sweeper:
    params:
      method: ddqn,envelope,hier_llm,edge_only,haps_only,scripted,scripted_naive,hover_best_node,random
      seed: 0,1,2
