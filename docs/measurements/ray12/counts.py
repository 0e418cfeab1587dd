import sys
sys.argv = [sys.argv[0], "256", "0"]
exec(open("/tmp/ray2/breakdown.py").read().split("times = {}")[0])
for s in (1, 4):
    o, target, ns, nsr = res[s]
    state["probe"], state["target"] = 5, target
    img = render(vol, tf, cam, trace=True, **o)
    state["probe"] = None
    c = img.rgba.reshape(-1, 4).astype(np.float64)
    spp = img.info["samples_per_pixel"].reshape(-1)
    cast = (c[:, 0] > 0) | (spp > 0)
    print(f"step {s}: rays cast {cast.sum()} (sampling {nsr}); general iterations {c[:,0].sum():.0f} "
          f"(sampling rays {c[spp>0,0].sum():.0f}, empty rays {c[(spp==0)&cast,0].sum():.0f}); run face steps {c[:,1].sum():.0f} "
          f"(empty rays {c[(spp==0),1].sum():.0f}); cube jumps {c[:,2].sum():.0f} (empty rays {c[(spp==0),2].sum():.0f}); solid runs {c[:,3].sum():.0f}; samples {ns}")
