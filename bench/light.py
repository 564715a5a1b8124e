"""Known-answer light benchmark (issue #8) and sheets of real-light edits.

Cases: on every portrait of ``../shared/data/portraits``, a smooth synthetic
light is put on the face: a white additive Gaussian highlight
``I + a·G`` or a multiplicative shadow ``I·(1 − s·G)``, ``G`` a Gaussian of
σ = a share of the eye distance, centred at a place given in eye-distance
units from the eyes' midpoint (forehead, cheeks, sides of the face).  The
face is located with the YuNet detector of ``../shared/models`` through
``cv2.FaceDetectorYN`` (or, without it, from the skin of the coarse parse).

For each case the photo with the light is vectorized, the regions of the
light's kind whose light reaches the centre (``pvg.regions_at``) are taken,
and they are edited: removed (×0), ×0.5, ×2 and moved by a known offset.
Each edit's render is compared (FLIP, on the face box) with the photo relit
exactly (the synthetic light scaled, or moved) and so is doing nothing (the
unedited render).  Reported: the share of cases where a region was found
(by kind, by σ and by place; a miss is told apart as ``cut``, a light of
the kind fitted at the centre but left out by the cap of regions, or
``missed``, none fitted there at all),
mean FLIP per edit for both, and the reduction
``1 − FLIP(edit) / FLIP(nothing)``; the acceptance figure is that
reduction averaged over removal and ×2.

``--oracle`` also reports a reference: what a fit of the photo near the
light does when it is told the light's centre and σ exactly, only its
strength fitted (least squares of the luma against the Gaussian and a
constant on the skin within :data:`ORACLE_REACH` σ, clipped pixels left
out), and exactly that Gaussian removed or doubled.  The photo's own light
and features under the synthetic one bias the strength, as they bias an
extraction.  For highlights a second oracle uses the colour cue too:
white light adds to a pixel's mean and leaves its chroma ``|I − mean(I)|``
as it is, while shading scales both, so the mean is fitted as the Gaussian
plus a multiple of the chroma plus a constant (robustly, iteratively
reweighted); shadows darken as shading does and have no such cue.

``--sheets DIR`` also writes, per portrait (without synthetic light), a
sheet at face scale: the photo, the unedited render, all hPR ×0 / ×0.5 /
×2, all sPR ×0 / ×2, the strongest highlight moved, a new soft highlight
added (default parameters).

Run from the repository root::

    python bench/light.py [--size 512] [--cases 6] [--sheets bench_out/light]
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

import pvgcl  # noqa: E402
from pvgcl.io.images import read_image  # noqa: E402
from pvgcl.metrics import flip  # noqa: E402
from pvgcl.vectorization import Vectorizer  # noqa: E402
from pvgcl.vectorization.pipeline import SKIN_THRESHOLD  # noqa: E402
from pvgcl.vectorization.regions import CLIP_LEVEL, add_regions, extract_regions  # noqa: E402
from pvgcl.vectorization.skin_light import LUMA  # noqa: E402

DATA = ROOT.parent / "shared" / "data"
MODEL = ROOT.parent / "shared" / "models" / "face_detection_yunet_2026may.onnx"
#: Places of the synthetic lights, (along the eye line, down from it) in eye distances.
HIGHLIGHT_PLACES = {"forehead": (0.0, -0.65), "left cheek": (-0.5, 0.6),
                    "right cheek": (0.5, 0.6), "nose": (0.0, 0.45)}
SHADOW_PLACES = {"left side": (-0.75, 0.75), "right side": (0.75, 0.75),
                 "forehead": (0.0, -0.6), "chin": (0.0, 1.45)}
#: σ of the lights in eye distances; highlight amplitudes; shadow darkenings.
SIZES = (0.2, 0.3, 0.45)
AMPLITUDES = (0.08, 0.15)
DARKENINGS = (0.2, 0.35)
#: The move, in eye distances along the eye line (towards the face's middle).
MOVE = 0.35
EDITS = ("remove", "half", "double", "move")
#: The oracle's fit window, in σ of the light (clipped pixels, as the
#: extraction's CLIP_LEVEL says, left out).
ORACLE_REACH = 3.0
#: The oracle's fits: rounds of reweighting, and the weights' knee in robust
#: standard deviations of the residual.
ORACLE_ROUNDS = 5
ORACLE_HUBER = 1.5
FACTORS = {"remove": 0.0, "half": 0.5, "double": 2.0}


# ------------------------------------------------------------------- faces
class Face:
    """Eye midpoint, eye-line unit vector, eye distance and face box (x0, y0, x1, y1)."""

    def __init__(self, centre, axis, eye_distance, box):
        self.centre, self.axis, self.d, self.box = centre, axis, eye_distance, box

    def point(self, u, v):
        """Image point ``u`` eye distances along the eye line, ``v`` down from it."""
        down = np.array([-self.axis[1], self.axis[0]])
        return self.centre + self.d * (u * self.axis + v * down)

    def crop(self, image):
        x0, y0, x1, y1 = self.box
        return image[y0:y1, x0:x1]


def find_face(image, detector=None):
    """The largest face: YuNet when a detector is given, else the coarse skin."""
    h, w = image.shape[:2]
    if detector is not None:
        detector.setInputSize((w, h))
        bgr = cv2.cvtColor((np.clip(image, 0, 1) * 255).astype(np.uint8), cv2.COLOR_RGB2BGR)
        _, faces = detector.detect(bgr)
        if faces is not None and len(faces):
            f = faces[np.argmax(faces[:, 2] * faces[:, 3])]
            right, left = f[4:6], f[6:8]        # the subject's right eye is on the image's left
            axis = (left - right) / max(np.linalg.norm(left - right), 1e-6)
            d = float(np.linalg.norm(left - right))
            return Face((left + right) / 2, axis, d, _box(f[0], f[1], f[2], f[3], w, h))
    from pvgcl.vectorization.parsing import coarse_parse
    skin = coarse_parse(image) == 1
    ys, xs = np.nonzero(skin)
    if len(xs) == 0:
        ys, xs = np.mgrid[0:h, 0:w].reshape(2, -1)
    bw, bh = np.ptp(xs) + 1, np.ptp(ys) + 1
    d = 0.4 * bw
    centre = np.array([xs.mean(), ys.min() + 0.4 * bh])
    return Face(centre, np.array([1.0, 0.0]), d, _box(xs.min(), ys.min(), bw, bh, w, h))


def _box(x, y, bw, bh, w, h, grow=1.3):
    cx, cy, half = x + bw / 2, y + bh / 2, grow * max(bw, bh) / 2
    return (int(max(0, cx - half)), int(max(0, cy - half)),
            int(min(w, cx + half)), int(min(h, cy + half)))


# ------------------------------------------------------------------ lights
def gaussian(shape, centre, sigma):
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
    r2 = (xx - centre[0]) ** 2 + (yy - centre[1]) ** 2
    return np.exp(-r2 / (2 * sigma ** 2)).astype(np.float32)[..., None]


def lit(photo, kind, strength, g):
    """The photo with a light of ``strength`` (amplitude or darkening) of profile ``g``."""
    if kind == "highlight":
        return np.clip(photo + strength * g, 0, 1)
    return np.clip(photo * (1 - strength * g), 0, 1)


def cases(photo, face, n_per_kind, rng):
    """``n_per_kind`` highlight and shadow cases: (kind, place, σ, strength, centre, offset)."""
    out = []
    for kind, places, strengths in (("highlight", HIGHLIGHT_PLACES, AMPLITUDES),
                                    ("shadow", SHADOW_PLACES, DARKENINGS)):
        names = list(places)
        for i in range(n_per_kind):
            place = names[i % len(names)]
            sigma = SIZES[(i + rng.integers(len(SIZES))) % len(SIZES)] * face.d
            strength = strengths[rng.integers(len(strengths))]
            u, v = places[place]
            centre = face.point(u, v)
            toward = -1.0 if u > 0 else 1.0
            offset = MOVE * face.d * toward * face.axis
            out.append((kind, place, sigma, strength, centre, offset))
    return out


# -------------------------------------------------------------------- runs
def edit_render(pvg, regions, edit, offset):
    """Render a copy of ``pvg`` with ``regions`` (of ``pvg``) edited."""
    twin = pvg.copy()
    index = [i for i, r in enumerate(pvg.regions) if any(r is q for q in regions)]
    for i in index:
        region = twin.regions[i]
        if edit == "move":
            region.translate(*offset)
        else:
            region.scale_laplacian(FACTORS[edit])
    return pvgcl.render(twin)


def oracle_edits(image, skin, kind, g, centre, sigma, colour_cue=False):
    """The oracle's removal and ×2 (see the module docstring) of the light of
    profile ``g`` in ``image``, fitted on ``skin`` (bool); ``colour_cue``
    (highlights): the fit of the mean against the Gaussian and the chroma."""
    yy, xx = np.mgrid[0:image.shape[0], 0:image.shape[1]]
    near = (xx - centre[0]) ** 2 + (yy - centre[1]) ** 2 <= (ORACLE_REACH * sigma) ** 2
    window = skin & near & (np.median(image, axis=2) < CLIP_LEVEL)
    profile = g[..., 0][window]
    if colour_cue:
        pixels = image[window]
        y = pixels.mean(axis=1)
        chroma = np.linalg.norm(pixels - y[:, None], axis=1)
        design = np.stack([profile, chroma, np.ones_like(profile)], axis=1)
    else:
        y = image[window] @ LUMA
        if kind == "shadow":               # the darkening of the skin there
            profile = -profile * float(np.median(y))
        design = np.stack([profile, np.ones_like(profile)], axis=1)
    a = _robust_fit(design, y)[0] if window.sum() > design.shape[1] else 0.0
    if kind == "highlight":
        return {"remove": image - a * g, "double": image + a * g}
    kept = np.maximum(1 - a * g, 0.05)
    return {"remove": image / kept, "double": image * (1 - 2 * a * g) / kept}


def _robust_fit(design, y, rounds=ORACLE_ROUNDS):
    """Least squares of ``y`` on the columns of ``design``, reweighted
    ``rounds − 1`` times (Huber-like weights at :data:`ORACLE_HUBER` robust
    standard deviations), so a feature under the light (a brow, a nostril)
    pulls the fit less."""
    weight = np.ones_like(y)
    for _ in range(rounds):
        coef = np.linalg.lstsq(design * weight[:, None], y * weight, rcond=None)[0]
        resid = np.abs(y - design @ coef)
        spread = ORACLE_HUBER * 1.4826 * float(np.median(resid)) + 1e-9
        weight = 1.0 / np.sqrt(np.maximum(1.0, resid / spread))
    return coef


def run_case(vectorizer, photo, face, case, oracle=False):
    kind, place, sigma, strength, centre, offset = case
    g = gaussian(photo.shape[:2], centre, sigma)
    image = lit(photo, kind, strength, g)
    pvg, inter = vectorizer.run(image, return_intermediates=True)
    unedited = pvgcl.render(pvg)
    found = [r for r in pvg.regions_at(*centre) if r.kind == kind]
    miss = None if found else _why_missed(inter, kind, centre)
    moved = gaussian(photo.shape[:2], centre + offset, sigma)
    truth = {"remove": photo, "half": lit(photo, kind, 0.5 * strength, g),
             "double": lit(photo, kind, 2 * strength, g), "move": lit(photo, kind, strength, moved)}
    row = {"found": bool(found), "regions": len(found), "kind": kind, "miss": miss,
           "sigma": sigma / face.d, "place": place}
    for edit in EDITS:
        render = edit_render(pvg, found, edit, offset) if found else unedited
        row[edit] = _flip(face, truth[edit], render)
        row[edit + "_nothing"] = _flip(face, truth[edit], unedited)
    if oracle:
        skin = np.asarray(inter.skin) > SKIN_THRESHOLD
        for edit, est in oracle_edits(image, skin, kind, g, centre, sigma).items():
            row["oracle_" + edit] = _flip(face, truth[edit], np.clip(est, 0, 1))
        if kind == "highlight":
            for edit, est in oracle_edits(image, skin, kind, g, centre, sigma, True).items():
                row["colour_oracle_" + edit] = _flip(face, truth[edit], np.clip(est, 0, 1))
    return row


def _why_missed(inter, kind, centre):
    """``"cut"`` when the extraction, without its cap of regions, fits a light
    of ``kind`` reaching ``centre`` (the cap left it out), else ``"missed"``."""
    specs = extract_regions(inter.image, support=np.asarray(inter.skin) > SKIN_THRESHOLD,
                            labels=inter.labels, max_regions=1 << 20)
    probe = pvgcl.HierarchicalPVG(width=inter.image.shape[1], height=inter.image.shape[0])
    add_regions(probe, [s for s in specs if s.kind == kind])
    return "cut" if probe.regions_at(*centre) else "missed"


def _flip(face, ref, test):
    return 100.0 * flip(face.crop(ref), face.crop(test))[1]


def _reductions(rows, prefix=""):
    """``1 − FLIP(edit) / FLIP(nothing)`` of removal and ×2, means over ``rows``;
    ``prefix`` picks the oracle's edits."""
    return [1 - np.mean([r[prefix + e] for r in rows]) / np.mean([r[e + "_nothing"] for r in rows])
            for e in ("remove", "double")]


