"""The DC mask ``I_m``: where the diffusion curves are material, not light (§4).

The paper runs a portrait-retrained DexiNed on ``I_rh`` and smooths its
probability map.  Those weights were never published, so two sources of the
probability map are offered:

- :func:`run_edge_model`: any ONNX edge network with DexiNed's public I/O
  conventions (BGR 512², mean subtracted, six side outputs and the fused map
  last, logits), run by onnxruntime;
- :func:`material_edges` (the default): a built-in detector of salient
  *material* edges that drops illumination-only ones.  Shading scales a
  pixel's colour and a white highlight adds grey, so neither changes its hue
  (the direction of its opponent-colour part); hue edges are material.
  Parsing-label boundaries (given or from :func:`~.parsing.parse_face`)
  add the material edges hue misses (dark hair on skin, the chin line).
  Inside strong highlights or shadows (``I_h``, ``I_s``) hue is unreliable
  and its edges are damped.

Either map then goes through :func:`smooth_mask`, the paper's
post-processing.  :func:`dc_mask` chooses and runs the two steps.
"""
from __future__ import annotations

import math
import os
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from .._validate import as_real_rgb, check_map
from ..channels import channel_mean, channel_sum, repeat_plane
from ..device import get_context
from ..errors import InputError
from .edges import launch_per_pixel

# -- smoothing (paper §4, edges.md) ------------------------------------------
#: Gaussian σ (pixels) of the two smoothing steps; truncated at 3σ.
SMOOTH_SIGMA = 1.0
#: Values below this are zeroed after each Gaussian step.
MASK_THRESHOLD = 0.35
#: Side of the sliding window of the rank step.
RANK_WINDOW = 5
#: Fraction of each window's values dropped by the rank step.
RANK_DROP = 0.2

# -- DexiNed ONNX conventions ------------------------------------------------
#: Network input side (square).
MODEL_SIZE = 512
#: BGR mean subtracted from 0–255 pixel values (no further scaling).
MODEL_MEAN_BGR = (103.5, 116.2, 123.6)
#: Six side outputs plus the fused map.
MODEL_OUTPUTS = 7

# -- built-in material detector ----------------------------------------------
#: Long side of the working copy (the map is smooth at this scale).
WORK_SIDE = 512
#: Opponent-colour magnitude below which a pixel counts as grey (its hue
#: direction is faded out), RGB units.
HUE_SOFTNESS = 0.03
#: σ (work pixels) of the pre-blur before the gradients.
GRADIENT_SIGMA = 1.0
#: Hue-gradient ramp (unit hue vectors per work pixel): 0 below LOW, 1 above HIGH.
CHROMA_LOW = 0.03
CHROMA_HIGH = 0.08
#: Highlight/shadow level (on both sides of an edge) that damps hue edges.
LIGHT_LOW = 0.5
LIGHT_HIGH = 0.9
#: Colour-gradient ramp that counts as a visible edge near a label boundary.
EDGE_LOW = 0.01
EDGE_HIGH = 0.04
#: σ (work pixels) of the band around parsing-label boundaries: parsers are
#: off by a few pixels, and the mask is only intersected with real edges.
LABEL_BAND_SIGMA = 2.5


def gaussian_threshold(prob: np.ndarray, sigma: float = SMOOTH_SIGMA,
                       threshold: float = MASK_THRESHOLD) -> np.ndarray:
    """Step 1 of the smoothing: Gaussian filter, then zero values below ``threshold``.

    The Gaussian is truncated at ``ceil(3σ)`` pixels and uses symmetric
    borders (``… c b a | a b c …``).
    """
    radius = max(1, math.ceil(3.0 * sigma))
    blurred = cv2.GaussianBlur(prob, (2 * radius + 1, 2 * radius + 1), sigma,
                               borderType=cv2.BORDER_REFLECT)
    blurred[blurred < threshold] = 0.0
    return blurred


