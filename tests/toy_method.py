"""A rendering method from outside the package: what a user's own module would hold.

``toy`` renders emission-absorption and MIP with warpvol's float64 reference integrator at its own
``step``, so its images are exact to compare against; it registers itself with one
``wv.register_method`` call and no edit to warpvol.
"""

import warpvol as wv

CALLS = []


def toy_render(vol, tf, cam, *, model, step, gain):
    """The toy method: every option arrives filled in (``model`` too)."""
    CALLS.append({"model": model, "step": step, "gain": gain})
    res = wv.reference.render_arrays(vol, tf, cam, model=model, step=step)
    rgba = res.rgba * gain
    return wv.Image(rgba, scalar=res.scalar, info={"method": "toy", "seconds": res.info["seconds"],
                                                   "samples": res.info["samples"]})


SPEC = wv.MethodSpec(
    name="toy", render=toy_render, models=("emission_absorption", "mip"),
    options={"step": 1.0, "gain": wv.Option(1.0, range=(0.0, 1.0), doc="scales the image")},
    sweep={"step": (2.0, 1.0, 0.5)},
    cost=5000.0,  # ns per sample: a numpy integrator, far slower than the kernels
    bytes_per_voxel=8, doc="the float64 reference as a method (tests)")


def register(**kw):
    return wv.register_method(SPEC, **kw)
