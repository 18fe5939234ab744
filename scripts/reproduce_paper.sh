#!/usr/bin/env bash
# Reproduce the paper's Fig. 3a-d: three Hydra sweeps, then `uav-hier figures`.
#
#   scripts/reproduce_paper.sh [quick|paper] [OUT_DIR]
#
#   quick  small budgets, 3 seeds, a subset of the B and M points
#   readme the previous README gallery (docs/results.md): Fig. 3a/3b at train=paper (3 seeds),
#          Fig. 3c/3d sweeps at 5e5 UAV transitions, one seed (each figure from its own sweep)
#   paper  train=paper, 3 seeds, B = 0..8 and M = 5..30 as in the paper (days on 2 cores:
#          docs/benchmarks.md; use LAUNCHER=ray_cluster or LAUNCHER=slurm on a cluster)
#
# fig3a's runs (M = 20, B = 4) are also Fig. 3b's, and the M = 20, B = 4 point of Fig. 3c and
# Fig. 3d: that setting is trained once (in fig3a) and left out of the fig3c / fig3d sweeps;
# `uav-hier figures` picks runs by setting across all three directories.
#
# Environment: N_JOBS (parallel jobs, default -1 = one per core), LAUNCHER (hydra launcher
# config, default: the sweeps' own `local` joblib launcher), UAV_HIER (the command, default
# `uav-hier`; e.g. "python -m hetnet_uav.cli.main"), EXTRA (more overrides for every job).
set -uo pipefail

profile="${1:-quick}"
out="${2:-reproduction/${profile}}"
uav_hier=(${UAV_HIER:-uav-hier})
n_jobs="${N_JOBS:--1}"
extra=(${EXTRA:-})

case "${profile}" in
  quick)
    # Small budgets: 3 seeds (with 2, the t quantile
    # 12.7 makes every band useless), 3 extra B and M values; eval lasts 2 T_max so that
    # flights surviving to T_max are in eval.csv, not only crashes.
    seeds="0,1,2"
    tbs_values="0,2,8"
    uav_values="5,10,30"
    budget=(train=quick train.total_uav_steps=40000 train.eval_seeds=[1000] train.eval_duration_s=120
            train.checkpoint_every_uav_steps=40000 train.tensorboard=false train.progress=log)
    ;;
  readme)
    # The previous README gallery (docs/results.md): Fig. 3a/3b at train=paper (3 seeds); the
    # Fig. 3c/3d sweeps at 5e5 UAV transitions, one seed, DDQN and hier_llm beside the four
    # references (Envelope, the slowest learner, left out of the sweeps).
    seeds="0,1,2"
    sweep_seeds="0"
    tbs_values="0,2,4,8"
    uav_values="5,10,20,30"
    budget=(train=paper train.progress=log)
    sweep_budget=(train=quick train.total_uav_steps=500000 train.progress=log)
    sweep_methods="method=ddqn,hier_llm,scripted,scripted_naive,hover_best_node,random"
    ;;
  paper)
    seeds="0,1,2"
    tbs_values="0,1,2,3,5,6,7,8"
    uav_values="5,10,15,25,30"
    budget=(train=paper train.progress=log)
    ;;
  *)
    echo "usage: $0 [quick|readme|paper] [OUT_DIR]" >&2
    exit 2
    ;;
esac

launcher=()
if [[ -n "${LAUNCHER:-}" ]]; then
  launcher=("hydra/launcher=${LAUNCHER}")
fi
if [[ -z "${LAUNCHER:-}" || "${LAUNCHER}" == local ]]; then
  launcher+=("hydra.launcher.n_jobs=${n_jobs}")
fi

mkdir -p "${out}"
timing="${out}/timing.txt"
echo "profile=${profile} started=$(date -u +%FT%TZ) host_cores=$(nproc)" > "${timing}"
failed=0

step() {  # step NAME ARGS... : run one command, log its wall time
  local name="$1"; shift
  local t0=$SECONDS
  echo "==> ${name}: $*"
  "$@"
  local rc=$?
  echo "${name} rc=${rc} wall_s=$((SECONDS - t0))" | tee -a "${timing}"
  [[ ${rc} -eq 0 ]] || failed=1
}

step fig3a "${uav_hier[@]}" train -m +exp=fig3a "seed=${seeds}" "${budget[@]}" "${launcher[@]}" \
  "hydra.sweep.dir=${out}/fig3a" "${extra[@]}"
sweep_seeds="${sweep_seeds:-${seeds}}"
sweep_budget=("${sweep_budget[@]:-${budget[@]}}")
sweep_methods=(${sweep_methods:-})
step fig3c "${uav_hier[@]}" train -m +exp=fig3c "seed=${sweep_seeds}" "scenario.num_tbs=${tbs_values}" \
  "${sweep_methods[@]}" "${sweep_budget[@]}" "${launcher[@]}" "hydra.sweep.dir=${out}/fig3c" "${extra[@]}"
step fig3d "${uav_hier[@]}" train -m +exp=fig3d "seed=${sweep_seeds}" "scenario.num_uavs=${uav_values}" \
  "${sweep_methods[@]}" "${sweep_budget[@]}" "${launcher[@]}" "hydra.sweep.dir=${out}/fig3d" "${extra[@]}"
# figures are drawn even if some jobs failed: they are listed in figures/problems.txt
if [[ "${profile}" == readme ]]; then  # different budgets (and Fig. 3c's interference): one sweep per figure set
  step figures_3ab "${uav_hier[@]}" figures "${out}/fig3a" --out "${out}/figures_3ab"
  step figures_3c "${uav_hier[@]}" figures "${out}/fig3c" --out "${out}/figures_3c"
  step figures_3d "${uav_hier[@]}" figures "${out}/fig3d" --out "${out}/figures_3d"
else
  step figures "${uav_hier[@]}" figures "${out}/fig3a" "${out}/fig3c" "${out}/fig3d" --out "${out}/figures"
fi

echo "total wall_s=${SECONDS}" | tee -a "${timing}"
echo "figures and summary: ${out}/figures/"
exit ${failed}
