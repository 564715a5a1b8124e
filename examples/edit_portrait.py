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
from pvgcl.edit import landmarks, smile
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

    # Light editing (paper Fig. 5).  The extracted lights are soft: scaling one
    # scales the light it adds (0 removes it), moving one moves it.  Named
    # facial points place a new soft highlight, in colour units of peak change.
    points = landmarks(pvg)
    eyes = points["eye_right_centre"] - points["eye_left_centre"]
    d = float(np.hypot(*eyes))
    for region in pvg.regions_by(kind="highlight"):
        region.scale_laplacian(2.0)
    for region in pvg.regions_by(kind="shadow"):
        region.scale_laplacian(0.5)
    brows = (points["brow_left_centre"] + points["brow_right_centre"]) / 2
    forehead = brows - 0.45 * np.array([-eyes[1], eyes[0]])   # up, across the eye line
    t = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    pvg.add_region(np.c_[forehead[0] + 0.35 * d * np.cos(t), forehead[1] + 0.18 * d * np.sin(t)],
                   kind="highlight", amplitude=(0.06, 0.06, 0.06), label="skin")
    lit = show("light_edit")

    # Semantic colour edit of the base level: the hair's curve sides recoloured,
    # its strand highlights kept; then an expression edit (geometry), whose
    # residual field is regenerated for the moved curves.  Both return a new PVG.
    pvg = pvgcl.recolor(pvg, "hair", color="#8a4b2d")
    r = pvgcl.Renderer(pvg)
    show("hair_auburn")
    pvg = smile(pvg, 0.5, points=points)
    r = pvgcl.Renderer(pvg)
    show("smile")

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
