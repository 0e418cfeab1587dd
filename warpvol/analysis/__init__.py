"""Scoring renders: what an image should be and how far it is from it.

- :mod:`~warpvol.analysis.scenes`: scenes with closed-form images (slab, sphere, Gaussian blob,
  Marschner-Lobb), ``wv.scenes``;
- :mod:`~warpvol.analysis.metrics`: rmse, psnr, ssim, max_abs, error maps, convergence order, ``wv.metrics``;
- :mod:`~warpvol.analysis.auto`: ``method="auto"``, the cheapest method expected to meet a tolerance,
  with its cost table ``auto_calibration.json`` next to it, ``wv.auto``;
- :mod:`~warpvol.analysis.comparison`: ``wv.compare``, every method and the isosurface mesh side by side.

Nothing is imported with the package: each module loads on first use.
"""
