"""FLIP (LDR) on an OpenCL device.

The per-pixel map follows NVIDIA's reference implementation of FLIP
(Andersson et al., "FLIP: A Difference Evaluator for Alternating Images",
HPG 2020) for low-dynamic-range sRGB images; the kernels are in
``kernels/flip.cl``.  This module only computes the filter weights (exactly as
the reference does, in float32), moves buffers and launches.

Pipeline (per pixel, both images)::

    sRGB -> linear RGB -> XYZ -> YCxCz
    CSF filters (separable, clamp-to-edge)          -> filtered YCxCz
    -> linear RGB, clamp [0, 1] -> CIELAB -> Hunt   -> HyAB^0.7 -> dEc in [0, 1]
    unfiltered y = Y'/116 + 16/116: edge/point detectors -> dEf in [0, 1]
    FLIP = dEc ** (1 - dEf)

Examples
--------
>>> from pvgcl.metrics import flip, FlipScorer
>>> error_map, mean = flip(reference, test)            # doctest: +SKIP
>>> scorer = FlipScorer(reference.shape, ppd=40.0)     # doctest: +SKIP
>>> means = [scorer.score(reference, t, return_map=False)[1] for t in tests]  # doctest: +SKIP
"""
from __future__ import annotations

import math
import threading
from collections import OrderedDict

import numpy as np

from ..errors import InputError
from .validate import as_mask, as_pair, as_ppd

__all__ = ["DEFAULT_PPD", "ppd_from_viewing", "csf_filters", "feature_filters",
           "color_cmax", "FlipScorer", "flip", "flip_batch"]

f32 = np.float32


def ppd_from_viewing(distance_m: float = 0.7, resolution_x: int = 3840,
                     monitor_width_m: float = 0.7) -> float:
    """Pixels per degree of visual angle for a viewing set-up.

    Parameters
    ----------
    distance_m : float
        Distance from the observer to the monitor, metres.
    resolution_x : int
        Horizontal monitor resolution, pixels.
    monitor_width_m : float
        Monitor width, metres.

    Returns
    -------
    float
        ``distance · (resolution_x / width) · π / 180``; 67.0206 for the
        defaults (FLIP's standard viewing condition).
    """
    values = {"distance_m": distance_m, "resolution_x": resolution_x,
              "monitor_width_m": monitor_width_m}
    for key, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) \
                or not np.isfinite(value) or value <= 0:
            raise InputError(f"{key} must be a finite number > 0, got {value!r}")
    return float(distance_m) * (float(resolution_x) / float(monitor_width_m)) * math.pi / 180.0


#: FLIP's default viewing condition: 0.7 m from a 0.7 m wide 3840-pixel monitor.
DEFAULT_PPD = ppd_from_viewing()

# ---------------------------------------------------------------------------
# Constants of the reference implementation (all float32 there).
# ---------------------------------------------------------------------------
PI = f32(3.14159265358979)
PI_SQ = PI * PI
# Contrast sensitivity functions: a·sqrt(π/b)·exp(−π²x²/b), x in degrees.
CSF_Y = (f32(1.0), f32(0.0047))
CSF_CX = (f32(1.0), f32(0.0053))
CSF_CZ1 = (f32(34.1), f32(0.04))
CSF_CZ2 = (f32(13.5), f32(0.025))
CSF_MAX_B = f32(0.04)             # largest scale parameter: sets the radius
FEATURE_GW = f32(0.082)           # feature detector width, degrees
QC = f32(0.7)                     # colour-difference exponent
PC = f32(0.4)                     # cmax share mapped to [0, PT]

_LINEAR_RGB_TO_XYZ = [[f32(10135552) / f32(24577794), f32(8788810) / f32(24577794),
                       f32(4435075) / f32(24577794)],
                      [f32(2613072) / f32(12288897), f32(8788810) / f32(12288897),
                       f32(887015) / f32(12288897)],
                      [f32(1425312) / f32(73733382), f32(8788810) / f32(73733382),
                       f32(70074185) / f32(73733382)]]
_INV_WHITE = (f32(1.052156925), f32(1.0), f32(0.918357670))


# The weights are computed the way the reference computes them — one float32
# rounding per operation, sums in tap order, the C library's expf/powf — so
# that they agree bit for bit: in flat image regions the feature detectors
# return rounding noise that dEf's square root amplifies (see kernels/flip.cl).
def _libm():
    import ctypes
    import ctypes.util
    try:
        lib = ctypes.CDLL(ctypes.util.find_library("m") or "libm.so.6")
        for name, nargs in (("expf", 1), ("powf", 2)):
            fn = getattr(lib, name)
            fn.restype = ctypes.c_float
            fn.argtypes = [ctypes.c_float] * nargs
        return lib
    except (OSError, AttributeError):  # pragma: no cover - no C math library found
        return None


