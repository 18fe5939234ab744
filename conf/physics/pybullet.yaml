# Physics backend 'pybullet'.
defaults:
  - base
  - _self_

backend: pybullet
