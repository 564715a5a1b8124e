"""Vectorize a portrait, edit it the ways the paper shows, and score the edits.

After ``pip install .`` (writes PNGs, a .pvg and an SVG into ``edit_out/``)::

    python examples/edit_portrait.py [portrait.png] [-o edit_out]

Without an argument it uses scikit-image's astronaut.  Each edit changes only
primitives; the :class:`pvgcl.Renderer` re-uploads just the changed level and
warm-starts the solver, so each re-render is cheap.
"""
import argparse
import os
import time

import numpy as np

import pvgcl
from pvgcl.io.images import read_image, write_image


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("image", nargs="?", help="portrait (default: skimage's astronaut)")
    parser.add_argument("-o", "--output", default="edit_out")
    args = parser.parse_args()
    if args.image:
        photo = read_image(args.image)
    else:
        from skimage import data
        photo = read_image(data.astronaut())
    os.makedirs(args.output, exist_ok=True)

    def out(name, image):
        write_image(os.path.join(args.output, f"{name}.png"), image)

    t = time.perf_counter()
    pvg = pvgcl.vectorize(photo)
    print(f"vectorized in {time.perf_counter() - t:.2f} s: {pvg}")
    r = pvgcl.Renderer(pvg)

    def show(name, **kw):
        t = time.perf_counter()
        image = r.render(**kw)
        s = r.last_stats
        print(f"  {name:<22} {1000 * (time.perf_counter() - t):6.1f} ms, "
              f"{s['iterations']} iterations, uploaded {s['uploaded'] or 'nothing'}")
        out(name, image)
        return image

    full = show("all_levels")
    show("base_only", levels="base")
    show("clipart_base_middle", levels="base+middle")

    # Retouching (paper Table 1): fine-detail PRs off, or scaled.
    pvg.fields["fine"].enabled = False
    retouched = show("retouch_fine_off")
    pvg.fields["fine"].enabled = True
    pvg.fields["fine"].coefficient = 0.5
    show("retouch_fine_half")
    pvg.fields["fine"].coefficient = 1.0

    # Light editing: strengthen the extracted highlights (linear dodge), fade the
    # shadows, and paint a new highlight with 40 % opacity (paper Fig. 5).
    for region in pvg.regions:
        if region.kind == "highlight":
            region.scale_laplacian(2.5)
        else:
            region.opacity = 0.3
    # the new highlight goes on the face: the centre of the skin curves
    skin = np.vstack([c.points for c in pvg.curves if "skin" in c.side_labels] or
                     [np.array([[pvg.width / 2, pvg.height / 2]])])
    cx, cy = np.median(skin, axis=0)
    rad = 0.03 * pvg.width
    t = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    pvg.add_region(np.c_[cx + rad * np.cos(t), cy + rad * np.sin(t)], laplacian=(20, 20, 20),
                   kind="highlight", blend="dodge", opacity=0.4)
    lit = show("light_edit")

    # Semantic colour edit of the base level: tint the hair side of every curve
    # (a hairline curve keeps its skin or background side as it is).
    tint = np.array([1.15, 0.85, 0.7])
    for curve in pvg.curves:
        left_part, right_part = curve.side_labels
        curve.set_colors(left=np.clip(curve.left * tint, 0, 1) if left_part == "hair" else None,
                         right=np.clip(curve.right * tint, 0, 1) if right_part == "hair" else None)
    show("hair_tint")

    # Resolution independence: the same PVG at twice the size.
    show("all_levels_x2", scale=2.0)

    pvgcl.save(pvg, os.path.join(args.output, "edited.pvg"))
    pvgcl.export_svg(pvg, os.path.join(args.output, "edited.svg"))

    # How far the edits moved the portrait, by the paper's metrics.
    for name, image in (("retouch", retouched), ("light edit", lit)):
        _, f = pvgcl.metrics.flip(full, image)
        _, i = pvgcl.metrics.is_flip(full, image)
        print(f"  {name:<10} FLIP {100 * f:.2f} %   IS-FLIP {100 * i:.2f} %")
    print(f"wrote {args.output}/")


if __name__ == "__main__":
    main()
