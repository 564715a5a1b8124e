"""Portrait photo → hierarchical Poisson vector graphic (paper §3–5).

>>> from skimage import data
>>> from pvgcl.vectorization import vectorize
>>> pvg = vectorize(data.astronaut())          # doctest: +SKIP

:class:`Vectorizer` is the pipeline object (device context, per-stage
timings, device buffers, progress callback); :func:`vectorize` runs it once.
See :mod:`pvgcl.vectorization.pipeline` for the stages and for how the three
levels compose.
"""
from .fields import TopFields, nearest_fill, top_fields
from .pipeline import STAGES, Intermediates, Vectorizer
from .regions import MAX_REGIONS, RegionSpec, add_regions, extract_regions


def vectorize(image, retouched=None, parsing=None, edge_model=None, device=None,
              return_intermediates=False):
    """Vectorize a portrait into a :class:`~pvgcl.model.HierarchicalPVG`.

    Parameters
    ----------
    image : path or array_like
        H×W×3 portrait (uint8, uint16 or float in [0, 1]) or an image file.
    retouched : path or array_like, optional
        A retouched version of the same size; default: automatic retouch.
    parsing : path or array_like, optional
        CelebAMask-HQ label map (ids 0–18, any size); default: :func:`pvgcl.parse_face`.
    edge_model : path or onnxruntime.InferenceSession, optional
        ONNX edge network for the DC mask.
    device : None, str or DeviceContext, optional
    return_intermediates : bool
        Also return the :class:`Intermediates` (all stage images and timings).

    Returns
    -------
    HierarchicalPVG, or (HierarchicalPVG, Intermediates)

    Raises
    ------
    pvgcl.InputError
        For unusable inputs, with the message of :func:`pvgcl.io.images.read_image`.
    """
    return Vectorizer(device=device, edge_model=edge_model).run(
        image, retouched=retouched, parsing=parsing, return_intermediates=return_intermediates)


__all__ = ["vectorize", "Vectorizer", "Intermediates", "STAGES", "extract_regions",
           "add_regions", "RegionSpec", "MAX_REGIONS", "top_fields", "TopFields", "nearest_fill"]
