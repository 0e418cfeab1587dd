"""Measurements over many renders: benchmarks and stability studies.

- :mod:`~warpvol.studies.bench`: ``warpvol bench`` (``wv.bench``): speed against accuracy sweeps with
  Pareto fronts, or with ``--targets`` the perf-target table against VTK;
- :mod:`~warpvol.studies.stability`: ``warpvol stability`` (``wv.stability``): error against view
  angle, zoom, step and classification;
- :mod:`~warpvol.studies.distributed_bench`: worker scaling and out-of-core rendering of
  ``render_distributed`` (``python -m warpvol.studies.distributed_bench``);
- :mod:`~warpvol.studies.tf_recovery`: the CT-head TF-recovery experiment of ``wv.inverse``
  (tutorial 14);
- :mod:`~warpvol.studies.reconstruction`: ``wv.inverse.reconstruct_volume`` against scikit-image's
  SART and FBP on a 3-D Shepp–Logan phantom's exact projections (tutorial 15).

Nothing is imported with the package: each module loads on first use.
"""
