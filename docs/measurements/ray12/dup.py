import sys
sys.argv = [sys.argv[0], "256", "0"]
exec(open("/tmp/ray2/breakdown.py").read().split("times = {}")[0])
import statistics
for s in (1, 4):
    o, target, ns, nsr = res[s]
    ref = render(vol, tf, cam, **o).rgba
    state["probe"], state["target"] = 6, target
    assert np.array_equal(render(vol, tf, cam, **o).rgba, ref)
    state["probe"] = None
T_ = {}
for r in range(6):
    for s in (1, 4):
        o, target, ns, nsr = res[s]
        for name, pr in (("full", None), ("dup-crossing", 6), ("setup", 1)):
            state["probe"], state["target"] = pr, target
            T_.setdefault((s, name), []).append(render(vol, tf, cam, **o).info["kernel_seconds"])
        state["probe"] = None
for s in (1, 4):
    f = T_[(s, "full")]; d = T_[(s, "dup-crossing")]; st = T_[(s, "setup")]
    diff = [b - a for a, b in zip(f, d)]
    print(f"step {s}: full {statistics.median(f)*1e3:.1f} ms, crossing twice {statistics.median(d)*1e3:.1f}: crossing cost median {statistics.median(diff)*1e3:.1f} ms "
          f"(per round {[round(x*1e3,1) for x in diff]}), = {statistics.median([x/y for x,y in zip(diff,f)]):.3f} of the frame; set-up only {statistics.median(st)*1e3:.1f} = {statistics.median([x/y for x,y in zip(st,f)]):.3f}")