_LIBM = _libm()


def _expf(x) -> np.float32:
    if _LIBM is not None:
        return f32(_LIBM.expf(float(x)))
    return f32(math.exp(float(x)))                 # correctly rounded (nearly always)


def _powf(x, y) -> np.float32:
    if _LIBM is not None:
        return f32(_LIBM.powf(float(x), float(y)))
    return f32(float(x) ** float(y))


def csf_radius(ppd: float) -> int:
    """Radius in pixels of the CSF filters: ceil(3·sqrt(0.04/(2π²))·ppd)."""
    return int(np.ceil(f32(3.0) * np.sqrt(CSF_MAX_B / (f32(2.0) * PI_SQ)) * f32(ppd)))


def feature_sigma(ppd: float) -> np.float32:
    """Standard deviation in pixels of the feature detectors: 0.5·0.082·ppd."""
    return f32(0.5) * FEATURE_GW * f32(ppd)


def feature_radius(ppd: float) -> int:
    """Radius in pixels of the feature detectors: ceil(3σ)."""
    return int(np.ceil(f32(3.0) * feature_sigma(ppd)))


def csf_filters(ppd: float) -> np.ndarray:
    """The four 1-D CSF filters, applied horizontally then vertically.

    Returns
    -------
    ndarray, shape (4, 2r + 1), float32
        Rows: Y, Cx, and the two Cz Gaussians.  The Y and Cx rows sum to 1;
        the Cz rows are ``sqrt(a·sqrt(π/b))·exp(−π²x²/b)`` scaled together so
        that the 2-D kernel ``k1 k1ᵀ + k2 k2ᵀ`` sums to 1.
    """
    radius = csf_radius(ppd)
    delta = f32(1.0) / f32(ppd)
    rows = np.zeros((4, 2 * radius + 1), np.float32)
    sums = [f32(0.0)] * 4
    for i in range(2 * radius + 1):
        x = f32(i - radius) * delta
        x2 = x * x
        values = []
        for k, (a, b) in enumerate((CSF_Y, CSF_CX, CSF_CZ1, CSF_CZ2)):
            e = _expf((-PI_SQ * x2) / b)
            scale = a * np.sqrt(PI / b) if k < 2 else np.sqrt(a * np.sqrt(PI / b))
            values.append(f32(scale) * e)
        for k in range(4):
            rows[k, i] = values[k]
            sums[k] = f32(sums[k] + values[k])
    norm_y, norm_cx = f32(1.0) / sums[0], f32(1.0) / sums[1]
    norm_cz = f32(1.0) / np.sqrt(sums[2] * sums[2] + sums[3] * sums[3])
    rows[0] *= norm_y
    rows[1] *= norm_cx
    rows[2:] *= norm_cz
    return rows


def feature_filters(ppd: float) -> np.ndarray:
    """The 1-D edge/point detector filters g, dg, ddg.

    Returns
    -------
    ndarray, shape (3, 2r + 1), float32
        ``g = exp(−x²/2σ²)`` normalised to sum 1; ``dg = −x·g`` and
        ``ddg = (x²/σ² − 1)·g`` with their positive taps scaled to sum +1
        and their negative taps to sum −1 (x in pixels).
    """
    sigma = feature_sigma(ppd)
    radius = feature_radius(ppd)
    rows = np.zeros((3, 2 * radius + 1), np.float32)
    g_sum = dg_pos = dg_neg = ddg_pos = ddg_neg = f32(0.0)
    for i in range(2 * radius + 1):
        x = f32(i - radius)
        g = _expf(-(x * x) / (f32(2.0) * sigma * sigma))
        g_sum = f32(g_sum + g)
        dg = -x * g
        if dg > 0:
            dg_pos = f32(dg_pos + dg)
        else:
            dg_neg = f32(dg_neg - dg)
        ddg = (x * x / (sigma * sigma) - f32(1.0)) * g
        if ddg > 0:
            ddg_pos = f32(ddg_pos + ddg)
        else:
            ddg_neg = f32(ddg_neg - ddg)
        rows[:, i] = (g, dg, ddg)
    rows[0] = rows[0] / g_sum
    rows[1] = np.where(rows[1] > 0, rows[1] / dg_pos, rows[1] / dg_neg)
    rows[2] = np.where(rows[2] > 0, rows[2] / ddg_pos, rows[2] / ddg_neg)
    return rows


