"""The grid levels of the multigrid solver and the V-cycle over them.

Every per-pixel field of a level is ``NCH`` padded planes (channel slowest;
see ``kernels/multigrid.cl``).  Coarse levels are cell-centred and halve the
sides (rounding up) down to :data:`COARSEST_SIDE`; a coarse cell is
Dirichlet if any of its children is.  The V-cycle is symmetric red-black
Gauss-Seidel: pre-smoothing red then black, the residual restricted by
``P^T`` (cell-centred bilinear prolongation ``P``), post-smoothing black
then red; the levels of at most :data:`TAIL_SIDE` cells a side run their
part of it in one work-group (``mg_tail``), the coarsest by a fixed number
of sweeps (so the preconditioner stays linear).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .contract import BLACK, FLOAT_BYTES, NCH, PADT, RED, TAIL_LEVELS

#: Coarsening stops once both sides are at most this many cells.
COARSEST_SIDE = 16
#: Symmetric red-black sweeps on the coarsest level (fixed: keeps M linear).
COARSEST_SWEEPS = 24
#: Levels whose sides are all at most this many cells run their part of the
#: V-cycle in one work-group kernel (``mg_tail``): as separate kernels they
#: cost mostly launch overhead.  At most TAIL_LEVELS levels qualify
#: (128 → 64 → 32 → 16).
TAIL_SIDE = 128
#: Work-items per work-group of the 2-D kernels; the shape is chosen per
#: level so that narrow coarse levels do not leave most work-items idle.
WG_SIZE = 64


def level_shapes(shape):
    """(H, W) of every level, finest first: halve (rounding up) to ``COARSEST_SIDE``.

    There are always at least two levels so that the finest level is a real
    V-cycle level.
    """
    shapes = [tuple(int(s) for s in shape)]
    while len(shapes) < 2 or max(shapes[-1]) > COARSEST_SIDE:
        h, w = shapes[-1]
        shapes.append(((h + 1) // 2, (w + 1) // 2))
    return shapes


def coarsen_dirichlet(dirichlet):
    """Coarse Dirichlet mask: a cell is Dirichlet if any of its 2×2 children is.

    Host statement of the rule that ``mg_coarsen`` applies on the device
    (the tests compare the two).
    """
    h, w = dirichlet.shape
    padded = np.zeros((h + (h & 1), w + (w & 1)), dtype=bool)
    padded[:h, :w] = dirichlet
    return padded.reshape(padded.shape[0] // 2, 2, padded.shape[1] // 2, 2).any(axis=(1, 3))


def free_over_degree(dirichlet, level):
    """The padded ``sd`` plane of a level: free/deg, 0 on Dirichlet and padding.

    Host statement of what ``mg_setup_sd`` computes on the device.
    """
    h, w = dirichlet.shape
    deg = np.full((h, w), 4.0, np.float32)
    deg[0, :] -= 1
    deg[-1, :] -= 1
    deg[:, 0] -= 1
    deg[:, -1] -= 1
    sd = np.zeros((h + 2 * PADT, level.P), np.float32)
    with np.errstate(divide="ignore"):
        inner = np.where(dirichlet | (deg == 0), 0.0, 1.0 / deg)
    rows, cols = level.index()
    sd[rows, cols] = inner
    return sd.ravel()


def roundup(n, m):
    """``n`` rounded up to a multiple of ``m``."""
    return (n + m - 1) // m * m


@dataclass
class Level:
    """One grid level: its size and padded planar device buffers."""

    H: int
    W: int
    vw: int
    sd: object = None        # float plane: free/deg, 0 on Dirichlet and padding
    r: object = None         # float, NCH planes: right-hand side of the level
    e: object = None         # float, NCH planes: correction
    e2: object = None        # float, NCH planes: half-sweep ping-pong
    w: object = None         # float plane: pull-push weights (coarse levels)
    dm: object = None        # uchar H*W: Dirichlet flags of the level
    wg: int = WG_SIZE        # work-items per work-group of the 2-D kernels

    @property
    def P(self):
        """Row pitch: left padding vw, whole vectors, at least one vector more."""
        return self.vw + roundup(self.W, self.vw) + self.vw

    @property
    def plane(self):
        return self.P * (self.H + 2 * PADT)

    def size(self, suffix="", pitch=True) -> dict:
        """The level's size as kernel arguments ``W, H, P`` + ``suffix``."""
        out = {"W" + suffix: self.W, "H" + suffix: self.H}
        if pitch:
            out["P" + suffix] = self.P
        return out

    def launch(self, per_item=None):
        """(global, local) sizes of a kernel with ``per_item`` pixels per work-item along x
        (default the vector width) and one row per work-item."""
        items = -(-self.W // (per_item or self.vw))
        lx = min(self.wg, 1 << max(items - 1, 0).bit_length())
        ly = self.wg // lx
        return (roundup(items, lx), roundup(self.H, ly)), (lx, ly)

    def index(self):
        """(row slice, column slice) of the image inside a padded plane."""
        return slice(PADT, self.H + PADT), slice(self.vw, self.vw + self.W)

    def rect(self, x0=0, y0=0) -> dict:
        """Byte origin and pitches of pixel (x0, y0) of the planes, for
        rectangular copies (``pyopencl.enqueue_copy``)."""
        return {"origin": ((self.vw + x0) * FLOAT_BYTES, y0 + PADT, 0),
                "pitches": (self.P * FLOAT_BYTES, self.plane * FLOAT_BYTES)}

    def buffers(self):
        """``(buffer, used size)`` of the level's float buffers."""
        return ((self.sd, self.plane), (self.w, self.plane), (self.r, NCH * self.plane),
                (self.e, NCH * self.plane), (self.e2, NCH * self.plane))


def allocate_levels(ctx, shape, vw, wg=WG_SIZE) -> list:
    """The levels of ``shape`` with zeroed device buffers (``vw`` pixels per
    work-item, ``wg`` work-items per work-group)."""
    levels = []
    for h, w in level_shapes(shape):
        lv = Level(h, w, vw, wg=wg)
        lv.sd = ctx.zeros(lv.plane, np.float32)
        lv.r = ctx.zeros(NCH * lv.plane, np.float32)
        lv.e = ctx.zeros(NCH * lv.plane, np.float32)
        lv.e2 = ctx.zeros(NCH * lv.plane, np.float32)
        lv.w = ctx.zeros(lv.plane, np.float32)
        lv.dm = ctx.zeros(h * w, np.uint8)
        levels.append(lv)
    return levels


def relaid_levels(ctx, shape, allocated) -> list:
    """The levels of a smaller ``shape`` laid out in the buffers of the
    ``allocated`` ones, their used part zeroed (the padding must be 0)."""
    shapes = level_shapes(shape)
    if len(shapes) < 3:
        raise InputError(f"shape {tuple(shape)} is too small to reshape to")
    levels = []
    for (h, w), old in zip(shapes, allocated):
        lv = Level(h, w, old.vw, wg=old.wg, sd=old.sd, r=old.r, e=old.e, e2=old.e2, w=old.w, dm=old.dm)
        for buf, size in lv.buffers():
            ctx.fill(buf[:size], 0)
        levels.append(lv)
    return levels


def build_masks(launcher, levels):
    """From the finest level's Dirichlet flags, the coarse levels' flags and
    every level's ``sd`` plane, on the device."""
    for a, b in zip([None] + levels[:-1], levels):
        if a is not None:
            launcher.launch("mg_coarsen", *b.launch(1), dm=a.dm, **a.size(pitch=False),
                            dmc=b.dm, **b.size("c", pitch=False))
        launcher.launch("mg_setup_sd", *b.launch(1), dm=b.dm, sd=b.sd, **b.size())


def pull_push(launcher, levels, x, down_to=0):
    """Replace ``x`` (the finest level's solution planes) on the free pixels
    by the pull-push fill of its Dirichlet values; or stop the push at level
    ``down_to``, leaving that level's filled colours in its ``e``."""
    def colours(l, lv):
        return (x, lv.sd) if l == 0 else (lv.e, lv.w)

    for l, (a, b) in enumerate(zip(levels[:-1], levels[1:])):
        c_a, w_a = colours(l, a)
        launcher.launch("mg_pull", *b.launch(a.vw // 2), c_a=c_a, w_a=w_a, finest=l == 0,
                        **a.size("a"), c_b=b.e, w_b=b.w, **b.size("b"))
    for l in range(len(levels) - 2, down_to - 1, -1):
        a, b = levels[l], levels[l + 1]
        c_a, w_a = colours(l, a)
        launcher.launch("mg_push", *a.launch(), c_a=c_a, w_a=w_a, finest=l == 0, **a.size(),
                        c_b=b.e, **b.size("c"), add=0)


def restrict_residual(emit, a, b, ctl):
    """Emit ``b.r = P^T (a.r - A a.e)``: the residual left by smoothing on
    level ``a``, restricted to the next coarser level ``b``."""
    emit("mg_residual", *a.launch(), e=a.e, s=a.e2, sd=a.sd, **a.size(), ctl=ctl)
    emit("mg_restrict", *b.launch(a.vw // 2), s=a.e2, **a.size(), rc=b.r, sdc=b.sd,
         **b.size("c"), ctl=ctl)


def coarse_cycle(levels, emit, ctl, reduce_wg):
    """Emit the V-cycle below ``levels[0]``: from the residual restricted into
    ``levels[1].r`` to the correction in ``levels[1].e``.

    ``emit(name, grid, local, **args)`` launches or records each kernel.
    """
    k = next(l for l in range(1, len(levels)) if max(levels[l].H, levels[l].W) <= TAIL_SIDE)
    down = list(zip(levels[1:k], levels[2:k + 1]))
    for a, b in down:
        emit("mg_smooth_pre", *a.launch(), r=a.r, e=a.e, sd=a.sd, **a.size(), ctl=ctl)
        restrict_residual(emit, a, b, ctl)
    tail(levels[k:], emit, ctl, reduce_wg)
    for a, b in reversed(down):
        emit("mg_prolong_red", *a.launch(), r=a.r, ec=b.e, e=a.e, sd=a.sd, **a.size(),
             **b.size("c"), ctl=ctl)
        emit("mg_sweep", *a.launch(), r=a.r, e_in=a.e, e_out=a.e2, sd=a.sd, **a.size(),
             colour=BLACK, ctl=ctl)
        emit("mg_sweep", *a.launch(), r=a.r, e_in=a.e2, e_out=a.e, sd=a.sd, **a.size(),
             colour=RED, ctl=ctl)


def tail(levels, emit, ctl, reduce_wg):
    """Emit ``mg_tail`` on ``levels`` (at most TAIL_LEVELS, the last the
    coarsest); unused slots repeat the last level's buffers."""
    slots = [levels[min(i, len(levels) - 1)] for i in range(TAIL_LEVELS)]
    buffers = {}
    for k, lv in enumerate(slots):
        buffers.update({f"r{k}": lv.r, f"e{k}": lv.e, f"t{k}": lv.e2, f"sd{k}": lv.sd})
    emit("mg_tail", (reduce_wg,), (reduce_wg,), **buffers, w=[lv.W for lv in slots],
         h=[lv.H for lv in slots], p=[lv.P for lv in slots], nlev=len(levels),
         sweeps=COARSEST_SWEEPS, ctl=ctl)
