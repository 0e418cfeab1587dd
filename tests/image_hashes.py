"""Hashes of a fixed matrix of renders: methods x models x options, to prove a refactor changes no image.

``python tests/image_hashes.py --write tests/data/image_hashes.json`` records the sha1 of every image
(``rgba``, ``scalar``, ``depth`` bytes) and its sample count; ``--check FILE`` renders the matrix again
and lists every entry that differs. ``tests/test_image_hashes.py`` runs the check where the platform
(Warp version, machine, processor) is the one the file was written on: float32 kernels compiled for
another processor may round differently, which is no regression.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import platform
import sys

import numpy as np

import warpvol as wv
from warpvol.analysis import scenes


def _scenes():
    """Two small volumes with NaN-free smooth fields and TFs that exercise colour and opacity."""
    ml = scenes.marschner_lobb(n=21)
    z, y, x = np.mgrid[0:20, 0:18, 0:16].astype(np.float32)
    blob = np.exp(-((x - 7.3) ** 2 + (y - 9.1) ** 2 + (z - 11.2) ** 2) / 30.0).astype(np.float32)
    blob[2, 3, 4] = np.nan
    vol = wv.Volume(blob, spacing=(1.0, 1.2, 0.9), origin=(0.5, -1.0, 2.0))
    tf = wv.TransferFunction([(0.0, 0.0, 0.0, 0.0, 0.0), (0.2, 0.2, 0.5, 1.0, 0.08),
                              (0.6, 1.0, 0.7, 0.2, 0.4), (1.0, 1.0, 1.0, 1.0, 0.9)], unit_distance=1.5)
    return {"ml": (ml.volume, ml.tf), "blob": (vol, tf)}


def _cameras(vol):
    return {"persp": wv.Camera.orbit(vol, azimuth=35.0, elevation=25.0, width=20, height=18),
            "ortho": wv.Camera.orbit(vol, azimuth=-60.0, elevation=-15.0, width=18, height=20,
                                     parallel_projection=True)}


def matrix():
    """``(key, method, options)`` for every render of the matrix."""
    phong = wv.Phong()
    rows = []
    for m in ("emission_absorption", "absorption", "emission", "mip", "minip", "average", "scattering"):
        rows.append(("raycast", {"model": m}))
    rows += [("raycast", {"model": "isosurface", "level": 0.5}),
             ("raycast", {"shading": phong}),
             ("raycast", {"shading": phong, "gradient": "forward", "step": 0.7}),
             ("raycast", {"classification": "pre"}),
             ("raycast", {"classification": "preintegrated"}),
             ("raycast", {"interpolation": "nearest", "early_termination": None}),
             ("raycast", {"compositing": "back_to_front"}),
             ("raycast", {"tf_table_tolerance": None}),
             ("raycast", {"empty_space_skipping": False, "step": 1.3})]
    for method in ("slicing2d", "slicing3d", "shearwarp", "splatting"):
        for m in ("emission_absorption", "absorption", "mip", "minip"):
            rows.append((method, {"model": m}))
    rows += [("slicing2d", {"opacity_correction": False}), ("slicing2d", {"compositing": "front_to_back"}),
             ("slicing2d", {"interpolation": "nearest"}),
             ("slicing3d", {"step": 0.6}), ("slicing3d", {"compositing": "front_to_back"}),
             ("shearwarp", {"classification": "post"}), ("shearwarp", {"early_termination": None}),
             ("splatting", {"splat_mode": "per_splat"}), ("splatting", {"kernel_radius": 1.5}),
             ("splatting", {"compositing": "front_to_back"})]
    out = []
    for scene, (vol, tf) in _scenes().items():
        for cname, cam in _cameras(vol).items():
            for method, opts in rows:
                key = f"{scene}/{cname}/{method}/" + ",".join(f"{k}={_label(v)}" for k, v in sorted(opts.items()))
                out.append((key, vol, tf, cam, method, opts))
    return out


def _label(v):
    return "Phong" if isinstance(v, wv.Phong) else repr(v)


def _digest(img):
    h = hashlib.sha1(np.ascontiguousarray(img.rgba).tobytes())
    for extra in (img.scalar, img.depth):
        if extra is not None:
            h.update(np.ascontiguousarray(extra).tobytes())
    return h.hexdigest()


def platform_key():
    import warp

    return {"warp": warp.config.version, "machine": platform.machine(), "processor": platform.processor(),
            "python": platform.python_version()}


def compute(progress=False):
    rows = matrix()
    result = {}
    for i, (key, vol, tf, cam, method, opts) in enumerate(rows):
        img = wv.render(vol, tf, cam, method=method, threads=2, **opts)
        result[key] = {"sha1": _digest(img), "samples": img.info.get("samples")}
        if progress:
            print(f"[{i + 1}/{len(rows)}] {key}", file=sys.stderr)
    return result


def check(path):
    """Entries of the recorded file that differ now: ``{key: (recorded, now)}``."""
    recorded = json.loads(open(path).read())["images"]
    now = compute()
    return {k: (recorded.get(k), now.get(k)) for k in sorted(set(recorded) | set(now))
            if recorded.get(k) != now.get(k)}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", metavar="FILE")
    g.add_argument("--check", metavar="FILE")
    args = p.parse_args(argv)
    if args.write:
        data = {"platform": platform_key(), "images": compute(progress=True)}
        with open(args.write, "w") as f:
            json.dump(data, f, indent=1, sort_keys=True)
            f.write("\n")
        print(f"{len(data['images'])} images -> {args.write}")
        return 0
    diff = check(args.check)
    for k, (a, b) in diff.items():
        print(f"DIFFERS {k}: {a} -> {b}")
    print(f"{len(diff)} of {len(matrix())} differ")
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
