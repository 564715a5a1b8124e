"""Preview panels of a vectorized portrait (paper Fig. 1 and Fig. 4).

:func:`write_previews` renders the levels one combination at a time with one
warm :class:`pvgcl.Renderer` and writes each panel as a PNG plus one labelled
contact sheet, ``contact_sheet.png``:

=================  ==========================================================
``original``       the input photo
``dc``             base level only (diffusion curves)
``dc_hpr``         DC + highlight regions
``dc_spr``         DC + shadow regions
``base_middle``    DC + all regions: the clip-art look (Fig. 4e)
``dc_fpr``         DC + fine details (Fig. 4f)
``dc_rpr``         DC + residuals: the retouched portrait (Fig. 4g, Table 1)
``base_top``       DC + both fields: the reconstruction (Fig. 4h)
``light_edit``     all levels with highlights ×2 and shadows ×½ (Fig. 1)
``primitives``     curves coloured by semantic label, regions outlined
                   (highlights yellow, shadows blue, holes dashed), over
                   the faded photo
=================  ==========================================================

With ``intermediates`` the pipeline's own images are written too
(``highlight``, ``shadow``, ``retouched``, ``image_rh``, ``dc_mask``) and
shown in a second row of the sheet.
"""
from __future__ import annotations

import os

import cv2
import numpy as np

from .._validate import check_not_input, gray_to_rgb
from ..errors import InputError
from ..io.atomic import atomic_write

#: Panels of the sheet: (file stem, label, levels for the renderer).
RENDER_PANELS = (
    ("dc", "DC", "dc"),
    ("dc_hpr", "DC+hPR", "dc+hpr"),
    ("dc_spr", "DC+sPR", "dc+spr"),
    ("base_middle", "base+middle", "base+middle"),
    ("dc_fpr", "DC+fPR", "dc+fpr"),
    ("dc_rpr", "DC+rPR (retouched)", "dc+rpr"),
    ("base_top", "base+top", "base+top"),
)
#: Panels of the pipeline's intermediate images: stem, label, attribute of
#: Intermediates, whether to stretch the contrast.
INTERMEDIATE_PANELS = (("highlight", "I_h (highlights)", "highlight", 1),
                       ("shadow", "I_s (shadows)", "shadow", 1),
                       ("retouched", "I_r (retouched)", "retouched", 0),
                       ("image_rh", "I_rh", "image_rh", 0),
                       ("dc_mask", "I_m (DC mask)", "dc_mask", 0))
#: Every file name a preview folder receives.
PREVIEW_FILES = tuple(f"{stem}.png" for stem in
                      ("original", *(p[0] for p in RENDER_PANELS), "light_edit", "primitives",
                       *(p[0] for p in INTERMEDIATE_PANELS), "contact_sheet"))
#: The list of files pvgcl wrote into a preview folder: only these it replaces.
PREVIEW_MARKER = ".pvgcl-previews"
#: Strength factors of the light-editing demo panel.
LIGHT_EDIT_HIGHLIGHT = 2.0
LIGHT_EDIT_SHADOW = 0.5
#: Longest side of one tile of the contact sheet, in pixels.
TILE_SIDE = 320
#: Label strip height on each tile, in pixels.
LABEL_HEIGHT = 26
#: Overlay colours (RGB) per curve label; others get a stable hash colour.
LABEL_COLOURS = {
    "skin": (255, 140, 60), "hair": (150, 80, 255), "eye": (0, 220, 255),
    "brow": (120, 60, 20), "nose": (255, 60, 160), "lip": (255, 0, 0),
    "mouth": (200, 0, 60), "ear": (255, 200, 0), "neck": (0, 160, 80),
    "cloth": (80, 80, 255), "background": (128, 128, 128),
}
REGION_COLOURS = {"highlight": (255, 230, 0), "shadow": (0, 90, 255)}


