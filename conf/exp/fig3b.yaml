# @package _global_
# Fig. 3b (survival, episode length) comes from the same training runs as Fig. 3a: this
# is the same sweep (3 methods x 3 seeds at M = 20, B = 4), kept as its own name so that
# `uav-hier train -m +exp=fig3b` reads like the figure it makes.
defaults:
  - fig3a
  - _self_

hydra:
  sweep:
    dir: multirun/fig3b/${now:%Y-%m-%d}/${now:%H-%M-%S}
