import sys
sys.argv = [sys.argv[0], "256", "0"]
exec(open("/tmp/ray2/breakdown.py").read().split("times = {}")[0])
import statistics
o, target, ns, nsr = res[4]
ref = render(vol, tf, cam, trace=True, **o)
state["probe"], state["target"] = 9, target
new = render(vol, tf, cam, trace=True, **o)
state["probe"] = None
print("p9 image equal:", np.array_equal(new.rgba, ref.rgba), "samples", new.info["samples"], ref.info["samples"],
      "pixels with other counts", int((new.info["samples_per_pixel"] != ref.info["samples_per_pixel"]).sum()))
T_ = {}
for r in range(int(sys.argv[1]) if False else 7):
    for name, pr in (("full", None), ("p0", 0), ("p9", 9)):
        state["probe"], state["target"] = pr, target
        T_.setdefault(name, []).append(render(vol, tf, cam, **o).info["kernel_seconds"])
    state["probe"] = None
rat = [b / a for a, b in zip(T_["p0"], T_["p9"])]; r0 = [b / a for a, b in zip(T_["full"], T_["p0"])]; print("p0/full", [round(x,3) for x in r0])
print("full", [round(x*1e3) for x in T_["full"]], "p9", [round(x*1e3) for x in T_["p9"]])
print(f"p9/full median {statistics.median(rat):.3f} min {min(rat):.3f} max {max(rat):.3f}")