def summary(rows):
    found = np.mean([r["found"] for r in rows])
    print(f"\nregion found in {100 * found:.0f} % of {len(rows)} cases (target ≥ 90 %)")
    print(f"{'edit':8s} {'FLIP edit %':>12s} {'nothing %':>10s} {'reduction':>10s}")
    reductions = {}
    for edit in EDITS:
        e = np.mean([r[edit] for r in rows])
        n = np.mean([r[edit + "_nothing"] for r in rows])
        reductions[edit] = 1 - e / n
        print(f"{edit:8s} {e:12.3f} {n:10.3f} {100 * reductions[edit]:9.1f}%")
    both = np.mean([reductions["remove"], reductions["double"]])
    print(f"reduction averaged over removal and ×2: {100 * both:.1f} % (target ≥ 60 %)")
    for kind in ("highlight", "shadow"):
        part = [r for r in rows if r["kind"] == kind]
        if part:
            red = _reductions(part)
            print(f"  {kind}s: found {100 * np.mean([r['found'] for r in part]):.0f} %, "
                  f"reduction removal {100 * red[0]:.1f} %, ×2 {100 * red[1]:.1f} %; misses: "
                  f"{sum(r['miss'] == 'cut' for r in part)} cut by the cap, "
                  f"{sum(r['miss'] == 'missed' for r in part)} never fitted")
            for key, fmt in (("sigma", "σ={:.2f}d"), ("place", "{}")):
                shares = []
                for value in sorted({r[key] for r in part}):
                    sub = [r for r in part if r[key] == value]
                    shares.append(f"{fmt.format(value)} {100 * np.mean([r['found'] for r in sub]):.0f} %")
                print("    found by " + key + ": " + ", ".join(shares))
    if "oracle_remove" in rows[0]:
        for kind in ("highlight", "shadow"):
            red = _reductions([r for r in rows if r["kind"] == kind], "oracle_")
            print(f"  oracle (place and size given), {kind}s: reduction removal "
                  f"{100 * red[0]:.1f} %, ×2 {100 * red[1]:.1f} %")
        lit_rows = [r for r in rows if "colour_oracle_remove" in r]
        if lit_rows:
            red = _reductions(lit_rows, "colour_oracle_")
            print(f"  oracle with the colour cue, highlights: reduction removal "
                  f"{100 * red[0]:.1f} %, ×2 {100 * red[1]:.1f} %")
    return found, both


