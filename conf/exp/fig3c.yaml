# @package _global_
# Fig. 3c: communication reward vs number of TBSs B = 0 ... 8, at M = 20 UAVs.
#   uav-hier train -m +exp=fig3c      -> 5 methods x 9 TBS counts x 3 seeds = 135 training jobs + 108 reference jobs (evaluation only, seconds each)
defaults:
  - override /hydra/launcher: local

scenario:
  num_uavs: 20            # M

# The paper explains the dip of Fig. 3c at B = 1-2 by TBS-HAPS interference: the figure's sweep
# lets the tiers share spectrum. radio.cross_tier_interference=false is the separate-carrier
# variant (2.0 / 2.1 GHz as Table I's carriers suggest), where the dip cannot appear. The regime is
# part of every run's key: `uav-hier figures` never draws this sweep's B = 4 point from fig3a's
# (separate-carrier) runs, and draws both regimes as two files when given both (docs/modeling/radio.md,
# "Fig. 3c"). The whole reproduction, both regimes included: `uav-hier reproduce` (docs/reproduce.md).
radio:
  cross_tier_interference: true

hydra:
  sweep:
    dir: multirun/fig3c/${now:%Y-%m-%d}/${now:%H-%M-%S}
    # short job directory names: override_dirname can pass the 255-character file-name limit
    subdir: ${hydra.job.num}_${method.name}_M${scenario.num_uavs}_B${scenario.num_tbs}_s${seed}
  sweeper:
    params:
      method: ddqn,envelope,hier_llm,edge_only,haps_only,scripted,scripted_naive,hover_best_node,random
      scenario.num_tbs: 0,1,2,3,4,5,6,7,8
      seed: 0,1,2
