"""Known-answer geometry benchmark of ``pvgcl.edit.deform`` and ``render(scale=2)`` (issue 10).

Deform
------
Each portrait of ``../shared/data/portraits`` is warped by known smooth
displacements (analytic, placed on the YuNet face: the optional shared model,
else a centred face prior) to give the *target photo*:

- ``smile``: the mouth corners lifted by 3.5 % of the face width (Gaussian
  bumps, σ = 12 % of the face width), moved outwards by 1 %;
- ``eyes``: each eye widened vertically by 15 % (a stretch about the eye centre
  under a Gaussian window, σ = 9 %);
- ``brows``: the brows raised by 2.5 % of the face width (σ = 12 %);
- ``tilt``: a 3° head tilt about the face centre, faded out by a Gaussian
  window (σ = 70 % of the face width).

The original is vectorized; the handles are the displacement sampled on a
grid over the image (spacing 1/8 of the face width) plus the feature points
and two rings of 8 points around each (~150–400 handles in all); then three results are compared with the target photo
(mean FLIP at the default 67 ppd: pvgcl's FLIP, or flip-evaluator with ``--oracle``):

- ``deform``: ``pvgcl.edit.deform(pvg, handles)`` rendered;
- ``curves only``: the deformed curves with the original regions and fields
  (what moving the vertices alone gives);
- ``raster``: the original render warped by the same handles' displacement
  with ``cv2.remap`` (the raster peer);
- and ``none``: the unwarped photo (how large the edit is).

Acceptance: deform ≤ 1.5 % and ≥ 4× below curves-only.  The time of
``deform`` at 1024² is reported next to its peers in the same process: one
``cv2.remap`` of the photo (bicubic) and one cold render of the same PVG.

Scale
-----
Each 1024² portrait is downsampled to 512² (area average), vectorized and
rendered at ``scale=2``; FLIP against the 1024² original next to a Lanczos
upscale's (``cv2.INTER_LANCZOS4``) and bicubic's.

Sheets (face crops: target | deform | curves only | raster, then a zoom on
the mouth) go to ``--out`` (default ``bench_out/deform``).

Run from the repository root::

    python bench/deform.py [--data ../shared/data] [--out bench_out/deform] [--limit N]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import pvgcl  # noqa: E402
from pvgcl.edit import deform  # noqa: E402
from pvgcl.edit.displacement import handle_displacement  # noqa: E402
from pvgcl.edit.geometry import remap_pvg  # noqa: E402
from pvgcl.io.images import read_image, write_image  # noqa: E402
from pvgcl.regrid import Remap  # noqa: E402
from pvgcl.vectorization import Vectorizer  # noqa: E402

DEFAULT_DATA = ROOT.parent / "shared" / "data"
EDITS = ("smile", "eyes", "brows", "tilt")
#: FLIP by flip-evaluator (``--oracle``) rather than pvgcl's.
ORACLE = False
#: Handles: a grid over the face (spacing GRID_STEP × face width) plus rings
#: of RING_POINTS at RING_RADII × face width around each feature point.
GRID_STEP = 1 / 8
RING_RADII = (0.05, 0.1)
RING_POINTS = 8


def flip_mean(ref, test, oracle=False) -> float:
    """Mean FLIP (default 67 ppd) of ``test`` clamped to [0, 1]: pvgcl's OpenCL FLIP, which
    ``bench/metrics.py`` checks against flip-evaluator (99.9th pct |Δ| ≤ 1.5e-6), or
    flip-evaluator itself with ``oracle`` (``--oracle``, ~10× slower)."""
    from pvgcl.metrics import DEFAULT_PPD, flip
    ref, test = np.clip(ref, 0, 1), np.clip(test, 0, 1)
    if oracle or ORACLE:
        from pvgcl.benchmark.peers import flip_evaluator_map
        return flip_evaluator_map(ref, test, DEFAULT_PPD)[1]
    return float(flip(ref, test)[1])


# ------------------------------------------------------------ the known warps
def face_of(image, data: Path):
    """Face box (x, y, w, h) and 5 points (eyes, nose, mouth corners; image left first)."""
    model = data.parent / "models" / "face_detection_yunet_2026may.onnx"
    h, w = image.shape[:2]
    if model.is_file():
        from pvgcl.vectorization.parsing import detect_face
        face = detect_face(image, model)
        if face is not None:
            pts = np.asarray(face["landmarks"], np.float64)
            return np.asarray(face["box"], np.float64), pts
    fw = 0.45 * w
    box = np.array([w / 2 - fw / 2, 0.22 * h, fw, 1.25 * fw])
    cx, ey = w / 2, 0.45 * h
    pts = np.array([[cx - 0.2 * fw, ey], [cx + 0.2 * fw, ey], [cx, ey + 0.25 * fw],
                    [cx - 0.17 * fw, ey + 0.5 * fw], [cx + 0.17 * fw, ey + 0.5 * fw]])
    return box, pts


def _bump(p, centre, sigma):
    return np.exp(-0.5 * ((p[..., 0] - centre[0]) ** 2 + (p[..., 1] - centre[1]) ** 2) / sigma ** 2)


def known_displacement(edit, box, pts):
    """The edit's forward displacement D(p) as a function of (..., 2) points, and its features."""
    fw = box[2]
    eye_l, eye_r, nose, mouth_l, mouth_r = pts
    if edit == "smile":
        features = [mouth_l, mouth_r]
        moves = [(-0.01 * fw, -0.035 * fw), (0.01 * fw, -0.035 * fw)]

        def disp(p):
            return sum(_bump(p, c, 0.12 * fw)[..., None] * np.asarray(m) for c, m in zip(features, moves))
    elif edit == "eyes":
        features = [eye_l, eye_r]

        def disp(p):
            out = np.zeros(p.shape)
            for c in features:
                out[..., 1] += 0.15 * (p[..., 1] - c[1]) * _bump(p, c, 0.09 * fw)
            return out
    elif edit == "brows":
        features = [eye_l - (0, 0.22 * fw), eye_r - (0, 0.22 * fw)]

        def disp(p):
            return sum(_bump(p, c, 0.12 * fw)[..., None] * np.array([0.0, -0.025 * fw])
                       for c in features)
    else:
        centre = np.array([box[0] + box[2] / 2, box[1] + box[3] / 2])
        features = [centre]
        a = np.deg2rad(3.0)
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])

        def disp(p):
            rel = p - centre
            return (rel @ rot.T - rel) * _bump(p, centre, 0.7 * fw)[..., None]
    return disp, features