def _hunt_lab(rgb) -> list:
    """Hunt-adjusted CIELAB of one linear-RGB colour, as the reference computes it."""
    m = _LINEAR_RGB_TO_XYZ
    xyz = [(m[r][0] * rgb[0] + m[r][1] * rgb[1]) + m[r][2] * rgb[2] for r in range(3)]
    xyz = [xyz[r] * _INV_WHITE[r] for r in range(3)]
    delta = f32(6.0) / f32(29.0)
    cube = delta * (delta * delta)
    factor = f32(1.0) / (f32(3.0) * (delta * delta))
    f = [_powf(t, f32(1.0) / f32(3.0)) if t > cube else factor * t + f32(4.0) / f32(29.0)
         for t in xyz]
    lightness = f32(116.0) * f[1] - f32(16.0)
    a = f32(500.0) * (f[0] - f[1])
    b = f32(200.0) * (f[1] - f[2])
    return [lightness, f32(0.01) * lightness * a, f32(0.01) * lightness * b]


def color_cmax() -> tuple[float, float]:
    """FLIP's colour normaliser: HyAB^0.7 between pure green and pure blue.

    Returns
    -------
    (cmax, pccmax) : (float, float)
        ≈ (41.276096, 16.510439).
    """
    one, zero = f32(1.0), f32(0.0)
    green = _hunt_lab([zero, one, zero])
    blue = _hunt_lab([zero, zero, one])
    da, db = green[1] - blue[1], green[2] - blue[2]
    hyab = abs(green[0] - blue[0]) + np.sqrt(da * da + db * db)
    cmax = _powf(hyab, QC)
    return float(cmax), float(PC * cmax)


CMAX, PCCMAX = color_cmax()


def _literals(weights: np.ndarray) -> str:
    """Comma-separated exact (hexadecimal) float literals for a build option."""
    return ",".join(float(w).hex() + "f" for w in np.asarray(weights, np.float32).ravel())


def _pow2_at_most(n: int) -> int:
    p = 1
    while p * 2 <= n:
        p *= 2
    return p