def _u8(image) -> np.ndarray:
    return (np.clip(np.asarray(image, dtype=np.float32), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def _label_colour(label) -> tuple:
    if label in LABEL_COLOURS:
        return LABEL_COLOURS[label]
    seed = sum(map(ord, str(label))) if label else 0
    rng = np.random.default_rng(seed)
    return tuple(int(v) for v in rng.integers(40, 256, 3))


def primitives_overlay(pvg, image, thickness=None) -> np.ndarray:
    """The base and middle primitives drawn over the faded photo.

    Parameters
    ----------
    pvg : HierarchicalPVG
    image : (H, W, 3) float array in [0, 1], the PVG's grid

    Returns
    -------
    (H, W, 3) uint8 RGB
    """
    h, w = pvg.height, pvg.width
    base = _u8(0.35 + 0.4 * gray_to_rgb(image))
    canvas = np.ascontiguousarray(base)
    if thickness is None:
        thickness = max(1, round(max(h, w) / 512))
    shift = 4
    one = 1 << shift

    def fixed(points):
        return np.rint(np.asarray(points) * one).astype(np.int32).reshape(-1, 1, 2)

    for curve in pvg.curves:
        colour = _label_colour(curve.label)
        cv2.polylines(canvas, [fixed(curve.points)], curve.closed, colour, thickness,
                      lineType=cv2.LINE_AA, shift=shift)
    for region in pvg.regions:
        colour = REGION_COLOURS.get(region.kind, (255, 255, 255))
        cv2.polylines(canvas, [fixed(region.polygon)], True, colour, 2 * thickness,
                      lineType=cv2.LINE_AA, shift=shift)
        for hole in region.holes:
            pts = fixed(hole)
            for i in range(0, len(pts), 2):  # dashed: every other edge
                a, b = pts[i, 0], pts[(i + 1) % len(pts), 0]
                cv2.line(canvas, tuple(int(v) for v in a), tuple(int(v) for v in b), colour,
                         thickness, lineType=cv2.LINE_AA, shift=shift)
    return canvas


def _tile(image_u8: np.ndarray, label: str) -> np.ndarray:
    h, w = image_u8.shape[:2]
    factor = TILE_SIDE / max(h, w)
    size = (max(1, round(w * factor)), max(1, round(h * factor)))
    tile = cv2.resize(image_u8, size, interpolation=cv2.INTER_AREA if factor < 1 else cv2.INTER_LINEAR)
    out = np.full((TILE_SIDE + LABEL_HEIGHT, TILE_SIDE, 3), 255, np.uint8)
    out[LABEL_HEIGHT:LABEL_HEIGHT + tile.shape[0], :tile.shape[1]] = tile
    cv2.putText(out, label, (6, LABEL_HEIGHT - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1,
                lineType=cv2.LINE_AA)
    return out


def contact_sheet(tiles, columns=5) -> np.ndarray:
    """Arrange ``(label, uint8 RGB image)`` pairs in a labelled grid."""
    cells = [_tile(img, label) for label, img in tiles]
    blank = np.full_like(cells[0], 255)
    rows = []
    for start in range(0, len(cells), columns):
        row = cells[start:start + columns]
        row += [blank] * (columns - len(row))
        rows.append(np.hstack(row))
    return np.vstack(rows)


def _light_edit(pvg, renderer):
    """All levels with the regions' strengths changed, then restored.

    The warm renderer sees the middle level's change counter move and
    re-rasterizes only that level.
    """
    changed = []
    for region in pvg.regions:
        factor = LIGHT_EDIT_HIGHLIGHT if region.kind == "highlight" else LIGHT_EDIT_SHADOW
        changed.append((region, region.laplacian.copy()))
        region.scale_laplacian(factor)
    try:
        return renderer.render(levels="all")
    finally:
        for region, lap in changed:
            region.set_laplacian(lap)


def check_preview_folder(out_dir, inputs=()) -> None:
    """Refuse a preview folder that would lose a file, before any work is done.

    The panels (:data:`PREVIEW_FILES`) may replace only files an earlier
    preview wrote (listed in :data:`PREVIEW_MARKER`), never an input or a
    user's own ``dc.png``.

    Raises
    ------
    InputError
        If ``out_dir`` is a file, cannot be created (missing parent), or holds
        a file named like a panel that pvgcl did not write, or an input.
    """
    folder = os.fspath(out_dir)
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise InputError(f"preview folder {folder!r} is a file, not a folder")
    parent = os.path.dirname(os.path.abspath(folder))
    if not os.path.isdir(folder) and not os.path.isdir(parent):
        raise InputError(f"cannot create preview folder {folder!r}: {parent!r} does not exist")
    ours = _previews_written(folder)
    for name in PREVIEW_FILES:
        path = os.path.join(folder, name)
        check_not_input(path, inputs, "preview panel")
        if os.path.lexists(path) and name not in ours:
            raise InputError(f"preview folder {folder!r} already holds {name}, which pvgcl did "
                             "not write; choose an empty folder")


def _previews_written(folder) -> set:
    try:
        with open(os.path.join(folder, PREVIEW_MARKER), encoding="utf-8") as handle:
            return set(handle.read().split())
    except (OSError, UnicodeDecodeError):
        return set()


def write_previews(pvg, image, out_dir, intermediates=None, device=None) -> dict:
    """Write the preview panels and the labelled contact sheet.

    Parameters
    ----------
    pvg : HierarchicalPVG
    image : path or array_like
        The input photo (same size as the PVG).
    out_dir : path
        Folder to write into; created if missing.
    intermediates : Intermediates, optional
        The pipeline's images, added as extra panels.
    device : optional
        OpenCL device for the renders.

    Returns
    -------
    dict
        Panel stem → path written (``"contact_sheet"`` included).
    """
    from .. import Renderer
    from ..io.images import read_image, write_image

    photo = read_image(image)
    if photo.shape[:2] != pvg.shape:
        raise InputError(f"the photo is {photo.shape[1]}×{photo.shape[0]}, the PVG "
                         f"{pvg.width}×{pvg.height}; previews need the same size")
    check_preview_folder(out_dir, [image])
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create preview folder {str(out_dir)!r}: {exc}") from None
    atomic_write(os.path.join(out_dir, PREVIEW_MARKER),
                 lambda handle: handle.write("\n".join(PREVIEW_FILES).encode() + b"\n"))
    renderer = Renderer(pvg, device=device)
    written = {}
    tiles = []

    def emit(stem, label, img_u8):
        path = os.path.join(out_dir, f"{stem}.png")
        write_image(path, img_u8)
        written[stem] = path
        tiles.append((label, img_u8))

    emit("original", "original", _u8(photo))
    for stem, label, levels in RENDER_PANELS:
        emit(stem, label, _u8(renderer.render(levels=levels)))
    emit("light_edit", "light edit (hPR x2, sPR x0.5)", _u8(_light_edit(pvg, renderer)))
    emit("primitives", f"primitives ({len(pvg.curves)} DC, {len(pvg.regions)} PR)",
         primitives_overlay(pvg, photo))
    if intermediates is not None:
        for stem, label, attr, stretch in INTERMEDIATE_PANELS:
            data = getattr(intermediates, attr, None)
            if data is None:
                continue
            data = gray_to_rgb(data)
            if stretch and data.max() > 0:
                # The maps are faint on skin; stretch to their 99.5th percentile.
                data = data / max(float(np.quantile(data, 0.995)), 1e-6)
            emit(stem, label, _u8(data))
    sheet_path = os.path.join(out_dir, "contact_sheet.png")
    write_image(sheet_path, contact_sheet(tiles))
    written["contact_sheet"] = sheet_path
    return written