def warp_photo(image, disp):
    """The target photo: the photo moved by the forward displacement (dense inverse by fixed point)."""
    h, w = image.shape[:2]
    q = np.stack(np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64)), -1)
    p = q.copy()
    # a contraction (|∇D| ≤ 0.2 here): 12 steps leave < 1e-6 px
    for _ in range(12):
        p = q - disp(p)
    return cv2.remap(image.astype(np.float32), p[..., 0].astype(np.float32),
                     p[..., 1].astype(np.float32), cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)


def handles_for(disp, features, box, shape):
    """The displacement sampled on a grid over the face plus at the feature points."""
    h, w = shape
    fw = box[2]
    step = GRID_STEP * fw
    # a grid over the whole image, through the face centre (far from the face
    # the samples are ~0: pins)
    cx, cy = box[0] + box[2] / 2, box[1] + box[3] / 2
    xs = np.concatenate([np.arange(cx, -1, -step)[::-1], np.arange(cx + step, w, step)])
    ys = np.concatenate([np.arange(cy, -1, -step)[::-1], np.arange(cy + step, h, step)])
    grid = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    # rings around each feature, where the displacement varies fastest
    angles = np.linspace(0, 2 * np.pi, RING_POINTS, endpoint=False)
    circle = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    rings = [np.asarray(f) + r * fw * circle for f in features for r in RING_RADII]
    src = np.vstack([grid, np.asarray(features, np.float64), *rings])
    dst = src + disp(src)
    inside = np.all((src >= 0) & (src <= (w - 1, h - 1)) & (dst >= 0) & (dst <= (w - 1, h - 1)),
                    axis=1)
    return src[inside], dst[inside]