class FlipScorer:
    """FLIP for many image pairs of one size, with the device work set up once.

    Holds the built kernels, the filter weights and every device buffer
    (inputs, the 14 intermediate planes, the map, the partial sums), so a
    call to :meth:`score` is two uploads, three launches and the downloads
    of the map (optional) and one number.

    Parameters
    ----------
    shape : tuple
        ``(H, W)`` or ``(H, W, 3)`` of the images to score.
    ppd : float
        Pixels per degree of visual angle (see :func:`ppd_from_viewing`).
    device : None, str or DeviceContext
        As for :func:`pvgcl.device.get_context`.
    local_size : int, optional
        Work-group width in work-items (a power of two); default: chosen for
        the device.
    vector_width : int, optional
        Pixels per work-item in a row (1, 4, 8 or 16); default 8 on CPUs
        (SIMD lanes), 1 on GPUs.
    rows : int, optional
        Rows per work-item of the vertical pass (register blocking); default
        4 on CPUs, 2 on GPUs.
    inline_vector_ops : bool, optional
        Build with ``-DINLINE_VECTOR_OPS`` (vectors loaded through a
        float-aligned vector type rather than ``vloadN``; see
        :meth:`pvgcl.device.DeviceContext.program`); default: on for CPUs.

    The tuning parameters change speed only, never the result.

    Notes
    -----
    One scorer owns one set of buffers; calls from several threads are
    serialised by a lock.
    """

    def __init__(self, shape, ppd: float = DEFAULT_PPD, device=None, *,
                 local_size: int | None = None, vector_width: int | None = None,
                 rows: int | None = None, inline_vector_ops: bool | None = None):
        from ..device import get_context
        import pyopencl as cl

        try:
            height, width = (int(s) for s in tuple(shape)[:2])
        except (TypeError, ValueError):
            raise InputError(f"shape must be (H, W) or (H, W, 3), got {shape!r}") from None
        if len(tuple(shape)) not in (2, 3) or (len(tuple(shape)) == 3 and tuple(shape)[2] != 3) \
                or height <= 0 or width <= 0:
            raise InputError(f"shape must be (H, W) or (H, W, 3) with H, W > 0, got {tuple(shape)!r}")
        self.ppd = as_ppd(ppd)
        self.shape = (height, width)
        self.ctx = get_context(device)
        dev = self.ctx.device

        gpu = self.ctx.gpu_code_paths
        vector_width = (1 if gpu else 8) if vector_width is None else int(vector_width)
        if vector_width not in (1, 4, 8, 16):
            raise InputError(f"vector_width must be 1, 4, 8 or 16, got {vector_width!r}")
        rows = (2 if gpu else 4) if rows is None else int(rows)
        if not 1 <= rows <= 16:
            raise InputError(f"rows must be 1 to 16, got {rows!r}")
        if local_size is None:
            local_size = 64 if gpu else 32
        row_limit = reduce_limit = self.ctx.max_work_group_size
        self.vector_width = vector_width
        self.rows = rows
        self.csf = csf_filters(self.ppd)
        self.features = feature_filters(self.ppd)
        self.exact_power = bool(dev.double_fp_config)
        while True:
            local_size = _pow2_at_most(min(int(local_size), row_limit))
            reduce_size = _pow2_at_most(min(256, reduce_limit))
            options = (f"-DCSF_RADIUS={csf_radius(self.ppd)}",
                       f"-DFEATURE_RADIUS={feature_radius(self.ppd)}",
                       f"-DCSF_WEIGHTS={_literals(self.csf)}",
                       f"-DFEATURE_WEIGHTS={_literals(self.features)}",
                       f"-DLOCAL_X={local_size}", f"-DVW={vector_width}", f"-DROWS={rows}",
                       f"-DREDUCE_X={reduce_size}") + (("-DHAVE_FP64",) if self.exact_power else ())
            program = self.ctx.program("flip", options, inline_vector_ops=inline_vector_ops)
            # Own kernel objects: their arguments are per-scorer state.
            self._horizontal = cl.Kernel(program, "flip_horizontal")
            self._vertical = cl.Kernel(program, "flip_vertical")
            self._reduce = cl.Kernel(program, "flip_reduce")
            # a kernel may accept smaller work-groups than the device (GPU
            # register use): rebuild with the sizes the kernels accept
            row_limit = self.ctx.kernel_work_group_limit((self._horizontal, self._vertical))
            reduce_limit = self.ctx.kernel_work_group_limit((self._reduce,))
            if row_limit >= local_size and reduce_limit >= reduce_size:
                break
        self.local_size = local_size

        span = local_size * vector_width          # pixels of a row per work-group
        self.pitch = -(-width // span) * span
        self._groups = (self.pitch // span) * -(-height // rows)
        self._reduce_size = reduce_size
        mf = cl.mem_flags
        context = self.ctx.context
        n = height * width
        self._ref = cl.Buffer(context, mf.READ_ONLY, 12 * n)
        self._test = cl.Buffer(context, mf.READ_ONLY, 12 * n)
        self._planes = cl.Buffer(context, mf.READ_WRITE, 4 * 14 * height * self.pitch)
        self._map = cl.Buffer(context, mf.WRITE_ONLY, 4 * n)
        self._partial = cl.Buffer(context, mf.READ_WRITE, 4 * self._groups)
        self._sum = cl.Buffer(context, mf.READ_WRITE, 4)
        self._mask = cl.Buffer(context, mf.READ_ONLY, n)  # uploaded only when used
        self._cl = cl
        self._lock = threading.Lock()

    @property
    def device_name(self) -> str:
        return self.ctx.name

    def score(self, reference, test, mask=None, return_map: bool = True):
        """FLIP between two images of the scorer's shape.

        Parameters
        ----------
        reference, test : array_like, shape (H, W, 3)
            sRGB images, ``uint8`` or float in [0, 1].
        mask : array_like of bool, shape (H, W), optional
            Pixels the mean covers (the map is always computed everywhere).
        return_map : bool
            If False, skip the download of the map and return ``None`` for it.

        Returns
        -------
        error_map : ndarray, shape (H, W), float32, or None
            Per-pixel FLIP in [0, 1].
        mean : float
            Mean of the map (over ``mask`` if given).
        """
        reference, test = as_pair(reference, test)
        if reference.shape[:2] != self.shape:
            raise InputError(f"images are {reference.shape[0]}×{reference.shape[1]} but this "
                             f"FlipScorer was made for {self.shape[0]}×{self.shape[1]}")
        mask = as_mask(mask, reference.shape)
        return self._run(reference, test, mask, return_map)

    def _run(self, reference, test, mask, return_map):
        with self._lock:
            return self._launch(reference, test, mask, return_map)

    def _launch(self, reference, test, mask, return_map):
        cl = self._cl
        queue = self.ctx.queue
        height, width = self.shape
        cl.enqueue_copy(queue, self._ref, reference, is_blocking=False)
        cl.enqueue_copy(queue, self._test, test, is_blocking=False)
        mask_bytes = None if mask is None else mask.view(np.uint8)   # alive until the wait
        if mask_bytes is not None:
            cl.enqueue_copy(queue, self._mask, mask_bytes, is_blocking=False)
        count = height * width if mask is None else int(np.count_nonzero(mask))
        dims = (np.int32(width), np.int32(height), np.int32(self.pitch))
        columns = self.pitch // self.vector_width      # work-items per row
        local_size = (self.local_size, 1)
        self._horizontal(queue, (columns, height), local_size,
                         self._ref, self._test, self._planes, *dims)
        self._vertical(queue, (columns, -(-height // self.rows)), local_size,
                       self._planes, self._map, self._mask, np.int32(mask is not None),
                       self._partial, np.float32(CMAX), np.float32(PCCMAX), *dims)
        self._reduce(queue, (self._reduce_size,), (self._reduce_size,), self._partial,
                     np.int32(self._groups), self._sum)
        total = np.empty(1, np.float32)
        error_map = None
        if return_map:
            error_map = np.empty(self.shape, np.float32)
            cl.enqueue_copy(queue, error_map, self._map, is_blocking=False)
        cl.enqueue_copy(queue, total, self._sum, is_blocking=True)
        return error_map, float(total[0]) / count

    def batch(self, pairs, mask=None, return_maps: bool = True):
        """Score an iterable of ``(reference, test)`` pairs; returns a list of
        ``(error_map, mean)`` (maps are ``None`` if ``return_maps`` is False)."""
        return [self.score(r, t, mask=mask, return_map=return_maps) for r, t in pairs]


# A few scorers kept for the functional interface, keyed by size/ppd/device.
_SCORERS: "OrderedDict[tuple, FlipScorer]" = OrderedDict()
_SCORERS_LOCK = threading.Lock()
_SCORERS_KEEP = 4


def _scorer(shape, ppd, device) -> FlipScorer:
    from ..device import get_context
    ctx = get_context(device)
    key = (tuple(shape[:2]), float(ppd), id(ctx))
    with _SCORERS_LOCK:
        scorer = _SCORERS.pop(key, None)
        if scorer is None:
            scorer = FlipScorer(shape, ppd, ctx)
        _SCORERS[key] = scorer
        while len(_SCORERS) > _SCORERS_KEEP:
            _SCORERS.popitem(last=False)
    return scorer


def flip(reference, test, ppd: float = DEFAULT_PPD, mask=None, device=None):
    """FLIP (LDR) error map and mean between a reference and a test image.

    Parameters
    ----------
    reference, test : array_like, shape (H, W, 3)
        sRGB images, ``uint8`` or float in [0, 1].
    ppd : float
        Pixels per degree (default 67.0206: 0.7 m from a 0.7 m, 3840-pixel
        monitor; see :func:`ppd_from_viewing`).
    mask : array_like of bool, shape (H, W), optional
        Restricts the mean to a region.
    device : None, str or DeviceContext
        OpenCL device (see :func:`pvgcl.device.get_context`).

    Returns
    -------
    error_map : ndarray, shape (H, W), float32
        Per-pixel FLIP in [0, 1] (0: no perceived difference).
    mean : float
        Mean over the image, or over ``mask``.
    """
    reference, test = as_pair(reference, test)
    mask = as_mask(mask, reference.shape)
    ppd = as_ppd(ppd)
    scorer = _scorer(reference.shape, ppd, device)
    return scorer._run(reference, test, mask, True)


def flip_batch(pairs, ppd: float = DEFAULT_PPD, mask=None, device=None, return_maps: bool = True):
    """FLIP for many ``(reference, test)`` pairs, reusing one device set-up per size.

    Returns
    -------
    list of (error_map or None, mean)
    """
    results = []
    ppd = as_ppd(ppd)
    for index, pair in enumerate(pairs):
        try:
            reference, test = pair
        except (TypeError, ValueError):
            raise InputError(f"pairs[{index}] must be a (reference, test) pair") from None
        reference, test = as_pair(reference, test, (f"pairs[{index}][0]", f"pairs[{index}][1]"))
        pair_mask = as_mask(mask, reference.shape)
        scorer = _scorer(reference.shape, ppd, device)
        results.append(scorer._run(reference, test, pair_mask, return_maps))
    return results

