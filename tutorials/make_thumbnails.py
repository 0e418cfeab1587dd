"""Regenerate ``tutorials/thumbnails/NN.png`` (small, < 60 kB each) from the tutorials' figures.

Run every tutorial first (``python tutorials/NN_name.py``, figures in ``tutorials/figures/``), then
``python tutorials/make_thumbnails.py [--figures DIR]``.
"""

import argparse
from pathlib import Path

from PIL import Image

HERE = Path(__file__).resolve().parent

# The figure that stands for each tutorial in tutorials/README.md
THUMBNAIL_OF = {
    "01": "isosurface_vs_dvr", "02": "ct_head_models", "03": "one_ray", "04": "equal_images_different_work",
    "05": "classifications", "06": "lighting_abc", "07": "stack_switch", "08": "proxy_polygons",
    "09": "intermediate_and_warp", "10": "kernel_radius", "11": "dvr_mip_minip", "12": "pareto",
    "13": "clip_and_crop",
    "14": "views",
    "15": "reconstructions",
}
WIDTH = 360
LIMIT = 60_000


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--figures", default=str(HERE / "figures"))
    args = p.parse_args()
    out = HERE / "thumbnails"
    out.mkdir(exist_ok=True)
    for number, name in THUMBNAIL_OF.items():
        src = Path(args.figures) / f"{number}_{name}.png"
        if not src.is_file():
            print(f"skip {number}: {src} missing")
            continue
        img = Image.open(src).convert("RGB")
        img.thumbnail((WIDTH, WIDTH))
        dst = out / f"{number}.png"
        for colors in (256, 128, 64):
            img.quantize(colors=colors, method=Image.Quantize.MEDIANCUT).save(dst, optimize=True)
            if dst.stat().st_size < LIMIT:
                break
        print(f"{dst} {img.size[0]} x {img.size[1]}, {dst.stat().st_size / 1000:.0f} kB")


if __name__ == "__main__":
    main()