def curves_only(original, deformed):
    """The deformed curves over the original regions and fields."""
    out = remap_pvg(original, np.copy, None)          # an exact copy
    for c in out.curves:
        out.remove_curve(c)
    for c in deformed.curves:
        out.add_curve(c.points, c.left, c.right, label=c.label, in_mask=c.in_mask,
                      side_labels=c.side_labels)
    return out


# --------------------------------------------------------------------- runs
def crop_box(box, shape, grow=1.3):
    h, w = shape
    cx, cy = box[0] + box[2] / 2, box[1] + box[3] / 2
    half = grow * max(box[2], box[3]) / 2
    return (int(max(0, cy - half)), int(min(h, cy + half)), int(max(0, cx - half)),
            int(min(w, cx + half)))


def deform_rows(vec, data, out_dir, limit, timing):
    rows = []
    paths = sorted((data / "portraits").glob("*"))[:limit]
    for path in paths:
        photo = read_image(path).astype(np.float32)
        box, pts = face_of(photo, data)
        pvg = vec.run(photo)
        base_render = pvgcl.render(pvg)
        sheet = []
        for edit in EDITS:
            disp, features = known_displacement(edit, box, pts)
            target = warp_photo(photo, disp)
            src, dst = handles_for(disp, features, box, photo.shape[:2])
            t = time.perf_counter()
            moved = deform(pvg, src, dst)
            t_deform = time.perf_counter() - t
            ours = pvgcl.render(moved)
            loose = pvgcl.render(curves_only(pvg, moved))
            field = handle_displacement(pvg.shape, src, dst)
            raster = Remap(*field.inverse_maps()).smooth(base_render)
            row = {"portrait": path.name, "edit": edit, "size": f"{pvg.width}×{pvg.height}",
                   "handles": len(src), "deform": flip_mean(target, ours),
                   "curves_only": flip_mean(target, loose), "raster": flip_mean(target, raster),
                   "none": flip_mean(target, photo), "seconds": t_deform}
            rows.append(row)
            print(f"{path.name:22s} {edit:6s} {row['size']:>9s} K={len(src):3d}  deform "
                  f"{100 * row['deform']:.2f} %  curves-only {100 * row['curves_only']:.2f} %  "
                  f"raster {100 * row['raster']:.2f} %  unwarped {100 * row['none']:.2f} %  "
                  f"({t_deform:.2f} s)", flush=True)
            sheet.append((edit, target, ours, loose, raster))
            if pvg.shape == (1024, 1024):
                timing.append(_timed_peers(pvg, src, dst, photo, t_deform))
        _write_sheet(out_dir / f"{path.stem}.png", sheet, box, pts, photo.shape[:2])
    return rows


def _timed_peers(pvg, src, dst, photo, t_deform):
    field = handle_displacement(pvg.shape, src, dst)
    maps = field.inverse_maps()
    t = time.perf_counter()
    cv2.remap(photo, *maps, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)
    t_remap = time.perf_counter() - t
    t = time.perf_counter()
    pvgcl.render(pvg)
    t_render = time.perf_counter() - t
    return t_deform, t_remap, t_render


