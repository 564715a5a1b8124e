"""Table 2's colour-transfer columns on the shared CelebA-HQ portraits.

Every portrait of ``../shared/data/portraits`` that has a label map in
``../shared/data/parsing`` is vectorized (with that label map, the paper's
setting, or with ``--parser builtin`` the built-in parser) and paired with
the next one (cyclically; ``--offset K``: the K-th next, other pairs of the
same portraits) as the colour reference.  Methods:

- ``raster OMT``  the paper's baseline: exact OMT (POT ``ot.emd``, CIE Lab,
  squared distance) between the pixels of the photo and of the reference
  (200 000 sampled with a fixed seed, reduced to ≤ 256 weighted Lab cells),
  applied to every pixel by the same smooth barycentric map as
  :func:`pvgcl.transfer_colors`;
- ``hist match``  per-channel histogram matching of the photos
  (:func:`pvgcl.metrics.match_histograms`, MATLAB's ``imhistmatch``; it is
  also ``M(I, R)`` inside IS-FLIP-ct, so its FLIP term there is 0);
- ``transfer``    :func:`pvgcl.transfer_colors` on the PVGs (default parts:
  all but the background), rendered;
- ``transfer face`` the same on the face's parts only (skin, eyes, brows,
  lips: ``FACE_PARTS``), so that, like the face-region raster methods, it
  changes the face and nothing else.

Scores on the face region of the input's label map (skin, nose, eyes,
brows, mouth, lips): IS-FLIP-ct(I, J, R) (Eq. 10), FLIP(M(I, R), J) (its
FLIP term, Table 2's FLIP column: raster 13.00 %, hierarchical PVG 12.99 %)
and FLIP(I, J), mean and variance over the pairs; the ratio of each
transfer's IS-FLIP-ct to raster OMT's (paper: 5.25 / 6.02 = 0.87, target
≤ 0.87).  Two readings of "on the
face region": ``image`` — the raster methods and IS-FLIP-ct's ``M(I, R)``
work on the whole images, the means are taken on the face; ``face`` — they
work on the face regions (I's face onto R's face), as when only faces are
compared (the paper: "we calculate IS-FLIP and FLIP for the facial
regions, since the existing intrinsic image decomposition can only process
the face regions": the methods transfer faces), and ``transfer face`` is
the like-for-like transfer; ``parts`` — as ``face``, but the raster
methods also map the hair, ears, neck and cloth each onto the reference's
same part (:data:`RASTER_PARTS`), as the default ``transfer`` moves them:
its like-for-like peer.  The highlight and shadow images of IS-FLIP
depend on whole-image statistics (the mean of I_min, the clusters), so
recolouring the hair changes the face's δE_i too.  Also the time of
``transfer_colors`` given both PVGs (median of 5, per pair, with the
portrait's size) and, in the same run, of the raster OMT.  ``--sheet``
writes one row per pair: photo | reference | raster OMT (image) | raster
OMT (face) | hist match (face) | transfer | transfer face, full images, then
face crops at full resolution of the photo and the five results.

Run from the repository root::

    python bench/colour_transfer.py [--data ../shared/data] [--parser given|builtin]
                                    [--offset 1] [--sheet sheet.png]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import pvgcl  # noqa: E402
from pvgcl.edit.transfer import (FACE_PARTS, lab_to_rgb, omt_displacements,  # noqa: E402
                                 quantise, rgb_to_lab, smooth_map, transfer_colors)
from pvgcl.io.images import read_image, read_label_map  # noqa: E402
from pvgcl.labels import CLOTH, HAIR, L_EAR, NECK, R_EAR  # noqa: E402
from pvgcl.metrics import flip, is_flip_ct, match_histograms  # noqa: E402
from pvgcl.metrics.cli import face_mask  # noqa: E402

PAPER_RATIO = 0.87
#: Pixels mapped at a time by the raster OMT (bounds the N × clusters matrix),
#: and the pixels sampled (fixed seed) for its distributions.
CHUNK = 1 << 16
SAMPLES = 200_000
#: Weighted Lab cells of the raster OMT's distributions: 256, its better
#: setting here (with 128 its IS-FLIP-ct is 12-15 % higher).
RASTER_CLUSTERS = 256
#: The ``parts`` reading's raster methods map each of these label groups of
#: the photo onto the same group of the reference (and the face onto the
#: face), as :func:`pvgcl.transfer_colors` moves hair, ears, neck and cloth
#: by maps of their own; a group with fewer pixels than
#: :data:`MIN_PART_PIXELS` on either side is left as it is.
RASTER_PARTS = {"hair": (HAIR,), "ears": (L_EAR, R_EAR), "neck": (NECK,), "cloth": (CLOTH,)}
MIN_PART_PIXELS = 256
#: Side of each panel of the sheet.
PANEL = 256


def _sample(lab, rng):
    pick = rng.choice(len(lab), size=min(len(lab), SAMPLES), replace=False)
    return quantise(lab[pick], np.ones(len(pick)), RASTER_CLUSTERS)


def raster_omt(image, reference, mask=None, reference_mask=None) -> np.ndarray:
    """OMT colour transfer of the pixels (the paper's raster baseline): of
    the whole images, or of ``mask``'s pixels onto ``reference_mask``'s."""
    rng = np.random.default_rng(0)
    lab = rgb_to_lab(image)
    src_lab = lab.reshape(-1, 3) if mask is None else lab[mask]
    ref_lab = rgb_to_lab(reference)
    ref_lab = ref_lab.reshape(-1, 3) if reference_mask is None else ref_lab[reference_mask]
    src, src_w = _sample(src_lab, rng)
    dst, dst_w = _sample(ref_lab, rng)
    colour_map = smooth_map(src, omt_displacements(src, src_w, dst, dst_w), src_w)
    out = np.empty_like(src_lab)
    for start in range(0, len(src_lab), CHUNK):
        out[start:start + CHUNK] = colour_map(src_lab[start:start + CHUNK])
    result = image.astype(np.float32).copy()
    if mask is None:
        return lab_to_rgb(out).reshape(image.shape).astype(np.float32)
    result[mask] = lab_to_rgb(out)
    return result


def face_histogram_match(image, reference, mask, reference_mask) -> np.ndarray:
    """``M(I, R)`` of the face region onto the reference's face region."""
    out = image.astype(np.float32).copy()
    out[mask] = match_histograms(image[mask][None], reference[reference_mask][None])[0]
    return out


def part_by_part(method, image, reference, mask, reference_mask, labels, reference_labels):
    """``method`` (one of the two above) on the face onto the reference's
    face, then on each group of :data:`RASTER_PARTS` onto the same group."""
    out = method(image, reference, mask, reference_mask)
    for ids in RASTER_PARTS.values():
        part, reference_part = np.isin(labels, ids), np.isin(reference_labels, ids)
        if part.sum() >= MIN_PART_PIXELS and reference_part.sum() >= MIN_PART_PIXELS:
            out[part] = method(image, reference, part, reference_part)[part]
    return out


def pairs_of(data: Path):
    maps = sorted((data / "parsing").glob("*.png"))
    items = []
    for path in maps:
        name = path.stem.rsplit("_", 1)[0]
        photo = next(iter(sorted((data / "portraits").glob(name + ".*"))), None)
        if photo is not None:
            items.append((name, photo, path))
    return items


def face_crop(image, mask) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    cy, cx = int(ys.mean()), int(xs.mean())
    half = PANEL // 2
    h, w = image.shape[:2]
    y0, x0 = np.clip(cy - half, 0, h - PANEL), np.clip(cx - half, 0, w - PANEL)
    return image[y0:y0 + PANEL, x0:x0 + PANEL]


def to_u8(image) -> np.ndarray:
    return (np.clip(image, 0, 1) * 255 + 0.5).astype(np.uint8)


def run_methods(img, ref, mask, ref_mask, labels, ref_labels, pvg, ref_pvg, ctx):
    """Every method's result for one pair, by reading of the face region;
    the median time of ``transfer_colors`` (of 5) and of the raster OMT."""
    times = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # parts absent from one side are skipped
        for _ in range(5):
            t0 = time.perf_counter()
            edited = transfer_colors(pvg, ref_pvg, device=ctx)
            times.append(time.perf_counter() - t0)
        face_only = transfer_colors(pvg, ref_pvg, parts=FACE_PARTS, device=ctx)
    transferred = np.clip(pvgcl.render(edited, device=ctx), 0, 1)
    face_transferred = np.clip(pvgcl.render(face_only, device=ctx), 0, 1)
    t0 = time.perf_counter()
    omt = raster_omt(img, ref)
    raster_seconds = time.perf_counter() - t0
    results = {
        "image": {"raster OMT": omt, "hist match": match_histograms(img, ref),
                  "transfer": transferred, "transfer face": face_transferred},
        "face": {"raster OMT": raster_omt(img, ref, mask, ref_mask),
                 "hist match": face_histogram_match(img, ref, mask, ref_mask),
                 "transfer": transferred, "transfer face": face_transferred}}
    by_part = (img, ref, mask, ref_mask, labels, ref_labels)
    results["parts"] = {"raster OMT": part_by_part(raster_omt, *by_part),
                        "hist match": part_by_part(face_histogram_match, *by_part),
                        "transfer": transferred, "transfer face": face_transferred}
    return results, statistics.median(times), raster_seconds


def scores_of(img, result, ref, mask, ref_mask, matched, ctx) -> tuple:
    """IS-FLIP-ct, FLIP(M(I, R), J) and FLIP(I, J) of one result on the face;
    ``ref_mask`` given: M(I, R) maps the face onto the reference's face;
    ``matched`` is that M(I, R) (the reading's histogram-matching result)."""
    ct = is_flip_ct(img, result, ref, mask=mask, device=ctx, reference_mask=ref_mask)[1]
    return ct, flip(matched, result, mask=mask, device=ctx)[1], flip(img, result, mask=mask,
                                                                       device=ctx)[1]


def report(scores, methods, regions) -> None:
    """Means, variances and each transfer / raster OMT ratio per reading."""
    print("\nmean (%) and variance over the pairs, face region:")
    for region in regions:
        for m in methods:
            line = f"  {region:6s} {m:13s}"
            for key, name in (("isflip_ct", "IS-FLIP-ct"), ("flip_ct", "FLIP(M,J)"),
                              ("flip", "FLIP(I,J)")):
                v = np.array(scores[region, m][key])
                line += f"  {name} {100 * v.mean():5.2f} % (var {v.var():.2e})"
            print(line)
        for m in ("transfer", "transfer face"):
            ratio = (np.mean(scores[region, m]["isflip_ct"])
                     / np.mean(scores[region, "raster OMT"]["isflip_ct"]))
            print(f"  {region}: {m} / raster OMT IS-FLIP-ct {ratio:.3f} (paper {PAPER_RATIO}, "
                  f"target ≤ {PAPER_RATIO}): {'ok' if ratio <= PAPER_RATIO else 'MISSED'}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--parser", choices=("given", "builtin"), default="given",
                    help="label the curves with the shared label maps (default) or the "
                         "built-in parser (the face mask of the scores is always the map's)")
    ap.add_argument("--offset", type=int, default=1,
                    help="the reference of portrait i is portrait i + OFFSET (cyclically)")
    ap.add_argument("--sheet", default=None, help="write the image sheet here (PNG)")
    args = ap.parse_args(argv)
    items = pairs_of(Path(args.data))
    if len(items) < 2:
        print(f"need at least 2 portraits with label maps under {args.data}")
        return 1
    if args.offset % len(items) == 0:
        print(f"--offset {args.offset} pairs each portrait with itself ({len(items)} portraits)")
        return 1
    vec = pvgcl.Vectorizer()
    print(f"device: {vec.ctx.name}; parser: {args.parser}; machine shared and loaded")
    photos, pvgs, masks, label_maps = [], [], [], []
    for name, photo, labels in items:
        img = read_image(photo)
        pvg = vec.run(img, parsing=labels if args.parser == "given" else None)
        photos.append(img)
        pvgs.append(pvg)
        label_maps.append(read_label_map(labels, img.shape[:2]))
        masks.append(face_mask(label_maps[-1]))
    methods = ("raster OMT", "hist match", "transfer", "transfer face")
    regions = ("image", "face", "parts")
    scores = {(r, m): {"isflip_ct": [], "flip_ct": [], "flip": []}
              for r in regions for m in methods}
    t_transfer, t_raster, rows = [], [], []
    print("IS-FLIP-ct and FLIP (%) on the face; 'image': M(I, R) and the raster methods on the "
          "whole images, 'face': on the face regions, 'parts': face onto face and hair, ears, neck, "
          "cloth each onto its own")
    for i, (name, _, _) in enumerate(items):
        j = (i + args.offset) % len(items)
        img, ref, mask, ref_mask = photos[i], photos[j], masks[i], masks[j]
        results, seconds, raster_seconds = run_methods(img, ref, mask, ref_mask, label_maps[i],
                                                       label_maps[j], pvgs[i], pvgs[j], vec.ctx)
        transferred = results["image"]["transfer"]
        t_transfer.append(seconds)
        t_raster.append(raster_seconds)
        print(f"{name} <- {items[j][0]} ({img.shape[1]}²): transfer {t_transfer[-1]:.3f} s, "
              f"raster OMT {t_raster[-1]:.2f} s")
        for region in regions:
            line = f"    {region:6s}"
            for m in methods:
                # M(I, R) is the whole image's or the face's (the scores' region)
                reading = "image" if region == "image" else "face"
                ct, fct, fl = scores_of(img, results[region][m], ref, mask,
                                        ref_mask if reading == "face" else None,
                                        results[reading]["hist match"], vec.ctx)
                for key, v in (("isflip_ct", ct), ("flip_ct", fct), ("flip", fl)):
                    scores[region, m][key].append(v)
                line += f"  {m}: ct {100 * ct:5.2f} Fct {100 * fct:5.2f} F {100 * fl:5.2f}"
            print(line)
        if args.sheet:
            shown = [results["image"]["raster OMT"], results["face"]["raster OMT"],
                     results["face"]["hist match"], transferred, results["face"]["transfer face"]]
            small = [cv2.resize(to_u8(p), (PANEL, PANEL), interpolation=cv2.INTER_AREA)
                     for p in [img, ref] + shown]
            crops = [to_u8(face_crop(p, mask)) for p in [img] + shown]
            rows.append(np.hstack(small + crops))
    report(scores, methods, regions)
    print(f"transfer_colors given both PVGs: median {statistics.median(t_transfer):.3f} s, "
          f"max {max(t_transfer):.3f} s; raster OMT (whole image) median "
          f"{statistics.median(t_raster):.2f} s (same run)")
    if args.sheet and rows:
        width = max(r.shape[1] for r in rows)
        sheet = np.vstack([np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0))) for r in rows])
        cv2.imwrite(args.sheet, cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
        print(f"sheet: {args.sheet} (photo | reference | raster OMT image | raster OMT face | "
              f"hist match face | transfer | transfer face, then face crops of the photo and "
              f"the five results)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