# ------------------------------------------------------------------ sheets
def sheet(vectorizer, photo, face, path):
    """Real-light edits of one portrait at face scale, labelled, as one PNG."""
    pvg = vectorizer.run(photo)
    panels = [("photo", photo), ("unedited", pvgcl.render(pvg))]
    for kind, factors in (("highlight", (0, 0.5, 2)), ("shadow", (0, 2))):
        for k in factors:
            twin = pvg.copy()
            for region in twin.regions_by(kind=kind):
                region.scale_laplacian(k)
            panels.append((f"{'hPR' if kind == 'highlight' else 'sPR'} x{k:g}", pvgcl.render(twin)))
    twin = pvg.copy()
    highlights = twin.regions_by(kind="highlight")
    if highlights:
        highlights[0].translate(*(MOVE * face.d * face.axis))
        panels.append(("hPR[0] moved", pvgcl.render(twin)))
    twin = pvg.copy()
    t = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    c, r = face.point(0.0, -0.55), 0.25 * face.d
    twin.add_region(np.c_[c[0] + 1.4 * r * np.cos(t), c[1] + r * np.sin(t)], kind="highlight")
    panels.append(("new highlight", pvgcl.render(twin)))
    tiles = []
    for label, image in panels:
        tile = (np.clip(face.crop(image), 0, 1) * 255).astype(np.uint8).copy()
        cv2.putText(tile, label, (6, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 0), 2)
        tiles.append(tile)
    cols = 5
    while len(tiles) % cols:
        tiles.append(np.zeros_like(tiles[0]))
    grid = np.concatenate([np.concatenate(tiles[i:i + cols], 1) for i in range(0, len(tiles), cols)], 0)
    cv2.imwrite(str(path), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))
    return [(r.kind, r.label, r.amplitude.round(3).tolist(), round(r.feather, 1)) for r in pvg.regions]


