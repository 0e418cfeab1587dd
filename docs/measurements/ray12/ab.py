"""One process: bench scene, raycast step 1 and 4 interleaved, threads 1 and 2; prints JSON."""
import sys, json, time, numpy as np
from warpvol.studies import target_rows as T
from warpvol.indirect import peers as _peers
from warpvol import render, Camera
N = int(sys.argv[1]); rounds = int(sys.argv[2]); save = sys.argv[3] if len(sys.argv) > 3 else None
vol = T.bench_volume(N); tf = T.bench_transfer_function()
cam = Camera.orbit(vol, azimuth=30.0, elevation=20.0, width=2 * N, height=2 * N)
step = float(np.min(vol.spacing)); et = _peers.FIXED_POINT_TERMINATION
out = {}
imgs = {}
for s in (1, 4):
    for n in (1, 2):
        img = render(vol, tf, cam, method="raycast", step=s * step, early_termination=et, threads=n, trace=True)
        imgs[f"{s} {n}"] = img
    assert np.array_equal(imgs[f"{s} 1"].rgba, imgs[f"{s} 2"].rgba)
if save:
    np.savez(save, **{f"rgba{s}": imgs[f"{s} 1"].rgba for s in (1, 4)}, **{f"spp{s}": imgs[f"{s} 1"].info["samples_per_pixel"] for s in (1, 4)})
for r in range(rounds):
    for n in (1, 2):
        for s in (1, 4):
            t = time.process_time()
            i = render(vol, tf, cam, method="raycast", step=s * step, early_termination=et, threads=n).info
            out.setdefault(f"s{s} t{n}", []).append(i["seconds"])
            out.setdefault(f"cpu s{s} t{n}", []).append(time.process_time() - t)
print(json.dumps(out))
