"""The vectorization pipeline: a portrait photo → a hierarchical PVG.

Stages (names as in :attr:`Vectorizer.timings`)
-----------------------------------------------
``read``          validate ``I`` (and ``I_r``, the label map) with :mod:`pvgcl.io.images`
``parsing``       CelebAMask-HQ label map: given, or :func:`parse_face`
``skin``          soft skin mask (retouch area and region support)
``illumination``  highlight image ``I_h`` and shadow image ``I_s`` (paper §3.2)
``retouch``       ``I_r``: given (e.g. an FFHQR retouch), or :func:`auto_retouch`
``compensate``    ``I_rh = I_r + ε·I_h`` (Eq. 6), ``I_h`` weighted by the skin mask
``edges``         probability edges of ``I_rh``
``dc_mask``       the illumination-free edge mask ``I_m`` (§4)
``curves``        diffusion curves → base level
``rasterize``     the curves' Dirichlet pixels and colours
``regions``       hPR / sPR → middle level (§5.1, :mod:`.regions`)
``fields``        fPR / rPR → top level (§5.2, :mod:`.fields`)

How the levels compose (defined in :mod:`pvgcl.rasterize`)
----------------------------------------------------------
- base + top reproduces the photo: the top fields are the Laplacians of the
  photo (fPR + rPR) plus colour offsets on the curve pixels, so every pixel
  renders as in the photo (:mod:`.fields`).
- base + middle (no top) renders the curves with the regions' domes: the
  clip-art look of the paper's Fig. 4e.
- DC + rPR renders ``I_rh``: the retouched portrait with its light (fine
  details off, Table 1).
- all levels: the residual field already holds the highlights and shadows,
  so each extracted region is added with ``origin=`` its extracted state and
  the renderer subtracts the origin's pattern when it renders the regions
  together with the residual.  An unedited PVG therefore still renders the
  photo, and a light edit (a region's strength, opacity, shape, removal)
  acts on the photo-real render by exactly the difference it makes.

The :class:`Vectorizer` keeps its OpenCL context (kernels compiled once, so
a second portrait is faster) and, after a run, the device buffers of each
level in :attr:`Vectorizer.buffers` (the base level's Dirichlet mask and
values and the top level's fields, planar ``C×H×W`` float32) for callers that
render or post-process on the device.
"""
from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..device import get_context
from ..errors import InputError
# the stages' cores, for images validated once by the read stage (see _skin)
from ..illumination import _highlights_and_shadows
from .._validate import VECTORIZE_BYTES_PER_PIXEL, check_job_memory
from ..io.images import image_shape, read_image, read_label_map
from ..model import HierarchicalPVG
from ..primitive import freeze
from ..rasterize import rasterize_base
from . import curves, dcmask, edges
from .compensate import _compensated
from .fields import top_fields
from .parsing import parse_checked
from .regions import add_regions, extract_regions
from .retouch import _auto_retouch, _mask_from_parsing

#: The stages in the order they run.
STAGES = ("read", "parsing", "skin", "illumination", "retouch", "compensate", "edges",
          "dc_mask", "curves", "rasterize", "regions", "fields")
#: A soft skin mask above this is skin for the region support.
SKIN_THRESHOLD = 0.5


class _DeviceLevel(Mapping):
    """One level of :attr:`Vectorizer.buffers`: name → ``pyopencl.array.Array``.

    Each buffer is uploaded the first time it is looked up (then kept), so a
    run whose caller never touches the buffers spends nothing on them.
    """

    def __init__(self, ctx, sources: dict):
        self._ctx = ctx
        self._sources = dict(sources)   # name -> callable returning the host array
        self._arrays: dict = {}

    def __getitem__(self, name):
        arr = self._arrays.get(name)
        if arr is None:
            arr = self._ctx.to_device(self._sources[name]())
            self._arrays[name] = arr
        return arr

    def __iter__(self):
        return iter(self._sources)

    def __len__(self):
        return len(self._sources)

    def __repr__(self):
        return f"{type(self).__name__}({sorted(self._sources)})"


@dataclass
class Intermediates:
    """Everything the pipeline computed, for inspection and previews.

    All images are float32 in [0, 1] on the input's H×W grid.

    Attributes
    ----------
    image : (H, W, 3)          the input ``I``
    labels : (H, W) uint8      CelebAMask-HQ label ids (given or coarse)
    skin : (H, W)              soft skin mask
    highlight, shadow : (H, W) ``I_h`` and ``I_s``
    retouched : (H, W, 3)      ``I_r``
    image_rh : (H, W, 3)       ``I_rh`` (read-only: the residual field's potential)
    eps : float                highlight strength ε of Eq. 6
    edges : EdgeMap            probability edges of ``I_rh``
    dc_mask : (H, W)           ``I_m``
    curve_specs, region_specs : the extracted primitives before insertion
    dirichlet : (H, W) bool    rasterized curve pixels
    values : (H, W, 3)         their colours
    fields : TopFields         the top-level fields (Laplacians and curve-pixel offsets)
    timings : dict             seconds per stage
    pvg : HierarchicalPVG      the PVG the stages fill in
    """

    image: np.ndarray = None
    labels: np.ndarray = None
    skin: np.ndarray = None
    highlight: np.ndarray = None
    shadow: np.ndarray = None
    retouched: np.ndarray = None
    image_rh: np.ndarray = None
    eps: float = 0.0
    edges: object = None
    dc_mask: np.ndarray = None
    curve_specs: list = field(default_factory=list)
    region_specs: list = field(default_factory=list)
    dirichlet: np.ndarray = None
    values: np.ndarray = None
    fields: object = None
    timings: dict = field(default_factory=dict)
    pvg: HierarchicalPVG = None