def load(path, size):
    image = read_image(path)
    scale = size / max(image.shape[:2]) if size else 1.0
    if scale < 1:
        image = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(image, dtype=np.float32)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--model", type=Path, default=MODEL, help="YuNet ONNX (optional)")
    ap.add_argument("--size", type=int, default=512, help="longer side of the portraits (0: as stored)")
    ap.add_argument("--cases", type=int, default=4, help="cases per kind and portrait")
    ap.add_argument("--portraits", nargs="*", help="file names (default: all)")
    ap.add_argument("--sheets", type=Path, help="write real-light edit sheets here")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--oracle", action="store_true", help="also a fit told the light's place and size")
    args = ap.parse_args(argv)
    files = sorted((args.data / "portraits").iterdir())
    if args.portraits:
        files = [f for f in files if f.name in args.portraits]
    detector = None
    if args.model.exists():
        detector = cv2.FaceDetectorYN.create(str(args.model), "", (320, 320), 0.6, 0.3, 5000)
    vectorizer = Vectorizer()
    rng = np.random.default_rng(args.seed)
    print(f"device: {vectorizer.ctx.name}; portraits at {args.size or 'stored'} px; "
          f"face finder: {'YuNet' if detector is not None else 'coarse skin'}")
    rows = []
    t0 = time.perf_counter()
    for path in files:
        photo = load(path, args.size)
        face = find_face(photo, detector)
        if args.sheets:
            args.sheets.mkdir(parents=True, exist_ok=True)
            lights = sheet(vectorizer, photo, face, args.sheets / f"{path.stem}.png")
            print(f"{path.name}: sheet; lights {lights}")
        for case in cases(photo, face, args.cases, rng):
            row = run_case(vectorizer, photo, face, case, oracle=args.oracle)
            rows.append(row)
            kind, place, sigma, strength = case[:4]
            print(f"{path.name:24s} {kind:9s} {place:11s} σ={sigma / face.d:.2f}d s={strength:.2f} "
                  f"found={row['regions'] or row['miss']} " + " ".join(
                      f"{e}={row[e]:.2f}/{row[e + '_nothing']:.2f}" for e in EDITS), flush=True)
    if rows:
        summary(rows)
    print(f"({time.perf_counter() - t0:.0f} s, machine shared and loaded)")


if __name__ == "__main__":
    main()
