# @package _global_
# Fig. 3d beyond the paper (issue 14): handover probability vs M = 30 ... 1000 UAVs at B = 4 TBSs,
# quick profile (10^6 UAV transitions per training job), all methods, three seeds.
#   uav-hier train -m +exp=fig3d_large  -> 3 methods x 4 UAV counts x 3 seeds = 36 training jobs + 48 reference jobs
# Its cost on 2 cores and on a Ray cluster: docs/benchmarks.md, "Whole jobs". The figure's M axis is
# log-scaled (uav-hier figures --m-scale auto: the swept M span more than a decade).
# At M = 1000, 10^6 transitions are 1,000 vector steps (50 s), shorter than one flight (60 s):
# docs/figures/summary_fig3d_large.md (three seeds of every method; seed 0 alone:
# summary_fig3d_large_s0.md). The references do not train, so their
# seeds 1-2 repeat seed 0 exactly.
defaults:
  - override /hydra/launcher: local
  - override /train: quick

scenario:
  num_tbs: 4              # B

hydra:
  sweep:
    dir: multirun/fig3d_large/${now:%Y-%m-%d}/${now:%H-%M-%S}
    # short job directory names: override_dirname can pass the 255-character file-name limit
    subdir: ${hydra.job.num}_${method.name}_M${scenario.num_uavs}_B${scenario.num_tbs}_s${seed}
  sweeper:
    params:
      method: ddqn,envelope,hier_llm,scripted,scripted_naive,hover_best_node,random
      scenario.num_uavs: 30,100,300,1000
      seed: 0,1,2