def rank_drop(prob: np.ndarray, window: int = RANK_WINDOW, fraction: float = RANK_DROP,
              ctx=None) -> np.ndarray:
    """Step 2 of the smoothing: drop the bottom ``fraction`` of each sliding window.

    The ``window × window`` window slides with stride 1 and is centred on the
    pixel it decides: a pixel is zeroed when it is among the
    ``floor(fraction·window²)`` smallest values of its window, i.e. when at
    most that many window values (itself included) are ≤ it.  Ties at the
    cut are kept, so a flat plateau survives.  Symmetric borders.

    Parameters
    ----------
    prob : (H, W) float32
    window : odd int
    fraction : float in [0, 1)

    Returns
    -------
    (H, W) float32
    """
    if window < 1 or window % 2 == 0:
        raise InputError(f"rank window must be a positive odd size, got {window}")
    drop = int(math.floor(fraction * window * window + 1e-9))
    ctx = get_context(ctx)
    h, w = prob.shape
    src = ctx.to_device(np.ascontiguousarray(prob, dtype=np.float32))
    dst = ctx.empty((h, w), np.float32)
    launch_per_pixel(ctx, "rank_drop", w, h, src.data, dst.data, np.int32(w), np.int32(h),
                     np.int32(window // 2), np.int32(drop))
    return dst.get()


def smooth_mask(prob, sigma: float = SMOOTH_SIGMA, threshold: float = MASK_THRESHOLD,
                window: int = RANK_WINDOW, fraction: float = RANK_DROP, ctx=None) -> np.ndarray:
    """The paper's DC-mask post-processing of an edge probability map.

    1. Gaussian-filter and zero the values below ``threshold`` (0.35);
    2. slide a 5×5 window with stride 1 and drop the bottom 20 % of the values
       in each window (:func:`rank_drop`);
    3. repeat step 1 (:func:`gaussian_threshold`).

    Parameters
    ----------
    prob : (H, W) array_like
        Edge probability in [0, 1].
    sigma, threshold, window, fraction
        The smoothing parameters; the defaults are the paper's (σ, which the
        paper does not give, is 1 px).
    ctx : None, str or DeviceContext, optional

    Returns
    -------
    (H, W) float32
        ``I_m`` in [0, 1]; zero off the mask.
    """
    arr = check_map(prob, "probability map")
    step = gaussian_threshold(arr, sigma, threshold)
    step = rank_drop(step, window, fraction, ctx)
    return np.clip(gaussian_threshold(step, sigma, threshold), 0.0, 1.0)


# ---------------------------------------------------------------- ONNX model
@lru_cache(maxsize=4)
def _session_cached(path: str, mtime: float, what: str):
    import onnxruntime as ort

    try:
        return ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own Fail/InvalidProtobuf types
        raise InputError(f"{what} {path!r} is not a valid ONNX model ({exc})") from None


def onnx_session(model, what="edge model"):
    """An onnxruntime session from a path (cached per file) or a session as it is;
    ``what`` names the model in error messages."""
    if hasattr(model, "run") and hasattr(model, "get_inputs"):
        return model
    try:
        path = Path(os.fspath(model)).expanduser()
    except TypeError:
        raise InputError(f"{what} must be a path to an ONNX file or an onnxruntime "
                         f"InferenceSession, not {type(model).__name__}") from None
    if path.is_dir():
        raise InputError(f"{what} {str(path)!r} is a directory, not an ONNX file")
    if not path.is_file():
        raise InputError(f"{what} file {str(path)!r} does not exist")
    path = path.resolve()
    return _session_cached(str(path), path.stat().st_mtime, what)


def _model_side(session) -> tuple:
    inputs = session.get_inputs()
    if len(inputs) != 1:
        raise InputError(f"edge model must take one input (1×3×H×W BGR), it takes {len(inputs)}")
    shape = list(inputs[0].shape)
    if len(shape) != 4 or (isinstance(shape[1], int) and shape[1] != 3):
        raise InputError(f"edge model input must be N×3×H×W, it is {shape}")
    h = shape[2] if isinstance(shape[2], int) and shape[2] > 0 else MODEL_SIZE
    w = shape[3] if isinstance(shape[3], int) and shape[3] > 0 else MODEL_SIZE
    return h, w


def run_edge_model(model, image) -> np.ndarray:
    """Edge probability of an image from an ONNX network with DexiNed's I/O.

    Conventions (DexiNed's public ONNX export): RGB → BGR in 0–255, resized to
    512² (or the input's static size), minus the mean
    :data:`MODEL_MEAN_BGR`, no scaling, NCHW float32.  The network returns
    six side maps and the fused map last (seven ``1×1×H×W`` outputs, or one
    ``7×…×H×W`` output), as logits; the fused map goes through a sigmoid and
    is resized back to the image.

    Parameters
    ----------
    model : str, os.PathLike or onnxruntime.InferenceSession
    image : (H, W, 3) float array, RGB in [0, 1]

    Returns
    -------
    (H, W) float32 probability in [0, 1].

    Raises
    ------
    InputError
        If the file is missing or not ONNX, or its inputs/outputs do not
        follow the conventions.
    """
    img = as_real_rgb(image)
    session = onnx_session(model)
    mh, mw = _model_side(session)
    h, w = img.shape[:2]
    bgr = cv2.resize(img[:, :, ::-1] * 255.0, (mw, mh), interpolation=cv2.INTER_LINEAR)
    x = (bgr - np.asarray(MODEL_MEAN_BGR, np.float32)).transpose(2, 0, 1)[None]
    x = np.ascontiguousarray(x, dtype=np.float32)
    try:
        outputs = session.run(None, {session.get_inputs()[0].name: x})
    except Exception as exc:
        raise InputError(f"edge model failed on a 1×3×{mh}×{mw} input ({exc})") from None
    fused = _fused_output(outputs, mh, mw)
    prob = 1.0 / (1.0 + np.exp(-np.clip(fused, -60.0, 60.0)))
    prob = cv2.resize(prob.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
    return np.clip(prob, 0.0, 1.0)


def _fused_output(outputs, mh, mw) -> np.ndarray:
    maps = [np.asarray(o) for o in outputs]
    if len(maps) == 1 and maps[0].size == MODEL_OUTPUTS * mh * mw:
        maps = list(maps[0].reshape(MODEL_OUTPUTS, mh, mw))
    if len(maps) != MODEL_OUTPUTS:
        raise InputError(f"edge model must return {MODEL_OUTPUTS} maps (6 side outputs and the "
                         f"fused map last), it returns {len(maps)}")
    last = maps[-1]
    if last.size != mh * mw:
        raise InputError(f"edge model outputs must be 1×1×{mh}×{mw}, the fused map has shape "
                         f"{last.shape}")
    last = last.reshape(mh, mw).astype(np.float32)
    if not np.isfinite(last).all():
        raise InputError("edge model returned NaN or infinite values")
    return last


# ------------------------------------------------------ built-in detector
def _ramp(x, lo, hi):
    t = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _gradient(planes: np.ndarray) -> np.ndarray:
    """Di Zenzo gradient magnitude (per pixel) of an H×W×C stack, pre-blurred."""
    if planes.ndim == 2:
        planes = planes[:, :, None]
    total = np.zeros(planes.shape[:2], np.float32)
    for c in range(planes.shape[2]):
        p = cv2.GaussianBlur(np.ascontiguousarray(planes[:, :, c]), (0, 0), GRADIENT_SIGMA,
                             borderType=cv2.BORDER_REFLECT)
        gx = cv2.Sobel(p, cv2.CV_32F, 1, 0, ksize=3, scale=0.125, borderType=cv2.BORDER_REFLECT)
        gy = cv2.Sobel(p, cv2.CV_32F, 0, 1, ksize=3, scale=0.125, borderType=cv2.BORDER_REFLECT)
        total += gx * gx + gy * gy
    return np.sqrt(total)


def label_boundaries(labels: np.ndarray) -> np.ndarray:
    """Pixels whose 4-neighbour has another label, (H, W) bool."""
    lab = np.asarray(labels)
    edge = np.zeros(lab.shape, bool)
    dx = lab[:, 1:] != lab[:, :-1]
    dy = lab[1:] != lab[:-1]
    edge[:, 1:] |= dx
    edge[:, :-1] |= dx
    edge[1:] |= dy
    edge[:-1] |= dy
    return edge


def material_edges(image_rh, highlight, shadow, parsing=None) -> np.ndarray:
    """Built-in probability of salient *material* edges (the default DC mask source).

    Parameters
    ----------
    image_rh : (H, W, 3) float array
        The highlight-compensated retouched image ``I_rh``, RGB in [0, 1].
    highlight, shadow : (H, W) float arrays
        ``I_h`` and ``I_s`` (:mod:`pvgcl.illumination`), in [0, 1].
    parsing : (H', W') int array, optional
        CelebAMask-HQ label ids; any size (nearest-neighbour resized).  Its
        label boundaries count as material edges wherever the image has a
        visible edge nearby.

    Returns
    -------
    (H, W) float32
        Probability in [0, 1] (high on material edges, low on shading,
        highlights and flat areas).
    """
    img = as_real_rgb(image_rh, "image_rh")
    h, w = img.shape[:2]
    hl = check_map(highlight, "highlight image")
    sh = check_map(shadow, "shadow image")
    if hl.shape != (h, w) or sh.shape != (h, w):
        raise InputError(f"highlight and shadow images must be {h}×{w} like image_rh, got "
                         f"{hl.shape} and {sh.shape}")
    factor = max(1.0, max(h, w) / WORK_SIDE)
    size = (max(2, round(w / factor)), max(2, round(h / factor)))
    if factor > 1.0:
        img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
        hl = cv2.resize(hl, size, interpolation=cv2.INTER_AREA)
        sh = cv2.resize(sh, size, interpolation=cv2.INTER_AREA)
    # Chromaticity invariant to light: the opponent part q = I − mean(I) is
    # unchanged by a white highlight (grey added) and only scaled by shading,
    # so its direction (hue) is invariant to both.  The soft normalisation
    # fades near-grey pixels, whose hue is noise, towards zero, which also
    # keeps saturation changes from grey (eye whites) visible.
    opponent = cv2.subtract(img, repeat_plane(channel_mean(img)))
    norm = np.sqrt(channel_sum(opponent * opponent) + HUE_SOFTNESS ** 2)
    g_hue = _gradient(cv2.divide(opponent, repeat_plane(norm)))
    # Inside strong highlights or shadows (on both sides of an edge: the
    # local minimum) hue is unreliable (clipping, noise): damp it there.
    k = np.ones((3, 3), np.uint8)
    light = np.maximum(cv2.erode(hl, k), cv2.erode(sh, k))
    prob = _ramp(g_hue, CHROMA_LOW, CHROMA_HIGH) * (1.0 - _ramp(light, LIGHT_LOW, LIGHT_HIGH))
    g_color = _gradient(img)
    if parsing is not None:
        lab = np.asarray(parsing)
        if lab.ndim != 2 or lab.size == 0:
            raise InputError(f"parsing must be an H×W label map, got shape {lab.shape}")
        if lab.shape != (size[1], size[0]):
            lab = cv2.resize(lab.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST)
        boundary = label_boundaries(lab)
        if boundary.any():
            dist = cv2.distanceTransform((~boundary).astype(np.uint8), cv2.DIST_L2, 3)
            band = np.exp(-dist * dist / (2.0 * LABEL_BAND_SIGMA ** 2))
            prob = np.maximum(prob, band * _ramp(g_color, EDGE_LOW, EDGE_HIGH))
    prob = prob.astype(np.float32)
    if factor > 1.0:
        prob = cv2.resize(prob, (w, h), interpolation=cv2.INTER_LINEAR)
    return np.clip(prob, 0.0, 1.0)


def dc_mask(image_rh, highlight, shadow, parsing=None, edge_model=None, ctx=None) -> np.ndarray:
    """The DC mask ``I_m`` of the paper (§4).

    Parameters
    ----------
    image_rh : (H, W, 3) float array
        ``I_rh``, RGB in [0, 1].
    highlight, shadow : (H, W) float arrays
        ``I_h``, ``I_s``; used by the built-in detector only.
    parsing : (H', W') int array, optional
        CelebAMask-HQ label map for the built-in detector.
    edge_model : path or onnxruntime.InferenceSession, optional
        An ONNX edge network (:func:`run_edge_model`); default the built-in
        :func:`material_edges`.
    ctx : None, str or DeviceContext, optional

    Returns
    -------
    (H, W) float32
        ``I_m`` in [0, 1], after :func:`smooth_mask`.
    """
    if edge_model is not None:
        prob = run_edge_model(edge_model, image_rh)
    else:
        prob = material_edges(image_rh, highlight, shadow, parsing=parsing)
    return smooth_mask(prob, ctx=ctx)
