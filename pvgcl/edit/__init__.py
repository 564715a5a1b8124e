"""Edits that span primitives: semantic colour transfer, recolouring, geometry.

Each edit takes a :class:`~pvgcl.model.HierarchicalPVG` and returns a new one;
the input is left untouched.
"""
from .deform import deform, generate_residual
from .geometry import transform
from .landmarks import LANDMARK_NAMES, landmarks
from .expression import open_eyes, raise_brows, smile
from .transfer import transfer_colors
from .recolor import recolor, parse_color
