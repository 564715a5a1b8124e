"""Benchmark of the built-in face parser against CelebAMask-HQ label maps.

For every label map in ``../shared/data/parsing`` (``*_gt.png`` ground
truth, ``*_pred.png`` a network's prediction) and its portrait in
``../shared/data/portraits``: IoU of hair, face (skin, nose, eyes, brows,
mouth and lips), background, neck and each inner part, for
:func:`pvgcl.parse_face` with the YuNet detector (``../shared/models``) and
without it (OpenCV's bundled Haar cascade locates the face), and the parse
time.  Targets: hair IoU ≥ 0.75, face IoU ≥ 0.85 (means).  ``--sheet`` writes
photo | truth | parse (each run) panels per portrait.

Run from the repository root::

    python bench/parsing.py [--data ../shared/data] [--sheet out.png]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pvgcl.io.images import read_image, read_label_map  # noqa: E402
from pvgcl import labels as ids  # noqa: E402
from pvgcl.vectorization.parsing import parse_face  # noqa: E402

#: Part name → CelebAMask-HQ ids scored together.
PARTS = {"hair": (ids.HAIR,), "face": ids.FACE, "background": (ids.BACKGROUND,),
         "neck": (ids.NECK,), "eyes": (ids.L_EYE, ids.R_EYE),
         "brows": (ids.L_BROW, ids.R_BROW), "nose": (ids.NOSE,),
         "lips": (ids.U_LIP, ids.L_LIP)}
TARGETS = {"hair": 0.75, "face": 0.85}


def iou(truth, parsed, ids) -> float:
    a, b = np.isin(truth, ids), np.isin(parsed, ids)
    union = (a | b).sum()
    return float((a & b).sum() / union) if union else 1.0


def palette() -> np.ndarray:
    pal = np.random.RandomState(3).randint(40, 255, (256, 3)).astype(np.uint8)
    pal[0] = 0
    return pal


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--detector", default=None,
                    help="YuNet ONNX (default: ../shared/models/face_detection_yunet_*.onnx)")
    ap.add_argument("--sheet", default=None, help="write photo | truth | parse per run panels here")
    args = ap.parse_args(argv)
    data = Path(args.data)
    maps = sorted((data / "parsing").glob("*.png"))
    if not maps:
        print(f"no label maps under {data / 'parsing'}")
        return 1
    detector = args.detector or next(iter(sorted((data.parent / "models").glob("*yunet*.onnx"))),
                                     None)
    runs = {"yunet": detector, "no detector": None} if detector else {"no detector": None}
    pal, rows = palette(), {}
    for run, det in runs.items():
        scores, times = {p: [] for p in PARTS}, []
        print(f"\n== {run} ==")
        print(f"{'portrait':24s}" + "".join(f"{p:>11s}" for p in PARTS) + "   time")
        for path in maps:
            name = path.stem.rsplit("_", 1)[0]
            photo = next(iter(sorted((data / "portraits").glob(name + ".*"))))
            img = read_image(photo)
            truth = read_label_map(path, img.shape[:2])
            t0 = time.perf_counter()
            parsed = parse_face(img, detector=det)
            times.append(time.perf_counter() - t0)
            vals = {p: iou(truth, parsed, ids) for p, ids in PARTS.items()}
            for p, v in vals.items():
                scores[p].append(v)
            print(f"{path.stem:24s}" + "".join(f"{v:11.3f}" for v in vals.values())
                  + f" {times[-1]:6.2f}s")
            if args.sheet:
                size = (256, 256)
                if path not in rows:
                    rows[path] = [cv2.resize((img * 255).astype(np.uint8), size,
                                             interpolation=cv2.INTER_AREA),
                                  pal[cv2.resize(truth, size, interpolation=cv2.INTER_NEAREST)]]
                rows[path].append(pal[cv2.resize(parsed, size, interpolation=cv2.INTER_NEAREST)])
        print(f"{'mean':24s}" + "".join(f"{np.mean(v):11.3f}" for v in scores.values())
              + f" {np.median(times):6.2f}s median")
        print(f"{'min':24s}" + "".join(f"{np.min(v):11.3f}" for v in scores.values()))
        for part, target in TARGETS.items():
            ok = np.mean(scores[part]) >= target
            print(f"  {part} IoU mean {np.mean(scores[part]):.3f} (target ≥ {target}): "
                  f"{'ok' if ok else 'MISSED'}")
    if args.sheet and rows:
        cv2.imwrite(args.sheet, cv2.cvtColor(np.vstack([np.hstack(r) for r in rows.values()]), cv2.COLOR_RGB2BGR))
        print(f"sheet: {args.sheet}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
