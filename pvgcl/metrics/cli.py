"""``pvgcl metric``: score a test image against a reference.

::

    pvgcl metric ref.png test.png [--metric flip,isflip,isflip-ct,ssim,kl,hellinger]
                 [--reference R.png] [--mask labels.png] [--map out.png] [--ppd N]
                 [--device D]

Prints one ``name: value`` line per metric (means; lower is better except
for SSIM).  ``--map`` writes the error map of the first map-producing metric
(flip, isflip, isflip-ct or ssim; for SSIM the map shows 1 − SSIM) coloured
with magma.  ``isflip-ct`` scores a colour transfer: the first image is the
input ``I``, the second the transferred result ``J`` and ``--reference`` the
colour reference ``R`` (Eq. 10).  ``--mask`` takes a CelebAMask-HQ label map
(any size, resized with nearest neighbour) and restricts every mean to its
face (:data:`FACE_IDS`: skin, nose, eyes, brows, mouth, lips).
"""
from __future__ import annotations

import numpy as np

from .._validate import as_ppd, check_not_input
from ..errors import InputError
from ..labels import FACE

METRICS = ("flip", "isflip", "isflip-ct", "ssim", "kl", "hellinger")
#: CelebAMask-HQ ids of the face region (Table 2's "face"): skin, nose,
#: eyes, brows, mouth, upper and lower lip.
FACE_IDS = FACE


def face_mask(labels) -> np.ndarray:
    """The face region of a CelebAMask-HQ label map (:data:`FACE_IDS`)."""
    return np.isin(np.asarray(labels), FACE_IDS)
DEFAULT_METRICS = "flip"


def _read(path):
    from ..io.images import read_image
    return read_image(path)


def _parse_metrics(text: str) -> list[str]:
    names = [m.strip().lower() for m in text.split(",") if m.strip()]
    if not names:
        raise InputError("--metric needs at least one of " + ", ".join(METRICS))
    unknown = [m for m in names if m not in METRICS]
    if unknown:
        raise InputError(f"unknown metric {unknown[0]!r}; choose from " + ", ".join(METRICS))
    return list(dict.fromkeys(names))


def metric_command(args) -> int:
    """Run ``pvgcl metric`` for parsed arguments (see :func:`add_metric_parser`)."""
    from . import flip, is_flip, is_flip_ct, ssim
    from ._flip import DEFAULT_PPD
    from .colormap import apply_magma
    from .histogram import histogram_hellinger, histogram_kl, rgbuv_histogram

    names = _parse_metrics(args.metric)
    ppd = as_ppd(DEFAULT_PPD if args.ppd is None else args.ppd)
    check_not_input(args.map, [args.reference, args.test], "--map")
    reference = _read(args.reference)
    test = _read(args.test)
    if reference.shape != test.shape and any(m in names for m in ("flip", "isflip", "isflip-ct",
                                                                   "ssim")):
        raise InputError(f"{args.reference} is {reference.shape[1]}×{reference.shape[0]} but "
                         f"{args.test} is {test.shape[1]}×{test.shape[0]}; the images must have "
                         "the same size")
    colour_reference = None
    if "isflip-ct" in names:
        if args.colour_reference is None:
            raise InputError("--metric isflip-ct needs --reference R (the colour reference)")
        colour_reference = _read(args.colour_reference)
    mask = None
    if args.mask is not None:
        from ..io.images import read_label_map
        mask = face_mask(read_label_map(args.mask, reference.shape[:2]))
        if not mask.any():
            raise InputError(f"the label map {args.mask} has no face (ids {FACE_IDS})")
    error_map = None
    histograms = None
    for name in names:
        if name == "flip":
            emap, value = flip(reference, test, ppd=ppd, mask=mask, device=args.device)
        elif name == "isflip":
            emap, value = is_flip(reference, test, ppd=ppd, mask=mask, device=args.device)
        elif name == "isflip-ct":
            emap, value = is_flip_ct(reference, test, colour_reference, ppd=ppd, mask=mask,
                                     device=args.device)
        elif name == "ssim":
            smap, value = ssim(reference, test, mask=mask)
            emap = np.clip(1.0 - smap, 0.0, 1.0)
        else:                                  # kl, hellinger: one pair of histograms
            if histograms is None:
                test_mask = None
                if mask is not None and test.shape[:2] == reference.shape[:2]:
                    test_mask = mask
                histograms = (rgbuv_histogram(reference, mask=mask),
                              rgbuv_histogram(test, mask=test_mask))
            distance = histogram_kl if name == "kl" else histogram_hellinger
            emap, value = None, distance(*histograms)
        if error_map is None and emap is not None:
            error_map = emap
        print(f"{name}: {value:.6f}")
    if args.map:
        if error_map is None:
            raise InputError("--map needs a metric with a per-pixel map (flip, isflip, isflip-ct "
                             "or ssim)")
        from ..io.images import write_image
        write_image(args.map, apply_magma(error_map))
    return 0


def add_metric_parser(subparsers):
    """Add the ``metric`` sub-command to an ``argparse`` sub-parser set."""
    p = subparsers.add_parser(
        "metric", help="FLIP / IS-FLIP / IS-FLIP-ct / SSIM / KL / Hellinger between two images",
        description="Score a test image against a reference; prints the mean of each metric.")
    p.add_argument("reference", help="reference image (PNG, JPEG, ...)")
    p.add_argument("test", help="test image, same size as the reference")
    p.add_argument("--metric", default=DEFAULT_METRICS,
                   help="comma-separated metrics: " + ", ".join(METRICS)
                        + f" (default {DEFAULT_METRICS})")
    p.add_argument("--reference", dest="colour_reference", default=None, metavar="R.png",
                   help="isflip-ct: the colour reference R (the positional images are then "
                        "the input I and the transferred result J)")
    p.add_argument("--mask", default=None, metavar="LABELS.png",
                   help="CelebAMask-HQ label map: restrict the means to its face region")
    p.add_argument("--map", default=None, metavar="OUT.png",
                   help="write the first metric's error map, magma-coloured")
    p.add_argument("--ppd", type=float, default=None,
                   help="pixels per degree for FLIP (default 67.02: 0.7 m from a 0.7 m wide "
                        "3840-pixel monitor)")
    p.add_argument("--device", default=None,
                   help="OpenCL device: 'P:D' index from `pvgcl devices`, 'gpu', 'cpu' or part "
                        "of a device name")
    p.set_defaults(func=metric_command)
    return p