class Vectorizer:
    """Portrait → :class:`~pvgcl.model.HierarchicalPVG`, stage by stage.

    Parameters
    ----------
    device : None, str or DeviceContext, optional
        OpenCL device (see :func:`pvgcl.device.get_context`).
    edge_model : path or onnxruntime.InferenceSession, optional
        ONNX edge network for the DC mask (paper §4's DexiNed); without it the
        mask comes from the face parsing and the illumination maps.
    progress : callable, optional
        ``progress(stage_name, fraction)`` after every stage, ``fraction`` in
        (0, 1]; for long dataset runs.
    face_model, face_detector : path, optional
        Face-parsing ONNX and YuNet detector ONNX for
        :func:`~pvgcl.vectorization.parsing.parse_face` (both optional).

    Attributes
    ----------
    ctx : DeviceContext
    timings : dict
        Seconds per stage of the last :meth:`run` (plus ``"total"``).
    buffers : dict
        Device buffers of the last run by level: ``{"base": {"mask",
        "values"}, "top": {"fine", "residual"}}`` (``pyopencl.array.Array``,
        planar ``C×H×W`` float32; the mask is ``H×W`` uint8).  Each level is
        a read-only mapping; a buffer is uploaded on its first lookup.

    Examples
    --------
    >>> from skimage import data
    >>> vec = Vectorizer()
    >>> pvg, inter = vec.run(data.astronaut(), return_intermediates=True)  # doctest: +SKIP
    >>> sorted(vec.timings)[:3]                                           # doctest: +SKIP
    ['compensate', 'curves', 'dc_mask']
    """

    def __init__(self, device=None, edge_model=None, progress=None, face_model=None,
                 face_detector=None):
        self.ctx = get_context(device)
        self.edge_model = edge_model
        self.face_model = face_model
        self.face_detector = face_detector
        if progress is not None and not callable(progress):
            raise InputError("progress must be a callable progress(stage_name, fraction)")
        self.progress = progress
        self.timings: dict = {}
        self.buffers: dict = {}

    # ------------------------------------------------------------------
    def _stage(self, name, fn, *args):
        start = time.perf_counter()
        result = fn(*args)
        self.timings[name] = self.timings.get(name, 0.0) + time.perf_counter() - start
        if self.progress is not None:
            self.progress(name, (STAGES.index(name) + 1) / len(STAGES))
        return result

    def run(self, image, retouched=None, parsing=None, return_intermediates=False):
        """Vectorize one portrait.

        Parameters
        ----------
        image : path or array_like
            The portrait ``I`` (anything :func:`pvgcl.io.images.read_image`
            accepts: H×W×3 uint8/uint16/float in [0, 1], or a file).
        retouched : path or array_like, optional
            A retouched version ``I_r`` of the same size (e.g. an artist's
            FFHQR retouch); default: :func:`auto_retouch`.
        parsing : path or array_like, optional
            CelebAMask-HQ face-parsing label map (any size, resized with
            nearest neighbour); default: :func:`~.parsing.parse_face`.
        return_intermediates : bool
            Also return the :class:`Intermediates`.

        Returns
        -------
        pvg : HierarchicalPVG
            Curves, at most :data:`~pvgcl.vectorization.regions.MAX_REGIONS`
            regions and the ``"fine"`` and ``"residual"`` fields;
            ``pvg.metadata["vectorizer"]`` records ε, the DC pixel ratio and
            the timings.
        intermediates : Intermediates, only with ``return_intermediates``

        Raises
        ------
        InputError
            For an unusable image, retouch or label map (the message names
            which and why).
        """
        self.timings = {}
        self.buffers = {}
        t0 = time.perf_counter()
        inter = self._stage("read", _read_inputs, image, retouched, parsing)
        given = {"parsing": parsing is not None, "retouch": retouched is not None}
        steps = (("parsing", self._parsing), ("skin", self._skin),
                 ("illumination", self._illumination), ("retouch", self._retouch),
                 ("compensate", self._compensate), ("edges", self._edges),
                 ("dc_mask", self._dc_mask), ("curves", self._curves),
                 ("rasterize", self._rasterize), ("regions", self._regions),
                 ("fields", self._fields))
        for name, step in steps:
            if given.get(name):     # the caller supplied this stage's result
                self.timings[name] = 0.0
            else:
                self._stage(name, step, inter)
        self.timings["total"] = time.perf_counter() - t0
        inter.timings = dict(self.timings)
        pvg = inter.pvg
        pvg.metadata["vectorizer"] = {
            "eps": float(inter.eps),
            # the mean of the bool mask, as numpy's mean gives it (count / pixels, float64)
            "dc_pixel_ratio": np.count_nonzero(inter.dirichlet) / inter.dirichlet.size,
            "retouched": "given" if retouched is not None else "auto",
            "parsing": "given" if parsing is not None else ("model" if self.face_model else "built-in"),
            "edge_model": self.edge_model is not None,
            "device": self.ctx.name,
            "timings_s": {k: round(v, 4) for k, v in self.timings.items()},
        }
        if not return_intermediates:
            return pvg
        return pvg, inter

    # ------------------------------------------------------------ stages
    # The read stage validates the image, the retouch and the label map once;
    # the skin, illumination, retouch and compensation stages take them as
    # they are (the public functions would check and copy each again, ~4 ms
    # per 1 Mpx image each), as read-only views: none may change them.
    def _parsing(self, inter):
        inter.labels = parse_checked(inter.image, model=self.face_model,
                                     detector=self.face_detector)

    def _skin(self, inter):
        inter.skin = _mask_from_parsing(read_label_map(inter.labels, inter.image.shape))

    def _illumination(self, inter):
        inter.highlight, inter.shadow = _highlights_and_shadows(_frozen(inter.image))

    def _retouch(self, inter):
        inter.retouched = _auto_retouch(_frozen(inter.image), inter.skin, None,
                                        inter.highlight)

    def _compensate(self, inter):
        # The retouch only acts on the skin, so only there were highlights
        # removed to be put back; elsewhere I_h responds to eyes, teeth and
        # background, and adding it would brighten them (I_r = I there).
        inter.image_rh, inter.eps = _compensated(
            _frozen(inter.image), _frozen(inter.retouched),
            (inter.highlight * np.asarray(inter.skin)).astype(np.float32, copy=False)[:, :, None])

    def _edges(self, inter):
        inter.edges = edges.probability_edges(inter.image_rh, ctx=self.ctx)

    def _dc_mask(self, inter):
        inter.dc_mask = dcmask.dc_mask(inter.image_rh, inter.highlight, inter.shadow,
                                       parsing=inter.labels, edge_model=self.edge_model,
                                       ctx=self.ctx)

    def _curves(self, inter):
        specs = curves.extract_curves(inter.image_rh, inter.edges, inter.dc_mask, inter.labels)
        if not specs:  # a featureless image: a PVG needs at least one curve
            specs = [curves.anchor_curve(inter.image_rh)]
        curves.add_curves(inter.pvg, specs)
        inter.curve_specs = specs

    def _rasterize(self, inter):
        mask, values = rasterize_base(inter.pvg)
        self.buffers["base"] = _DeviceLevel(self.ctx, {
            "mask": lambda: mask.astype(np.uint8),
            "values": lambda: np.moveaxis(values, 2, 0),
        })
        inter.dirichlet, inter.values = mask, values

    def _regions(self, inter):
        specs = extract_regions(inter.image, support=np.asarray(inter.skin) > SKIN_THRESHOLD,
                                labels=inter.labels, ctx=self.ctx)
        add_regions(inter.pvg, specs)
        inter.region_specs = specs

    def _fields(self, inter):
        # I_rh becomes the residual field's potential: read-only from here on,
        # so that the field keeps it without a copy (12 MB at 1 Mpx)
        freeze(inter.image_rh)
        top = top_fields(inter.image, inter.image_rh, inter.dirichlet, inter.values)
        top.add_to(inter.pvg)
        self.buffers["top"] = _DeviceLevel(self.ctx, {
            "fine": lambda: np.moveaxis(top.fine, 2, 0),
            "residual": lambda: np.moveaxis(top.residual, 2, 0),
        })
        inter.fields = top


def _frozen(array: np.ndarray) -> np.ndarray:
    """A read-only view of ``array``."""
    view = array.view()
    view.flags.writeable = False
    return view


def _read_inputs(image, retouched, parsing) -> Intermediates:
    """The validated inputs: the portrait, the given retouch and label map
    (None when not given) and an empty PVG of the portrait's size."""
    check_job_memory(image_shape(image), VECTORIZE_BYTES_PER_PIXEL, "vectorizing")
    img = read_image(image)
    ret = None
    if retouched is not None:
        ret = read_image(retouched)
        if ret.shape != img.shape:
            raise InputError(f"the retouched image is {ret.shape[1]}×{ret.shape[0]}, "
                             f"the portrait {img.shape[1]}×{img.shape[0]}; they must match")
    labels = None if parsing is None else np.asarray(read_label_map(parsing, img.shape[:2]))
    height, width = img.shape[:2]
    return Intermediates(image=img, retouched=ret, labels=labels,
                         pvg=HierarchicalPVG(width=width, height=height))
