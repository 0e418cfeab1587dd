"""Shared Warp building blocks (``@wp.func`` and ``@wp.struct``), written once for every method.

==================  ==========================================================================
module              contents
==================  ==========================================================================
``constants``       named mode enums read by the kernels
``geometry``        camera rays, ray / box intersection
``sampling``        trilinear and nearest reconstruction with the NaN material fraction, gradients
``slice_sampling``  bilinear sampling of 2-D slice stacks (2-D slicing, shear-warp)
``classification``  transfer-function evaluation, extinction, opacity, pre-integration tables
``compositing``     the front-to-back and back-to-front "over" rules
``shading``         Blinn-Phong shading of a sample
``optical_models``  what one visited sample does to a pixel, per optical model
``macrocells``      min / max grid for empty-space skipping
==================  ==========================================================================

Nothing here runs at import time: Warp compiles a module the first time one of its kernels is
launched.
"""
