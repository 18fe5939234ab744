#!/usr/bin/env bash
# Reproduce the paper's Fig. 3a-d: every job of the three grids, exported into a compact results
# set, then every figure, summary and claim verdict drawn from that set (docs/reproduce.md).
#
#   scripts/reproduce_paper.sh <smoke|quick|paper> [uav-hier reproduce options...]
#
# e.g.  scripts/reproduce_paper.sh quick --budget envelope=paper
#       scripts/reproduce_paper.sh paper --launcher ray --n-jobs 64
#       scripts/reproduce_paper.sh quick --only fig3a,fig3b
#
# Resumable: run the same command again after an interruption (or on another machine with
# results/ copied over): finished jobs are skipped, unfinished ones resumed, the figures redrawn.
# Run directories go to outputs/reproduce/<profile>/runs/ (--out), the results set to
# results/<profile>/ (--results), the figures to results/<profile>/figures/.
#
# Environment: UAV_HIER (the command, default `uav-hier`; e.g. "python -m hetnet_uav").
set -euo pipefail

if [[ $# -lt 1 || "$1" == -h || "$1" == --help ]]; then
  echo "usage: $0 <smoke|quick|paper> [uav-hier reproduce options...]  (uav-hier reproduce --help)" >&2
  [[ $# -lt 1 ]] && exit 2 || exit 0
fi
uav_hier=(${UAV_HIER:-uav-hier})
exec "${uav_hier[@]}" reproduce "$@"
