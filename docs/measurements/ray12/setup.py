import sys
sys.argv = [sys.argv[0], "256", "0"]
exec(open("/tmp/ray2/breakdown.py").read().split("times = {}")[0])
import statistics
T_ = {}
o, target, ns, nsr = res[4]
for r in range(7):
    for name, pr in (("full", None), ("pixel+bounds", 7), ("+camera_ray+box clip", 8), ("+segment range+interior", 1)):
        state["probe"], state["target"] = pr, target
        T_.setdefault(name, []).append(render(vol, tf, cam, **o).info["kernel_seconds"])
    state["probe"] = None
for k_, v in T_.items():
    print(f"step 4 {k_:28s} median {statistics.median(v)*1e3:7.1f} ms min {min(v)*1e3:7.1f}")
