import time, statistics, numpy as np
from warpvol.studies import target_rows as T
from warpvol.indirect import peers as _peers
from warpvol import render, Camera
from warpvol.renderers import raycast as R, ray_bounds as RB, empty_distance as ED, scene_params as SP
vol = T.bench_volume(256); tf = T.bench_transfer_function()
cam = Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=512, height=512)
step = float(np.min(vol.spacing)); et = _peers.FIXED_POINT_TERMINATION
acc = {}
def timed(mod, name):
    f = getattr(mod, name)
    def w(*a, **k):
        t = time.perf_counter(); r = f(*a, **k); acc[name] = acc.get(name, 0.0) + time.perf_counter() - t; return r
    setattr(mod, name, w)
timed(R._parallel, "launch_tiles"); timed(RB, "pixel_rectangle"); timed(ED, "distance_array"); timed(R, "pixel_order")
for n in ("minmax_grid", "volume_params", "tf_params", "step_table_params", "macrocell_params", "camera_params", "clip_params", "shading_params"):
    timed(SP, n)
o = dict(method="raycast", step=4*step, early_termination=et, threads=1)
render(vol, tf, cam, **o)
rows = []
for r in range(7):
    acc.clear()
    t = time.perf_counter(); img = render(vol, tf, cam, **o); wall = time.perf_counter() - t
    rows.append(dict(acc, wall=wall, seconds=img.info["seconds"], kernel=img.info["kernel_seconds"]))
keys = rows[0].keys()
for k in keys:
    print(f"{k:20s} median {statistics.median(r[k] for r in rows)*1e3:8.2f} ms")
print("python outside launch_tiles: median", round(statistics.median(r["wall"] - r["launch_tiles"] for r in rows)*1e3, 2), "ms")
import cProfile, pstats, io
pr = cProfile.Profile(); pr.enable()
for r in range(5): render(vol, tf, cam, **o)
pr.disable()
s = io.StringIO(); pstats.Stats(pr, stream=s).sort_stats("tottime").print_stats(14); print(s.getvalue()[-3500:])
