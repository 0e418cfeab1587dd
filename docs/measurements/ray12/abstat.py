import json, glob, statistics as S
rows = {}
for side in ("old", "new"):
    for f in sorted(glob.glob(f"/tmp/ray2/ab_{side}_*.json")):
        t = open(f).read().strip()
        if not t: continue
        d = json.loads(t)
        for k, v in d.items(): rows.setdefault((side, k), []).append(S.median(v))
n = min(len(rows[("old", "s4 t1")]), len(rows[("new", "s4 t1")]))
for k in ("s1 t1", "s4 t1", "s1 t2", "s4 t2", "cpu s1 t1", "cpu s4 t1", "cpu s1 t2", "cpu s4 t2"):
    o = rows[("old", k)][:n]; w = rows[("new", k)][:n]
    r = [b / a for a, b in zip(o, w)]
    print(f"{k:10s} old {S.median(o):.3f} new {S.median(w):.3f}  new/old per pair median {S.median(r):.3f} (min {min(r):.3f} max {max(r):.3f}) n={n}")
for side in ("old", "new"):
    for t in (1, 2):
        r = [a / b for a, b in zip(rows[(side, f"s4 t{t}")], rows[(side, f"s1 t{t}")])]
        print(f"{side} step4/step1 threads={t}: median {S.median(r):.3f} (min {min(r):.3f} max {max(r):.3f})")
