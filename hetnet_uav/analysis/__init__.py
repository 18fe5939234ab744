"""Figures and tables from run directories: the paper's Fig. 3a-d, summaries, 3D renders.

- :func:`hetnet_uav.analysis.loading.load_runs` reads run / multirun directories and results sets.
- :func:`hetnet_uav.analysis.results.export_run` writes a run's compact results-set entry.
- :func:`hetnet_uav.analysis.figures.make_figures` writes Fig. 3a-d, ``summary.{csv,md}``,
  ``convergence.csv`` and ``claims.md``.
- :func:`hetnet_uav.analysis.render.render_run` draws an evaluation episode in 3D.
"""
