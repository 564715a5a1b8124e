"""Expression and geometry editing: deform a PVG by moving handles.

:func:`deform` moves handles (source → target points), interpolates a smooth,
invertible, local displacement between them (:mod:`.displacement`: a
thin-plate spline faded out away from the handles, checked for folding) and
moves every primitive through it (:mod:`.geometry`):

- curves move through the map, subdivided where it bends them;
- region polygons (and their extracted ``origin``) move the same way;
- the top level is regenerated for the moved geometry: the images the fields
  encode (their potentials, :mod:`pvgcl.regrid`) are warped by the inverse
  map, their Laplacians taken again and the curve-pixel offsets recomputed
  against the moved curves.  Base + top of the result renders the original
  render warped, so nothing of the old geometry stays behind (no flap, seam,
  ghost or tint).

With ``residual_model`` the residual field is generated from the deformed
curves instead, as the paper does with pix2pixHD (§5.2): see
:func:`generate_residual` for the tensor contract.
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..regrid import Remap
from .displacement import handle_displacement
from .geometry import remap_pvg

#: Channels of a residual model's input: the DC image (rPR′), or the DC
#: image of the masked curves and the mask (rPR″).
RESIDUAL_INPUT_CHANNELS = (3, 4)


def deform(pvg, source_points, target_points, *, stiffness=0.0, radius=None, fine="warp",
           residual_model=None):
    """Deform a PVG so that the handles move from ``source_points`` to ``target_points``.

    Parameters
    ----------
    pvg : HierarchicalPVG
        Left untouched.
    source_points, target_points : (K, 2) array_like
        Handle positions ``(x, y)`` in pixels, inside the image; K from one
        to several hundred (e.g. a grid sampled from a displacement you have).
    stiffness : float ≥ 0
        0: every handle lands exactly on its target (to the lattice's
        ~0.1 px); larger: a smoother field that approaches the targets.
    radius : float, optional
        Distance in pixels from the handles' convex hull over which the
        displacement fades to zero (default: 10 % of the image's smaller
        side, or 4× the largest handle motion if more; see
        :mod:`pvgcl.edit.displacement`).
    fine : {"warp", "drop"}
        The fine-detail field (fPR) follows the warp, or is dropped.
    residual_model : path or onnxruntime.InferenceSession, optional
        Generate the residual field (rPR′/rPR″) from the deformed curves
        with this network instead of warping it (:func:`generate_residual`).

    Returns
    -------
    HierarchicalPVG
        The deformed copy; ``metadata["edits"]`` records the deformation.

    Raises
    ------
    InputError
        Mismatched lengths, handles outside the image, a displacement that
        folds (not invertible), a residual model of the wrong shape.
    """
    disp = handle_displacement(pvg.shape, source_points, target_points, stiffness=stiffness,
                               radius=radius)
    session = None
    if residual_model is not None:
        from ..vectorization.dcmask import onnx_session
        session = onnx_session(residual_model, "residual model")
        _input_channels(session)            # a wrong model fails before any work
    moves = bool(np.any(disp.forward))
    out = remap_pvg(pvg, disp.map_points if moves else np.copy,
                    Remap(*disp.inverse_maps()) if moves else None, fine=fine)
    if session is not None and "residual" in out.fields:
        old = out.fields["residual"]
        out.set_field("residual", generate_residual(out, session), boundary=old.boundary,
                      enabled=old.enabled, coefficient=old.coefficient)
    edits = list(out.metadata.get("edits", []))
    edits.append({"deform": {"handles": int(len(np.asarray(source_points))),
                             "stiffness": float(stiffness),
                             "residual_model": residual_model is not None, "fine": fine}})
    out.metadata["edits"] = edits
    return out


def _input_channels(session) -> int:
    inputs = session.get_inputs()
    shape = list(inputs[0].shape) if len(inputs) == 1 else []
    if len(shape) != 4 or shape[1] not in RESIDUAL_INPUT_CHANNELS:
        raise InputError(f"residual model must take one 1×3×H×W (DC image) or 1×4×H×W (DC "
                         f"image and mask) input, it takes "
                         f"{[list(i.shape) for i in inputs]}")
    return shape[1]


def generate_residual(pvg, model) -> np.ndarray:
    """The residual field (rPR′ or rPR″) of a PVG from its curves, by an ONNX network.

    Tensor contract (float32, NCHW, N = 1, H×W the PVG's size; a model may
    declare H and W dynamic or fixed to that size):

    - **input** ``1×3×H×W``: the DC image, the base level rendered from all
      curves, RGB in [0, 1] (the paper's rPR′); or ``1×4×H×W``: the DC image
      of the curves in the DC mask I_m (``curve.in_mask``) and, as the fourth
      channel, that mask (1 on their curve pixels, else 0) (rPR″);
    - **output** (the first) ``1×3×H×W``: the residual Laplacian rPR in the
      renderer's convention (``Σ neighbours − deg·u`` per pixel, colour
      units), as :mod:`pvgcl.vectorization.fields` computes ``ΔI_rh``.

    Parameters
    ----------
    pvg : HierarchicalPVG
    model : path or onnxruntime.InferenceSession

    Returns
    -------
    (H, W, 3) float32

    Raises
    ------
    InputError
        The file is missing or not ONNX, the input is not 1×{3,4}×H×W (of
        this size), or the output is not 1×3×H×W finite numbers.
    """
    from ..model import HierarchicalPVG
    from ..rasterize import rasterize_base
    from ..renderer import render
    from ..vectorization.dcmask import onnx_session

    session = onnx_session(model, "residual model")
    channels = _input_channels(session)
    h, w = pvg.shape
    declared = session.get_inputs()[0].shape
    for axis, size in ((2, h), (3, w)):
        if isinstance(declared[axis], int) and declared[axis] not in (size, -1):
            raise InputError(f"residual model input is {declared}, the PVG is {h}×{w}")
    source = pvg
    if channels == 4:
        source = HierarchicalPVG(width=w, height=h)
        for c in pvg.curves:
            if c.in_mask:
                source.add_curve(c.points, c.left, c.right, label=c.label)
    planes = [render(source, levels="dc")] if source.curves else [np.zeros((h, w, 3), np.float32)]
    if channels == 4:
        planes.append(rasterize_base(source)[0][..., None].astype(np.float32))
    x = np.ascontiguousarray(np.concatenate(planes, axis=2).transpose(2, 0, 1)[None],
                             dtype=np.float32)
    try:
        out = session.run(None, {session.get_inputs()[0].name: x})[0]
    except Exception as exc:
        raise InputError(f"residual model failed on a 1×{channels}×{h}×{w} input ({exc})") from None
    out = np.asarray(out)
    if out.shape != (1, 3, h, w):
        raise InputError(f"residual model must return 1×3×{h}×{w} (the rPR Laplacian), "
                         f"it returns {list(out.shape)}")
    if not np.isfinite(out).all():
        raise InputError("residual model returned NaN or infinite values")
    return np.ascontiguousarray(out[0].transpose(1, 2, 0), dtype=np.float32)
