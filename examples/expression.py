"""Expression edits: a smile, open eyes and raised brows, on the astronaut and on portraits.

After ``pip install .`` (writes PNGs into ``expression_out/``)::

    python examples/expression.py [portrait.png ...] [--detector yunet.onnx] [-o expression_out]

Without a portrait it edits scikit-image's astronaut and, when the shared
data folder is beside the checkout, a shared portrait too.  The facial
points come from the curves' labels (the vectorizer's face parsing) and,
for parts without labelled curves, from the optional YuNet detector
(``--detector``; the shared model is used when present).  Each edit is one
:func:`pvgcl.edit.deform`: the curves move, and the top level is regenerated
for the new geometry, so the render is the photo with the new expression.
For each portrait it writes the edits side by side at face scale
(``*_sheet.png``: original, smile, open eyes, raised brows) and a 2× render
of the smile.
"""
import argparse
import os
import time
from pathlib import Path

import numpy as np

import pvgcl
from pvgcl.edit import landmarks, open_eyes, raise_brows, smile
from pvgcl.io.images import read_image, write_image

SHARED = Path(__file__).resolve().parents[1].parent / "shared"


def face_crop(points, shape):
    """Rows and columns of a square around the face's landmarks."""
    pts = np.array(list(points.values()))
    centre = 0.5 * (pts.min(0) + pts.max(0))
    half = 0.9 * max(np.ptp(pts[:, 0]), np.ptp(pts[:, 1]), 32)
    y0, x0 = (int(max(0, c - half)) for c in centre[::-1])
    y1, x1 = int(min(shape[0], centre[1] + half)), int(min(shape[1], centre[0] + half))
    return slice(y0, y1), slice(x0, x1)


def edit(name, photo, detector, out_dir):
    t = time.perf_counter()
    pvg = pvgcl.vectorize(photo)
    print(f"{name}: vectorized in {time.perf_counter() - t:.2f} s: {pvg}")
    try:
        points = landmarks(pvg, detector=detector)
    except pvgcl.InputError as exc:
        print(f"  skipped: {exc}")
        return
    sources = sorted(set(points.source.values()))
    print(f"  {len(points)} landmarks from {', '.join(sources)}")
    renders = [pvgcl.render(pvg)]
    for label, fn, amount in (("smile", smile, 0.8), ("open eyes", open_eyes, 0.8),
                              ("raised brows", raise_brows, 0.8)):
        t = time.perf_counter()
        edited = fn(pvg, amount, points=points)
        seconds = time.perf_counter() - t
        renders.append(pvgcl.render(edited))
        print(f"  {label:<13} deform {seconds:.2f} s")
        if fn is smile:
            write_image(out_dir / f"{name}_smile_2x.png", pvgcl.render(edited, scale=2))
    rows, cols = face_crop(points, photo.shape)
    write_image(out_dir / f"{name}_sheet.png", np.hstack([r[rows, cols] for r in renders]))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("images", nargs="*", help="portraits (default: the astronaut and a "
                                                  "shared portrait)")
    parser.add_argument("--detector", default=None, help="YuNet ONNX face detector (optional)")
    parser.add_argument("-o", "--output", default="expression_out")
    args = parser.parse_args()
    detector = args.detector
    shared_model = SHARED / "models" / "face_detection_yunet_2026may.onnx"
    if detector is None and shared_model.is_file():
        detector = shared_model
    out_dir = Path(args.output)
    os.makedirs(out_dir, exist_ok=True)
    jobs = [(Path(p).stem, read_image(p)) for p in args.images]
    if not jobs:
        from skimage import data
        jobs.append(("astronaut", read_image(data.astronaut())))
        portrait = SHARED / "data" / "portraits" / "celebahq_sample_1.jpg"
        if portrait.is_file():
            jobs.append((portrait.stem, read_image(portrait)))
    for name, photo in jobs:
        edit(name, photo, detector, out_dir)
    print(f"wrote {out_dir}/")


if __name__ == "__main__":
    main()
