"""The scene of the cell-face tests (ray casting's walk and lookup): sheets exactly on macro-cell faces.

A 33^3 volume with a sheet on the face x = 16 (value 1) and one on y = 8 (0.7), faces of 8- and
4-voxel cells, transparent elsewhere; a TF that is 0 up to 0.3; orthographic rays down z through the
pixel centres, so segment midpoints lie on cell faces, where a walk's rounding or a lookup may find
either cell. Skipping must then drop only samples that add exactly nothing.
"""

import numpy as np

import warpvol as wv


def cell_face_scene():
    """``(vol, tf, cam)`` of the cell-face tests."""
    n = 33
    field = np.zeros((n, n, n), np.float32)
    field[:, :, 16] = 1.0  # an opaque sheet exactly on the face x = 16 between two cells
    field[:, 8, :] = 0.7
    vol = wv.Volume(field)
    tf = wv.TransferFunction([(0.0, 1, 1, 1, 0.0), (0.3, 1, 1, 1, 0.0), (1.0, 1, 0.5, 0.2, 0.8)])
    cam = wv.Camera([16.0, 16.0, 60.0], [16.0, 16.0, 16.0], view_up=(0, 1, 0), parallel_projection=True,
                    parallel_scale=16.5, width=33, height=33)
    return vol, tf, cam
