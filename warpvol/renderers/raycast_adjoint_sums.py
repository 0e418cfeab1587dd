"""The camera chain's pixel sums (``raycast_adjoint._camera_gradient``) in numpy's order, in one launch.

The chain rule to the eye needs float64 sums of per-pixel float32 vectors (``(H * W, 3)``, row-major):
the column sums ``cols[c] = sum_r x[r, c]`` and row sums ``rows[r] = sum_c x[r, c]`` of one array and
the whole-image sums ``total = sum_i y[i]`` of one or two others (perspective: ``x = G`` and ``y`` the
origins' gradients; orthographic: ``x`` the origins', ``y`` the directions'; shaded: the light
vector's too). numpy's ``x.sum(axis=0, dtype=np.float64)`` of an ``(n, 3)`` float32 array, and its
column / row sums over ``(H, W, 3)`` views, start at ``+0.0`` and add the values one after the other
in index order (float32 to float64 is exact); so does :func:`pixel_sums_kernel`, in every output:
the same bits. Where numpy's inner loop runs over the 3 components of one pixel at a time (1.25 ms
for one whole-image sum at 256^2, 0.54 ms for the row sums' transposed copy and sum), the kernel's
loops are compiled: about 0.2 ms for all of them.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def _add(acc: wp.vec3d, v: wp.vec3) -> wp.vec3d:
    """``acc + v``, each float32 component widened to float64 (exact) first."""
    return wp.vec3d(acc[0] + wp.float64(v[0]), acc[1] + wp.float64(v[1]), acc[2] + wp.float64(v[2]))


@wp.kernel
def pixel_sums_kernel(x: wp.array(dtype=wp.vec3), y: wp.array(dtype=wp.vec3), z: wp.array(dtype=wp.vec3),
                      height: int, width: int, totals_count: int, cols: wp.array(dtype=wp.vec3d),
                      rows: wp.array(dtype=wp.vec3d), totals: wp.array(dtype=wp.vec3d)):
    """Thread ``t < width``: ``cols[t] = sum_r x[r * width + t]`` (``r`` ascending); ``width <= t <
    width + height``: ``rows[r] = sum_c x[r * width + c]`` (``c`` ascending, ``r = t - width``); then
    ``totals[0] = sum_i y[i]`` and, where ``totals_count`` is 2, ``totals[1] = sum_i z[i]`` (``i``
    ascending). Every sum starts at ``+0.0`` and adds in float64.

    Parameters
    ----------
    x : wp.array(dtype=wp.vec3)
        ``height * width`` vectors, row-major: the column and row sums' input.
    y, z : wp.array(dtype=wp.vec3)
        The whole-image sums' inputs (``z`` read only where ``totals_count`` is 2).
    height, width : int
        The image's rows and columns.
    totals_count : int
        Whole-image sums: 1 (``y``) or 2 (``y`` and ``z``).
    cols, rows, totals : wp.array(dtype=wp.vec3d)
        ``width``, ``height`` and ``totals_count`` outputs.
    """
    t = wp.tid()
    acc = wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(0.0))
    if t < width:
        for r in range(height):
            acc = _add(acc, x[r * width + t])
        cols[t] = acc
    elif t < width + height:
        r = t - width
        for c in range(width):
            acc = _add(acc, x[r * width + c])
        rows[r] = acc
    elif t == width + height:
        for i in range(y.shape[0]):
            acc = _add(acc, y[i])
        totals[0] = acc
    else:
        for i in range(z.shape[0]):
            acc = _add(acc, z[i])
        totals[1] = acc
