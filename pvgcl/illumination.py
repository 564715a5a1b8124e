"""Specular highlights and shadows: Shen & Zheng (2013), "Real-time highlight
removal using intensity ratio", Applied Optics 52(19).

This is the one implementation shared by the vectorizer (highlight image
``I_h`` and shadow image ``I_s`` of the paper, Sections 3.2 and 5.1) and the
IS-FLIP metric (Section 6).

Model: under white illumination a pixel is ``I_c = m_d·Λ_c + m_s/3``, so the
range ``I_max − I_min`` carries no specular term and, for diffuse pixels of
one material, the intensity ratio ``Q = I_max / I_range`` is constant.

Algorithm (all arithmetic on float32 samples unless said otherwise)
-------------------------------------------------------------------
1. Per pixel ``I_min``, ``I_max``, ``I_range``; ``ū`` = mean of ``I_min``
   over the image (accumulated in float64).
2. Only pixels with ``I_min > ū`` are processed; the others get ``S = 0``.
3. Pseudo-chromaticity ``f_c = I_c − I_min + ū``, ``σ_c = f_c / Σ f_c``;
   feature ``(σ_min, σ_max) = (ū, I_max − I_min + ū) / Σ f_c``.  Adding a
   white specular term leaves ``f`` unchanged, so a highlight lands in the
   cluster of the material beneath it.
4. Greedy clustering in raster (row-major) order, as the author's C++ code:
   the first unassigned processed pixel seeds a cluster and every unassigned
   processed pixel within L1 distance ``< 0.3`` of the seed's feature joins it;
   repeat until all are assigned.  Then every processed pixel is reassigned to
   the nearest cluster mean (L1; ties go to the lower cluster index).
   The vectorised loop below runs once per *cluster* over the still-unassigned
   pixels; each pixel's fate is decided by the same comparison as in the
   per-pixel loop, so the labels are identical (tests check this against a
   literal per-pixel loop).  The author's cap of 100 clusters can never bind:
   seeds are pairwise ≥ 0.3 apart (L1) inside the feature domain
   ``[0, 1/3] × [1/3, 1]``, which holds at most ~13 such points.
5. Per cluster, over its pixels with ``I_range > ū``, ``Q = I_max /
   (I_range + 1e−10)``; ``Q_k`` is the element of 0-based rank
   ``round(0.5·n)`` (round half up, as C's ``round``) of the sorted values,
   found by selection, not a full sort.  Deviation: for ``n = 1`` that rank
   would read past the end in the author's code; we clamp it to ``n − 1``.
   A cluster with no such pixel keeps ``Q_k = 0`` (as the reference
   implementations do), i.e. its pixels are treated as fully specular.
6. ``S = max(I_max − Q_k·I_range, 0)``, one achromatic value per pixel;
   diffuse ``D_c = clip(I_c − S, 0, 1)``.

Everything is numpy: the per-pixel stages are a handful of vectorised passes,
and the data-dependent clustering and per-cluster selection have to run on
the host anyway, so an OpenCL round trip would not pay (measured: the whole
extraction takes well under 0.3 s at 1024² on one CPU core).
"""
from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from .io.images import read_image

#: L1 radius in (σ_min, σ_max) within which a pixel joins a greedy seed.
CHROMA_THRESHOLD = 0.3
#: Cluster cap of the author's code (never reached, see the module notes).
MAX_CLUSTERS = 100
#: Fraction of the sorted intensity ratios taken as a cluster's ratio (median).
RATIO_PERCENTILE = 0.5
#: Guard added to I_range before dividing.
RATIO_EPS = 1e-10


class Decomposition(NamedTuple):
    """Everything Shen & Zheng (2013) computes for one image.

    Attributes
    ----------
    specular : ndarray, H×W float32
        ``S`` in [0, 1] (one value per pixel, the same for all channels).
    diffuse : ndarray, H×W×3 float32
        ``clip(I − S, 0, 1)``.
    labels : ndarray, H×W int32
        Cluster of each processed pixel (0-based); −1 where ``I_min ≤ ū``.
    ratios : ndarray, K float32
        The intensity ratio ``Q_k`` of each cluster.
    mean_min : float
        ``ū``, the mean of ``I_min``.
    """

    specular: np.ndarray
    diffuse: np.ndarray
    labels: np.ndarray
    ratios: np.ndarray
    mean_min: float