def _write_sheet(path, sheet, box, pts, shape):
    y0, y1, x0, x1 = crop_box(box, shape)
    mouth = 0.5 * (pts[3] + pts[4])
    r = int(0.3 * box[2])
    my0, my1 = int(max(0, mouth[1] - r)), int(min(shape[0], mouth[1] + r))
    mx0, mx1 = int(max(0, mouth[0] - 1.3 * r)), int(min(shape[1], mouth[0] + 1.3 * r))
    lines = []
    for edit, *images in sheet:
        face = [cv2.resize(im[y0:y1, x0:x1], (384, 384), interpolation=cv2.INTER_AREA)
                for im in images]
        lines.append(np.hstack(face))
        if edit == "smile":
            zoom = [cv2.resize(im[my0:my1, mx0:mx1], (384, 384 * (my1 - my0) // max(mx1 - mx0, 1)),
                               interpolation=cv2.INTER_CUBIC) for im in images]
            lines.append(np.hstack(zoom))
    write_image(path, np.clip(np.vstack(lines), 0, 1))


def scale_rows(vec, data, out_dir, limit):
    rows = []
    for path in sorted((data / "portraits").glob("*"))[:limit]:
        photo = read_image(path).astype(np.float32)
        if photo.shape[:2] != (1024, 1024):
            continue
        small = cv2.resize(photo, (512, 512), interpolation=cv2.INTER_AREA)
        pvg = vec.run(small)
        t = time.perf_counter()
        ours = pvgcl.render(pvg, scale=2)
        seconds = time.perf_counter() - t
        lanczos = np.clip(cv2.resize(small, (1024, 1024), interpolation=cv2.INTER_LANCZOS4), 0, 1)
        cubic = np.clip(cv2.resize(small, (1024, 1024), interpolation=cv2.INTER_CUBIC), 0, 1)
        row = {"portrait": path.name, "pvgcl": flip_mean(photo, ours),
               "lanczos": flip_mean(photo, lanczos), "bicubic": flip_mean(photo, cubic),
               "seconds": seconds}
        rows.append(row)
        print(f"{path.name:22s} 2× render {100 * row['pvgcl']:.2f} %  Lanczos "
              f"{100 * row['lanczos']:.2f} %  bicubic {100 * row['bicubic']:.2f} %  "
              f"(render {seconds:.2f} s)", flush=True)
        y0, y1, x0, x1 = 300, 700, 250, 750
        write_image(out_dir / f"scale2_{path.stem}.png",
                    np.hstack([photo[y0:y1, x0:x1], lanczos[y0:y1, x0:x1], ours[y0:y1, x0:x1]]))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--out", type=Path, default=ROOT / "bench_out" / "deform")
    parser.add_argument("--limit", type=int, default=None, help="first N portraits only")
    parser.add_argument("--skip-scale", action="store_true")
    parser.add_argument("--skip-deform", action="store_true")
    parser.add_argument("--oracle", action="store_true",
                        help="FLIP by flip-evaluator instead of pvgcl's (slower)")
    args = parser.parse_args(argv)
    global ORACLE
    ORACLE = args.oracle
    if not (args.data / "portraits").is_dir():
        sys.exit(f"no portraits under {args.data}")
    args.out.mkdir(parents=True, exist_ok=True)
    vec = Vectorizer()
    print(f"device: {vec.ctx.name}; machine load average {os.getloadavg()[0]:.1f}")
    if not args.skip_deform:
        timing = []
        rows = deform_rows(vec, args.data, args.out, args.limit, timing)
        worst = max(r["deform"] for r in rows)
        ratio = min(r["curves_only"] / max(r["deform"], 1e-9) for r in rows)
        print(f"\ndeform FLIP: median {100 * statistics.median(r['deform'] for r in rows):.2f} %, "
              f"worst {100 * worst:.2f} % (target ≤ 1.5 %); curves-only / deform: worst "
              f"{ratio:.1f}× (target ≥ 4×); raster median "
              f"{100 * statistics.median(r['raster'] for r in rows):.2f} %")
        if timing:
            t = np.array(timing)
            print(f"1024² deform: median {np.median(t[:, 0]):.2f} s, max {t[:, 0].max():.2f} s "
                  f"(target ≤ 1 s); same run: one bicubic cv2.remap of the photo "
                  f"{1000 * np.median(t[:, 1]):.0f} ms, one cold render "
                  f"{1000 * np.median(t[:, 2]):.0f} ms; deform / render "
                  f"{np.median(t[:, 0] / t[:, 2]):.1f}×")
    if not args.skip_scale:
        rows = scale_rows(vec, args.data, args.out, args.limit)
        if rows:
            worse = [r["portrait"] for r in rows if r["pvgcl"] > r["lanczos"]]
            print(f"\n2× render of the 512² vectorization vs the 1024² original: median "
                  f"{100 * statistics.median(r['pvgcl'] for r in rows):.2f} % vs Lanczos "
                  f"{100 * statistics.median(r['lanczos'] for r in rows):.2f} %; "
                  f"ratio worst {max(r['pvgcl'] / r['lanczos'] for r in rows):.3f} "
                  f"(target ≤ 1); worse than Lanczos: {worse or 'none'}")
    print(f"sheets in {args.out}; machine load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
