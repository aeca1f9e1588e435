"""analysis: the studies and the ``qprover`` command line, over qprover and planar_sim.

The layering is one way: ``qprover`` (the controller library, writes no files) <-
``planar_sim`` (the plant and the closed-loop host) <- ``analysis`` (everything that
writes study files, and the command line). Nothing below imports this package.

* :mod:`analysis.cli`: the ``qprover`` command (typer); every study is a subcommand.
* :mod:`analysis.fig10`: the slip step response of the paper's Fig. 10 (one wheel from
  rest, s* = 0.8, K_p = K_i = 100), the nonlinear simulation against the linear
  prediction of :mod:`qprover.slip_loop`, and the data behind the short discontinuity at
  t = 0+, and its figure (:func:`~analysis.fig10.fig10_plot`) (``qprover analyze
  fig10``, ``python -m analysis.fig10``).
* :mod:`analysis.stability_map`: the closed loop of every controller stack on a bend,
  over a grid of cruise speed and minimum radius and several soils, run as independent
  tasks on dask.distributed, resumable, with heat maps
  (:func:`~analysis.stability_map.stability_heatmap`) and a Parquet table
  (``qprover analyze stability-map``, ``python -m analysis.stability_map``).
* :mod:`analysis.slip_loop_study`: writes the files of the slip-loop study that
  :func:`qprover.slip_loop.slip_loop_study` computes (``qprover analyze slip-loop``,
  ``python -m analysis.slip_loop_study``).
* :mod:`analysis.soil_report`: ``qprover soil``.
* :mod:`analysis.sensitivity`, :mod:`analysis.loopshaped_vs_table1`: the sensitivity and
  loop-shaping comparisons of ``docs/results.md`` (``python -m analysis.sensitivity``).
* :mod:`analysis.specs`: the shipped stability-map SPECs.

Each study module holds its data, its figures (data in, matplotlib ``Figure`` out) and
its command. The sub-modules are imported on demand, so that importing this package imports neither
dask nor matplotlib.
"""

from qprover.extras import require_all as _require_all

_require_all("sim", "the qprover command line and studies (analysis)")

__all__: list[str] = []
