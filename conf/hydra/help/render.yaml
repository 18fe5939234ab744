# `uav-hier render --help`: a short page.
app_name: uav-hier render
header: ""
footer: ""
template: |
  usage: uav-hier render run_dir=DIR [gif=true]

  3D view of a run's evaluation episode (DIR/eval_trajectory.npz, written by train / eval):
  tracks coloured by serving node over a thin grey line, start markers, targets linked to their
  UAVs, TBS/HAPS positions, separation events.

  == Options ==
    run_dir=DIR   the run directory (required)
    gif=true      also write an animated GIF (slower than the PNG; progress is shown)

  == Outputs ==
    DIR/figures/trajectory_3d.png (and trajectory_3d.gif); the files written are printed
