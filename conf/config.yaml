# hetnet-uav root config. Every Table I number lives in exactly one file of this tree,
# with the paper's symbol in a comment. Compose: `uav-hier train --cfg job`.
defaults:
  - base_config
  - scenario: default
  - physics: dyn
  - radio: itntn
  - env: default
  - method: ddqn
  - cognition: default
  - llm: rule
  - train: quick
  - _self_

seed: 0

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${method.name}_M${scenario.num_uavs}_B${scenario.num_tbs}_s${seed}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
  job:
    name: uav-hier
    chdir: true
    config:
      override_dirname:
        exclude_keys: [resume, run_dir]
