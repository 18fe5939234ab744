# @package _global_
# The paper's proposal: DDQN + edge-LLM reflection + HAPS meta-controller.
defaults:
  - /learner: ddqn

method:
  name: hier_llm
  edge_llm: true
  haps_llm: true

# Node hysteresis chosen for this method as for DDQN (best comm reward on validation seeds
# 2000-2002, the train=paper policy of seed 0, time-to-trigger 0.2 s): the edge tier moves
# alpha2 and with it the scale of A_tele, so DDQN's 0.2 is not hier_llm's knee
# (docs/modeling/learn.md: 0.2 -> 30.7 Mbps, 0.0113 HO/step; 0.4 -> 31.3, 0.0068; 0.5 -> 27.2).
# Re-trained at 0.4 (train=paper, 3 seeds): comm 28.2 +- 9.1 Mbps (seeds 24.4-31.7), HO 0.0049.
learner:
  tele_hysteresis: 0.4
