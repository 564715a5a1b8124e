"""pvgcl — hierarchical Poisson vector graphics for portraits, on any OpenCL device.

The package follows the paper "Hierarchical Vectorization for Portrait Images"
(Fu, Liu, Hou, He): a portrait becomes diffusion curves (base level),
highlight/shadow Poisson regions (middle level) and per-pixel Laplacian fields
(top level), rendered by solving Δu = f with u fixed on the curve pixels.
"""
from .errors import PVGError, PVGFormatError, InputError, DeviceError
from .model import HierarchicalPVG, Curve, Region, Field
from .rasterize import rasterize, DiscreteSystem, parse_levels

__version__ = "0.1.0"


def __getattr__(name):
    # Heavier pieces load on first use so `import pvgcl` stays fast and the
    # data model works even where OpenCL is broken.
    if name in ("render", "Renderer"):
        from . import renderer
        return getattr(renderer, name)
    if name in ("save", "load", "export_svg"):
        from .io import pvgfile, svg
        return {"save": pvgfile.save, "load": pvgfile.load, "export_svg": svg.export_svg}[name]
    if name in ("read_image", "write_image"):
        from .io import images
        return getattr(images, name)
    if name in ("vectorize", "Vectorizer"):
        from . import vectorization
        return getattr(vectorization, name)
    if name == "parse_face":
        from .vectorization.parsing import parse_face
        return parse_face
    if name in ("transfer_colors", "recolor"):
        from . import edit
        return getattr(edit, name)
    if name == "metrics":
        import importlib
        return importlib.import_module(".metrics", __name__)
    raise AttributeError(f"module 'pvgcl' has no attribute {name!r}")


__all__ = ["HierarchicalPVG", "Curve", "Region", "Field", "rasterize", "DiscreteSystem",
           "parse_levels", "render", "Renderer", "save", "load", "export_svg", "vectorize",
           "Vectorizer",
           "read_image", "write_image", "parse_face", "transfer_colors", "recolor",
           "metrics", "PVGError", "PVGFormatError", "InputError", "DeviceError"]
