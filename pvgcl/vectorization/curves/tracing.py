"""Ordered pixel chains of an edge mask: thin, cut at junctions, walk.

The edge pixels are thinned to one pixel, the staircase corners thinning
leaves are removed (so every chain pixel has at most two neighbours), the
skeleton is cut at its junctions (crossing number ≥ 3) and each piece is
walked into an ordered pixel chain.  Chain ends adjacent to a junction take
the junction pixel, so curves meet instead of leaving gaps colour could leak
through.  Pieces that return to their start are loops.
"""
from __future__ import annotations

import itertools
from typing import NamedTuple

import cv2
import numpy as np

#: 8-neighbour offsets (dy, dx), clockwise from north; 4-neighbours at even k.
OFFSETS = ((-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1))
#: Masks with more 2×2 blocks than this fraction of their pixels are thick:
#: they are thinned by Zhang–Suen before the sparse clean-up.
THICK_FRACTION = 0.05


#: Staircase corners (first 4-neighbour, second 4-neighbour, opposite
#: diagonal) as OFFSETS indices (:func:`_prune_staircases`).
_CORNERS = ((0, 2, 5), (2, 4, 7), (4, 6, 1), (6, 0, 3))


def _ring_codes(pad: np.ndarray, ys: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """The 8-bit ring code of each pixel ``(ys, xs)`` of a padded mask (no
    pixel on its border): bit k is the neighbour ``OFFSETS[k]``.  The masks
    traced are sparse, so codes of their set pixels cost a fraction of
    whole-image neighbour planes."""
    code = np.zeros(len(ys), np.uint8)
    for k, (dy, dx) in enumerate(OFFSETS):
        code |= pad[ys + dy, xs + dx].view(np.uint8) << np.uint8(k)
    return code


def _ring_table(rule) -> np.ndarray:
    """``rule(bits)`` of each of the 256 ring codes (``bits[k]``: neighbour k set)."""
    return np.array([rule([bool(code >> k & 1) for k in range(8)]) for code in range(256)])


#: Per ring code: set neighbours; background→foreground transitions around
#: the ring (the crossing number); whether it is a staircase corner (both
#: 4-neighbours of a corner set, its opposite diagonal clear).
_RING_COUNT = _ring_table(sum)
_RING_CROSSINGS = _ring_table(lambda b: sum(not b[k] and b[(k + 1) % 8] for k in range(8)))
_RING_STAIRCASE = _ring_table(lambda b: any(b[a] and b[c] and not b[o] for a, c, o in _CORNERS))


def _prune_staircases(skel: np.ndarray) -> np.ndarray:
    """Remove corner pixels whose two 4-neighbours already touch diagonally.

    A pixel with, e.g., its north and east neighbours set is redundant when
    its south-west neighbour is clear: every other neighbour touches north or
    east.  Candidates are re-checked and removed in four passes, one per
    pixel-parity class (row % 2, col % 2): pixels of one class are never
    8-neighbours, so removing them together cannot disconnect a chain.
    """
    pad = np.pad(skel, 1)
    ys, xs = np.nonzero(pad)
    corner = _RING_STAIRCASE[_ring_codes(pad, ys, xs)]
    if not corner.any():
        return skel.copy()
    ys, xs = ys[corner], xs[corner]
    parity = ((ys - 1) % 2) * 2 + ((xs - 1) % 2)      # of the unpadded pixel
    for cls in range(4):
        y, x = ys[parity == cls], xs[parity == cls]
        remove = _RING_STAIRCASE[_ring_codes(pad, y, x)]
        pad[y[remove], x[remove]] = False
    return pad[1:-1, 1:-1]


def _component_count(bits) -> int:
    """8-connected components of the set pixels of a ring (``bits[k]``:
    neighbour ``OFFSETS[k]`` set): ring neighbours k, k±1 touch, and so do
    the 4-neighbours k, k±2 (north and east are diagonal neighbours of each
    other)."""
    seen, count = set(), 0
    for start in (k for k in range(8) if bits[k]):
        if start in seen:
            continue
        count += 1
        stack = [start]
        while stack:
            k = stack.pop()
            if k in seen:
                continue
            seen.add(k)
            steps = (1, -1, 2, -2) if k % 2 == 0 else (1, -1)
            stack.extend((k + d) % 8 for d in steps if bits[(k + d) % 8])
    return count


#: Per ring code: 8-connected components of its set pixels.
_RING_COMPONENTS = _ring_table(_component_count)
#: The ring-code bits of the four 4-neighbours.
_FOUR_NEIGHBOURS = np.uint8(0b01010101)


def _thin_sparse(mask: np.ndarray, max_passes: int = 64) -> np.ndarray:
    """Thin the thick spots of a mostly one-pixel-wide mask.

    Only pixels of fully set 2×2 blocks are candidates, so a clean NMS map
    costs a handful of sparse lookups.  A candidate is removed when it is a
    simple point (its set ring neighbours form one 8-connected piece and it
    has a clear 4-neighbour) and not an end (≥ 2 neighbours); the four
    pixel-parity classes are removed in turn (same-class pixels are never
    neighbours, so simultaneous removals keep the topology).  Repeats until
    no 2×2 block is left or nothing changes.
    """
    pad = np.pad(mask.astype(bool), 1)
    for _ in range(max_passes):
        block = pad[:-1, :-1] & pad[1:, :-1] & pad[:-1, 1:] & pad[1:, 1:]
        if not block.any():
            break
        cand = np.zeros_like(pad)
        cand[:-1, :-1] |= block
        cand[1:, :-1] |= block
        cand[:-1, 1:] |= block
        cand[1:, 1:] |= block
        ys, xs = np.nonzero(cand)
        parity = (ys % 2) * 2 + (xs % 2)
        changed = False
        for cls in range(4):
            sel = parity == cls
            y, x = ys[sel], xs[sel]
            y, x = y[pad[y, x]], x[pad[y, x]]
            code = _ring_codes(pad, y, x)    # candidates are inside the padding
            border = (code & _FOUR_NEIGHBOURS) != _FOUR_NEIGHBOURS
            remove = (_RING_COMPONENTS[code] == 1) & (_RING_COUNT[code] >= 2) & border
            if remove.any():
                pad[y[remove], x[remove]] = False
                changed = True
        if not changed:
            break
    return pad[1:-1, 1:-1]


def skeleton(mask) -> np.ndarray:
    """One-pixel-wide, staircase-free skeleton of a binary mask, (H, W) bool.

    Masks that are thin already except for a few thick spots (NMS edges) are
    thinned sparsely; anything thicker goes through Zhang–Suen
    (``cv2.ximgproc.thinning``) first.
    """
    m = np.asarray(mask).astype(bool)
    if not m.any():
        return m.copy()
    block = m[:-1, :-1] & m[1:, :-1] & m[:-1, 1:] & m[1:, 1:]
    if block.sum() > THICK_FRACTION * m.sum():
        m = cv2.ximgproc.thinning(m.astype(np.uint8) * 255,
                                  thinningType=cv2.ximgproc.THINNING_ZHANGSUEN) > 0
    return _prune_staircases(_thin_sparse(m))


class Chain(NamedTuple):
    """One traced chain: ``pixels`` (N, 2) int ``[row, col]`` in walking
    order; ``closed`` says that the last pixel touches the first (a loop;
    the first pixel is not repeated)."""

    pixels: np.ndarray
    closed: bool


#: Neighbour visiting order, as OFFSETS indices: 4-neighbours first so that
#: walks prefer straight steps and chain ends prefer straight junctions.
_STRAIGHT_FIRST = (0, 2, 4, 6, 1, 3, 5, 7)


def trace_chains(mask) -> list:
    """Ordered pixel chains of a binary edge mask.

    Parameters
    ----------
    mask : (H, W) bool array_like

    Returns
    -------
    list of Chain
        ``(pixels, closed)`` per chain (see :class:`Chain`).
    """
    skel = skeleton(mask)
    if not skel.any():
        return []
    pad = np.pad(skel, 1)
    rows, cols = np.nonzero(pad)
    code = _ring_codes(pad, rows, cols)
    at_junction = (_RING_CROSSINGS[code] >= 3) | (_RING_COUNT[code] >= 4)
    jpad = np.zeros_like(pad)
    jpad[rows[at_junction], cols[at_junction]] = True
    pad[jpad] = False                     # the skeleton less its junctions, padded
    ys, xs = rows[~at_junction], cols[~at_junction]
    if len(ys) == 0:
        return []
    pieces = _walk(pad, ys, xs)
    # All pieces at once: one (row, col) array sliced per piece; loops are
    # pieces of > 2 pixels whose ends touch; open pieces' ends take an
    # adjacent junction pixel (4-neighbours first).
    lengths = np.fromiter((len(piece) for piece in pieces), np.int64, len(pieces))
    flat = np.fromiter(itertools.chain.from_iterable(pieces), np.int64, int(lengths.sum()))
    rc_all = np.stack([ys[flat] - 1, xs[flat] - 1], axis=1)
    ends = np.cumsum(lengths)
    starts = ends - lengths
    head, tail = rc_all[starts], rc_all[ends - 1]
    closed = (lengths > 2) & (np.abs(head - tail).max(axis=1) <= 1)
    h_found, h_hit = _adjacent_junction(jpad, head, closed)
    t_found, t_hit = _adjacent_junction(jpad, tail, closed)
    chains = []
    for p_i in range(len(pieces)):
        parts = [rc_all[starts[p_i]:ends[p_i]]]
        if h_found[p_i]:
            parts.insert(0, h_hit[p_i:p_i + 1])
        if t_found[p_i]:
            parts.append(t_hit[p_i:p_i + 1])
        rc = np.vstack(parts) if len(parts) > 1 else parts[0].copy()
        chains.append(Chain(rc, bool(closed[p_i])))
    return chains


def _walk(pad: np.ndarray, ys: np.ndarray, xs: np.ndarray) -> list:
    """Walk the set pixels ``(ys, xs)`` of a padded junction-free skeleton
    into pieces (lists of pixel numbers): from the ends first, then the
    loops that are left."""
    m = len(ys)
    index = np.full(pad.shape, -1, np.int64)
    index[ys, xs] = np.arange(m)
    nbrs = np.stack([index[ys + OFFSETS[k][0], xs + OFFSETS[k][1]] for k in _STRAIGHT_FIRST],
                    axis=1)
    valid_first = np.argsort(nbrs < 0, axis=1, kind="stable")
    nbrs = np.take_along_axis(nbrs, valid_first, axis=1)
    deg = (nbrs >= 0).sum(axis=1)
    first, second = nbrs[:, 0].tolist(), nbrs[:, 1].tolist()
    visited = bytearray(m)

    def follow(start):
        path = [start]
        visited[start] = 1
        cur = start
        while True:
            a, b = first[cur], second[cur]
            if a >= 0 and not visited[a]:
                cur = a
            elif b >= 0 and not visited[b]:
                cur = b
            else:
                return path
            visited[cur] = 1
            path.append(cur)

    pieces = []
    for s in itertools.chain(np.nonzero(deg <= 1)[0].tolist(), range(m)):
        if not visited[s]:
            pieces.append(follow(s))
    return pieces


def _adjacent_junction(jpad: np.ndarray, end: np.ndarray, closed: np.ndarray):
    """Per chain end ``[row, col]``: whether a junction pixel of the padded
    junction mask ``jpad`` touches it (never for loops) and that pixel."""
    found = np.zeros(len(end), bool)
    hit = np.zeros_like(end)
    for k in _STRAIGHT_FIRST:
        dy, dx = OFFSETS[k]
        new = ~found & jpad[end[:, 0] + 1 + dy, end[:, 1] + 1 + dx]
        hit[new] = end[new] + (dy, dx)
        found |= new
    return found & ~closed, hit


def chain_length(points: np.ndarray, closed: bool = False) -> float:
    """Length in pixels of a polyline (closed: including the closing segment)."""
    p = np.asarray(points, np.float64)
    if closed and len(p) > 1:
        p = np.vstack([p, p[:1]])
    return float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0


def chain_lengths(chains) -> np.ndarray:
    """:func:`chain_length` of every :class:`Chain` at once, (n,) float64.

    Summed in another order than :func:`chain_length` sums one chain, so
    the two agree to float rounding (relative 1e-13 for any real chain),
    not bit for bit: use it to rule chains out, with a margin.
    """
    if not chains:
        return np.zeros(0)
    sizes = np.fromiter((len(c.pixels) for c in chains), np.int64, len(chains))
    pts = np.concatenate([c.pixels for c in chains]).astype(np.float64)
    ends = np.cumsum(sizes)
    starts = ends - sizes
    steps = np.hypot(*np.diff(pts, axis=0).T)
    steps[ends[:-1] - 1] = 0.0                      # no step from one chain to the next
    total = np.concatenate([[0.0], np.cumsum(steps)])
    lengths = total[ends - 1] - total[starts]
    closed = np.fromiter((c.closed for c in chains), bool, len(chains)) & (sizes > 1)
    gap = pts[ends[closed] - 1] - pts[starts[closed]]
    lengths[closed] += np.hypot(gap[:, 0], gap[:, 1])
    return lengths
