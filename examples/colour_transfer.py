"""Semantic colour edits of portraits: a transfer, a hair recolour, hair highlights.

After ``pip install .`` (writes PNGs and .pvg files into ``colour_out/``)::

    python examples/colour_transfer.py portrait.png reference.png [-o colour_out]
        [--parsing labels.png] [--reference-parsing labels.png]

1. **Transfer** (paper §7): every semantic part of the portrait (hair,
   skin, lips, eyes, brows; the background only when asked) takes the
   colours of the same part of the reference, by OMT of the curves' boundary colours; the light and
   the detail of the portrait stay.  Also at strength 0.5.
2. **Hair recolour**: the hair's hue and chroma (and lightness) become an
   auburn ``#6b3a2a``; its strand highlights and shading stay.
3. **Hair highlighting** (the paper's Fig. "hair color"): a few of the
   longest hair curves are lightened and warmed (a ``transform`` in CIE Lab
   on chosen curves), as a colourist's streaks.

Label maps are optional: without them the built-in face parser labels the
curves (:func:`pvgcl.parse_face`).
"""
import argparse
import os
import time

import numpy as np

import pvgcl
from pvgcl.io.images import write_image

#: Lightening (L*) and warming (a*, b*: towards honey blond) of the streaks.
STREAK_LIGHTER, STREAK_RED, STREAK_YELLOW = 26.0, 7.0, 20.0
#: How many of the longest hair curves get a streak.
STREAKS = 12


def streak(lab):
    out = lab.copy()
    out[:, 0] = np.minimum(out[:, 0] + STREAK_LIGHTER, 95.0)
    out[:, 1] += STREAK_RED
    out[:, 2] += STREAK_YELLOW
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("portrait")
    parser.add_argument("reference")
    parser.add_argument("-o", "--output", default="colour_out")
    parser.add_argument("--parsing", default=None, help="label map of the portrait")
    parser.add_argument("--reference-parsing", default=None, help="label map of the reference")
    args = parser.parse_args()
    os.makedirs(args.output, exist_ok=True)

    def save(name, pvg):
        pvgcl.save(pvg, os.path.join(args.output, f"{name}.pvg"))
        write_image(os.path.join(args.output, f"{name}.png"), pvgcl.render(pvg))

    vec = pvgcl.Vectorizer()
    pvg = vec.run(args.portrait, parsing=args.parsing)
    ref = vec.run(args.reference, parsing=args.reference_parsing)
    save("portrait", pvg)
    save("reference", ref)

    t = time.perf_counter()
    moved = pvgcl.transfer_colors(pvg, ref)
    print(f"transfer: {time.perf_counter() - t:.3f} s for {len(pvg.curves)} curves")
    save("transfer", moved)
    save("transfer_half", pvgcl.transfer_colors(pvg, ref, strength=0.5))
    save("transfer_hair_only", pvgcl.transfer_colors(pvg, ref, parts="hair"))
    # A hair colour is mostly its lightness: take the reference hair's in full.
    save("transfer_hair_full_lightness", pvgcl.transfer_colors(pvg, ref,
                                                               lightness={"hair": 1.0}))

    save("hair_auburn", pvgcl.recolor(pvg, "hair", color="#6b3a2a"))
    save("hair_auburn_same_lightness", pvgcl.recolor(pvg, "hair", color="#6b3a2a",
                                                     lightness=False))

    hair = [i for i, c in enumerate(pvg.curves) if "hair" in c.side_labels]
    longest = sorted(hair, key=lambda i: -pvg.curves[i].length)[:STREAKS]
    save("hair_highlights", pvgcl.recolor(pvg, "hair", transform=streak, curves=longest))
    print(f"wrote {args.output}/: portrait, reference, transfer, transfer_half, "
          f"transfer_hair_only, transfer_hair_full_lightness, hair_auburn, hair_auburn_same_lightness, hair_highlights "
          f"(.pvg and .png)")


if __name__ == "__main__":
    main()
