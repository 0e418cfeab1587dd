import sys, time, statistics
sys.path.insert(0, "/tmp/ray2")
import numpy as np
import warp as wp
from warpvol.studies import target_rows as T
from warpvol.indirect import peers as _peers
from warpvol import render, Camera
from warpvol.renderers import raycast as R
import probe_kernel as PK
N = int(sys.argv[1]) if len(sys.argv) > 1 else 256
PX = 2 * N
rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 5
vol = T.bench_volume(N); tf = T.bench_transfer_function()
cam = Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=PX, height=PX)
step = float(np.min(vol.spacing)); et = _peers.FIXED_POINT_TERMINATION
orig = R._parallel.launch_tiles
state = {"probe": None, "target": None}
def patched(wpm, kernel, n, inputs, **kw):
    if state["probe"] is None:
        return orig(wpm, kernel, n, inputs, **kw)
    pr, tg = state["probe"], state["target"]
    def inp(off):
        a = inputs(off)
        return a[:-2] + [pr, tg] + a[-2:]
    return orig(wpm, PK.probe_kernel, n, inp, **kw)
R._parallel.launch_tiles = patched
res = {}
for s in (1, 4):
    o = dict(method="raycast", step=s * step, early_termination=et, threads=1)
    img = render(vol, tf, cam, trace=True, **o)
    target = wp.array(img.info["samples_per_pixel"].reshape(-1).astype(np.int32), dtype=int)
    state["probe"], state["target"] = 0, target
    img0 = render(vol, tf, cam, **o)
    assert np.array_equal(img0.rgba, img.rgba), "probe 0 differs"
    for pr in (1, 2, 3, 4):
        state["probe"] = pr; render(vol, tf, cam, **o)
    state["probe"] = None
    res[s] = (o, target, img.info["samples"], int((img.info["samples_per_pixel"] > 0).sum()))
    print(f"step {s}: samples {img.info['samples']} sampling rays {res[s][3]} march {img.info['cell_march']}", flush=True)
times = {}
for r in range(rounds):
    for s in (1, 4):
        o, target, _, _ = res[s]
        for name, pr in (("full", None), ("setup", 1), ("march", 2), ("cells", 3), ("lookloop", 4)):
            state["probe"], state["target"] = pr, target
            i = render(vol, tf, cam, **o).info
            times.setdefault((s, name, "kernel"), []).append(i["kernel_seconds"])
            times.setdefault((s, name, "outside"), []).append(i["seconds"] - i["kernel_seconds"])
        state["probe"] = None
for s in (1, 4):
    med = {k[1:]: statistics.median(v) for k, v in times.items() if k[0] == s}
    mn = {k[1:]: min(v) for k, v in times.items() if k[0] == s}
    full, setup, march = med[("full", "kernel")], med[("setup", "kernel")], med[("march", "kernel")]
    ns = res[s][2]
    print(f"step {s}: full kernel {full*1e3:.1f} ms (min {mn[('full','kernel')]*1e3:.1f}), outside {med[('full','outside')]*1e3:.1f} ms; "
          f"set-up only {setup*1e3:.1f} (min {mn[('setup','kernel')]*1e3:.1f}); march no sampling {march*1e3:.1f} (min {mn[('march','kernel')]*1e3:.1f}); "
          f"sampling = full - march {(full-march)*1e3:.1f} = {(full-march)/ns*1e9:.1f} ns/sample; full/sample {full/ns*1e9:.1f} ns")
    print(f"   cells only (set-up + empty runs + one exit per non-empty cell) {med[('cells','kernel')]*1e3:.1f} (min {mn[('cells','kernel')]*1e3:.1f})")
    print(f"   lookup loop, no sampling (step 4 only meaningful) {med[('lookloop','kernel')]*1e3:.1f} (min {mn[('lookloop','kernel')]*1e3:.1f})")
    per = [f"{a/b:.3f}" for a, b in zip(times[(s,'march','kernel')], times[(s,'full','kernel')])]
    print("   march/full per round", per, " setup/full", [f"{a/b:.3f}" for a, b in zip(times[(s,'setup','kernel')], times[(s,'full','kernel')])])
f4 = [a/b for a, b in zip(times[(4,'full','kernel')], times[(1,'full','kernel')])]
print("step4/step1 kernel per round", [f"{x:.3f}" for x in f4])
