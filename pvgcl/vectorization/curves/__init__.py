"""Diffusion curves from probability edges (paper §4): trace, colour, label.

- :mod:`.tracing`: thin the edge pixels and walk them into pixel chains.
- :mod:`.simplification`: Douglas–Peucker of geometry and colours together.
- :mod:`.sides`: the boundary colours on both sides of a curve.
- :mod:`.selection`: which curves to keep (saliency, the face's allowance)
  and their labels from the parsing map.
- :mod:`.extract`: :func:`extract_curves` composes them into
  :class:`CurveSpec` curves; :func:`add_curves` puts them into a PVG.
"""
from .extract import (MASK_LEVEL, MASK_MIN_RUN, MASK_REACH, CurveSpec, add_curves, anchor_curve,
                      extract_curves, trace_curves)
from .selection import (FACE_COMPONENT_FRACTION, FACE_EXTRA_BUDGET, FACE_IDS, FACE_INSET_FRACTION,
                        FACE_INTERIOR_BOOST, FACE_MIN_LENGTH_FRACTION, FACE_MIN_LENGTH_PX,
                        FACE_NEAR_BOOST, FACE_NEAR_FRACTION, LENGTH_BUDGET, MIN_LENGTH_FRACTION,
                        MIN_LENGTH_PX, FaceSaliency, default_min_length, face_saliency)
from .sides import gradient_magnitude, side_colors
from .simplification import COLOR_TOLERANCE, GEOMETRY_TOLERANCE, simplify
from .tracing import Chain, chain_length, skeleton, trace_chains

__all__ = ["COLOR_TOLERANCE", "Chain", "CurveSpec", "FACE_COMPONENT_FRACTION",
           "FACE_EXTRA_BUDGET", "FACE_IDS", "FACE_INSET_FRACTION", "FACE_INTERIOR_BOOST",
           "FACE_MIN_LENGTH_FRACTION", "FACE_MIN_LENGTH_PX", "FACE_NEAR_BOOST",
           "FACE_NEAR_FRACTION", "FaceSaliency", "GEOMETRY_TOLERANCE", "LENGTH_BUDGET",
           "MASK_LEVEL", "MASK_MIN_RUN", "MASK_REACH", "MIN_LENGTH_FRACTION", "MIN_LENGTH_PX",
           "add_curves", "anchor_curve", "chain_length", "default_min_length", "extract_curves",
           "face_saliency", "gradient_magnitude", "side_colors", "simplify", "skeleton",
           "trace_chains", "trace_curves"]