def _greedy_clusters(smin: np.ndarray, smax: np.ndarray) -> np.ndarray:
    """Greedy seeding of step 4: labels 0…K−1 of 1-D features (raster order)."""
    n = smin.size
    labels = np.empty(n, dtype=np.int32)
    threshold = np.float32(CHROMA_THRESHOLD)
    # the first cluster is seeded by feature 0 among all of them: no gathers
    joins = (np.abs(smin - smin[0]) + np.abs(smax - smax[0])) < threshold
    if joins.all():                  # one cluster (most portraits)
        labels.fill(0)
        return labels
    labels[joins] = 0
    remaining = np.flatnonzero(~joins)
    k = 1
    while remaining.size:
        seed = remaining[0]
        dist = np.abs(smin[remaining] - smin[seed]) + np.abs(smax[remaining] - smax[seed])
        joins = dist < threshold
        labels[remaining[joins]] = k
        remaining = remaining[~joins]
        k += 1
    return labels


def _reassign(smin: np.ndarray, smax: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Reassign every feature to the nearest cluster mean (L1, first on ties)."""
    k = int(labels.max()) + 1
    if k > MAX_CLUSTERS:  # pragma: no cover - geometrically impossible, kept as the author's guard
        return labels
    if k == 1:                    # every feature is nearest to the only mean
        return np.zeros(labels.size, dtype=np.int32)
    counts = np.bincount(labels, minlength=k).astype(np.float64)
    mean_min = (np.bincount(labels, weights=smin, minlength=k) / counts).astype(np.float32)
    mean_max = (np.bincount(labels, weights=smax, minlength=k) / counts).astype(np.float32)
    best = np.abs(smin - mean_min[0]) + np.abs(smax - mean_max[0])
    out = np.zeros(labels.size, dtype=np.int32)
    for j in range(1, k):
        dist = np.abs(smin - mean_min[j]) + np.abs(smax - mean_max[j])
        closer = dist < best
        out[closer] = j
        np.minimum(best, dist, out=best)
    return out


def _cluster_ratios(labels, imax, irange, mean_min: float, k: int) -> np.ndarray:
    """Step 5: the median-rank intensity ratio of each cluster."""
    ratios = np.zeros(k, dtype=np.float32)
    usable = irange > np.float32(mean_min)
    q = imax[usable] / (irange[usable] + np.float32(RATIO_EPS))
    q_labels = labels[usable]
    if k == 1:                    # one cluster: the stable order is the identity
        q_sorted_by_label, bounds = q, np.array([0, q.size])
    else:
        order = np.argsort(q_labels, kind="stable")
        q_sorted_by_label = q[order]
        bounds = np.searchsorted(q_labels[order], np.arange(k + 1))
    for j in range(k):
        values = q_sorted_by_label[bounds[j]:bounds[j + 1]]
        n = values.size
        if n == 0:
            continue
        rank = min(int(np.floor(n * RATIO_PERCENTILE + 0.5)), n - 1)
        ratios[j] = np.partition(values, rank)[rank]
    return ratios


def decompose(image) -> Decomposition:
    """Shen & Zheng (2013) specular/diffuse separation of an RGB image.

    Parameters
    ----------
    image : array_like or path
        ``H×W×3`` RGB in [0, 1] (anything :func:`pvgcl.io.images.read_image`
        accepts).

    Returns
    -------
    Decomposition
    """
    return _decompose_rgb(read_image(image), with_diffuse=True)


def _decompose_rgb(rgb: np.ndarray, with_diffuse: bool) -> Decomposition:
    """:func:`decompose` of a validated H×W×3 float32 image; ``diffuse`` is
    None unless ``with_diffuse`` (the highlight and shadow images do not need
    it, and it is a full-size pass of its own)."""
    height, width, _ = rgb.shape
    specular, labels_full, ratios, mean_min = _decompose_planes(_planes(rgb), height, width)
    specular = specular.reshape(height, width)
    diffuse = np.clip(rgb - specular[:, :, None], 0.0, 1.0) if with_diffuse else None
    return Decomposition(specular, diffuse, labels_full.reshape(height, width), ratios,
                         mean_min)


def _planes(rgb: np.ndarray) -> tuple:
    """The flat, contiguous R, G and B planes of an H×W×3 float32 image (every
    pass of :func:`_decompose_planes` reads them; strided it is slower)."""
    return tuple(plane.ravel() for plane in cv2.split(np.ascontiguousarray(rgb)))


def _decompose_planes(planes, height: int, width: int, with_labels: bool = True):
    """Steps 1-6 of :func:`decompose` on the flat R, G, B planes: ``(specular,
    labels, ratios, mean_min)``, the first two flat (``labels`` None without
    ``with_labels``)."""
    r, g, b = planes
    imin = np.minimum(np.minimum(r, g), b)
    imax = np.maximum(np.maximum(r, g), b)
    irange = imax - imin
    mean_min = float(imin.mean(dtype=np.float64))
    u = np.float32(mean_min)

    processed = np.flatnonzero(imin > u)
    specular = np.zeros(height * width, dtype=np.float32)
    labels_full = np.full(height * width, -1, dtype=np.int32) if with_labels else None
    ratios = np.zeros(0, dtype=np.float32)
    if processed.size:
        p_min, p_max, p_range = imin[processed], imax[processed], irange[processed]
        # Σ_c f_c = Σ_c I_c − 3·I_min + 3·ū ; min f = ū ; max f = I_range + ū.
        total = (r[processed] - p_min + u) + (g[processed] - p_min + u) + (b[processed] - p_min + u)
        smin = u / total
        smax = (p_range + u) / total
        labels = _reassign(smin, smax, _greedy_clusters(smin, smax))
        k = int(labels.max()) + 1
        ratios = _cluster_ratios(labels, p_max, p_range, mean_min, k)
        # one cluster (most portraits): its ratio as a scalar, the same products
        ratio = ratios[0] if k == 1 else ratios[labels]
        specular[processed] = np.maximum(p_max - ratio * p_range, np.float32(0.0))
        if with_labels:
            labels_full[processed] = labels
    return specular, labels_full, ratios, mean_min


def highlights(image) -> np.ndarray:
    """Specular highlight image ``I_h`` (Shen & Zheng 2013).

    Parameters
    ----------
    image : array_like or path
        ``H×W×3`` RGB in [0, 1] (anything :func:`pvgcl.io.images.read_image`
        accepts).

    Returns
    -------
    numpy.ndarray
        ``H×W`` float32 specular component ``S`` in [0, 1].
    """
    return _decompose_rgb(read_image(image), with_diffuse=False).specular


def shadows(image) -> np.ndarray:
    """Shadow image ``I_s``: :func:`highlights` of the inverted image ``1 − I``.

    Returns
    -------
    numpy.ndarray
        ``H×W`` float32 in [0, 1]; large where the image is dark and
        achromatic relative to its material's colour.
    """
    return _decompose_rgb(1.0 - read_image(image), with_diffuse=False).specular


def highlights_and_shadows(image):
    """``(highlights(image), shadows(image))``, validating the image once."""
    return _highlights_and_shadows(read_image(image))


def _highlights_and_shadows(rgb: np.ndarray):
    """:func:`highlights_and_shadows` of a validated H×W×3 float32 image."""
    height, width, _ = rgb.shape
    planes = _planes(rgb)
    # the planes of 1 − I are those of I inverted (the same float32 values
    # as splitting the inverted image): one split serves both
    highlight = _decompose_planes(planes, height, width, with_labels=False)[0]
    shadow = _decompose_planes(tuple(1.0 - plane for plane in planes), height, width,
                               with_labels=False)[0]
    return highlight.reshape(height, width), shadow.reshape(height, width)


def diffuse(image) -> np.ndarray:
    """Highlight-free image ``clip(I − I_h, 0, 1)``, ``H×W×3`` float32."""
    return decompose(image).diffuse
