"""Beyond one machine: sort-last rendering of bricked volumes and time series on Dask.

- :mod:`~warpvol.distributed.dask_render`: ``render_distributed`` (a dask or zarr volume, brick by
  brick on a Dask cluster, composited sort-last) and ``render_series`` (a 4-D time series,
  frame-parallel, to PNGs or an MP4); the module docstring has the method;
- :mod:`~warpvol.distributed.composite_kernel`: the Warp kernels that fold the partial images.

The benchmark of both is :mod:`warpvol.studies.distributed_bench`. Importing this package loads
neither Dask nor Warp (they load with the first render); the names of the former module
``warpvol.distributed`` are all here.
"""

from .dask_render import OPTIONS, render_distributed, render_series, segment_ranges, supported_methods

__all__ = ["render_distributed", "render_series", "supported_methods"]
