"""The contract between the solver's host code and ``kernels/multigrid.cl``.

The layout constants are declared here once and passed to the OpenCL
compiler as ``-D`` defines (:func:`build_options`); the kernel argument lists
are declared here once too (:data:`SIGNATURES`), and launches bind their
arguments by name (:meth:`Signature.bind`), so that nothing else in the host
code knows an argument's position.  ``tests/test_solver.py`` checks the
signatures against the kernel source.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

try:
    import pyopencl as cl
    import pyopencl.array as cla
    import pyopencl.cltypes as cltypes
except Exception:  # pragma: no cover - device.get_context reports it
    cl = cla = cltypes = None

#: Layout shared with the kernels (each becomes ``-DNAME=value``).
LAYOUT = {
    "NCH": 3,           # channels, solved together; planes are channel slowest
    "PADT": 1,          # zero rows above and below each plane
    "NPART": 8,         # partial values per work-item: 3 sums, pad, 3 maxima, pad
    "PART_MAX": 4,      # where the maxima start in a work-item's partials
    "TAIL_LEVELS": 4,   # level slots of mg_tail (its signature has four)
    # the CG scalar block `cg` (floats): per channel r.z, alpha, beta, the
    # multigrid error estimate max |z| and p.Ap
    "CG_RZ": 0, "CG_ALPHA": 3, "CG_BETA": 6, "CG_ERR": 9, "CG_PQ": 12, "CG_SIZE": 16,
    # the control block `ctl` (ints): done flag, iterations (x updates),
    # whether the stop was by tolerance, V-cycles run
    "CTL_DONE": 0, "CTL_ITER": 1, "CTL_CONVERGED": 2, "CTL_VCYCLES": 3, "CTL_SIZE": 4,
}
NCH = LAYOUT["NCH"]
PADT = LAYOUT["PADT"]
NPART = LAYOUT["NPART"]
TAIL_LEVELS = LAYOUT["TAIL_LEVELS"]
CG_ERR, CG_SIZE = LAYOUT["CG_ERR"], LAYOUT["CG_SIZE"]
CTL_DONE, CTL_ITER = LAYOUT["CTL_DONE"], LAYOUT["CTL_ITER"]
CTL_CONVERGED, CTL_VCYCLES, CTL_SIZE = (LAYOUT["CTL_CONVERGED"], LAYOUT["CTL_VCYCLES"],
                                        LAYOUT["CTL_SIZE"])
#: Bytes of one value of the planes (float32).
FLOAT_BYTES = np.dtype(np.float32).itemsize
#: The ``colour`` argument of mg_sweep.
RED, BLACK = 0, 1


def build_options(vector_width: int, reduce_work_group: int) -> tuple:
    """The OpenCL build options of ``kernels/multigrid.cl``: the layout, the
    pixels per work-item ``VW`` and the size ``RED_WG`` of the one-work-group
    kernels."""
    return tuple(f"-D{name}={value}" for name, value in LAYOUT.items()) + (
        f"-DVW={int(vector_width)}", f"-DRED_WG={int(reduce_work_group)}")


def _tail_buffers() -> str:
    return " ".join(f"r{k}* e{k}* t{k}* sd{k}*" for k in range(TAIL_LEVELS))


#: Kernel arguments, in order: ``name`` is an int, ``name:float`` a float,
#: ``name:int4`` four ints, ``name*`` a buffer.
SIGNATURES_TEXT = {
    "mg_reduce_partials": "part* n nvalues part2* ctl*",
    "mg_setup_sd": "dm* sd* W H P",
    "mg_coarsen": "dm* W H dmc* Wc Hc",
    "mg_load_guess": "x* guess* W H P",
    "mg_scatter_dirichlet": "x* index* values* n W H P",
    "mg_init_residual": "x* f* sd* r* W H P",
    "mg_unpack": "x* out* W H P lo:float hi:float",
    "mg_pull": "c_a* w_a* finest Wa Ha Pa c_b* w_b* Wb Hb Pb",
    "mg_restrict_f": "f* W H fc* Wc Hc",
    "mg_push": "c_a* w_a* finest W H P c_b* Wc Hc Pc add",
    "mg_smooth_pre": "r* e* sd* W H P ctl*",
    "mg_sweep": "r* e_in* e_out* sd* W H P colour ctl*",
    "mg_residual": "e* s* sd* W H P ctl*",
    "mg_restrict": "s* W H P rc* sdc* Wc Hc Pc ctl*",
    "mg_prolong_red": "r* ec* e* sd* W H P Wc Hc Pc ctl*",
    "mg_sweep_dot": "r* e_in* e_out* sd* W H P part* ctl*",
    "mg_tail": _tail_buffers() + " w:int4 h:int4 p:int4 nlev sweeps ctl*",
    "mg_cg_direction": "z* p_in* p_out* q* x* sd* W H P cg* part* ctl*",
    "mg_cg_update": "r_in* q* r_out* z* sd* W H P cg* ctl*",
    "mg_cg_finish": "x* p0* p1* W H P cg* ctl*",
    "mg_cg_beta": "part* ngroups cg* ctl* tol:float max_iter",
    "mg_cg_alpha": "part* ngroups cg* ctl*",
}


@dataclass(frozen=True)
class Arg:
    """One kernel argument: ``kind`` is "int", "float", "int4" or "buffer"."""

    name: str
    kind: str

    def convert(self, value):
        """``value`` as the kernel takes it (device arrays give their buffer)."""
        if self.kind == "buffer":
            return value.data if cla is not None and isinstance(value, cla.Array) else value
        if self.kind == "int":
            return np.int32(value)
        if self.kind == "float":
            return np.float32(value)
        return cltypes.make_int4(*value)


class Signature:
    """The argument list of one kernel, for binding arguments by name."""

    def __init__(self, name: str, text: str):
        self.name = name
        self.args = tuple(_parse_arg(token) for token in text.split())
        self.position = {a.name: i for i, a in enumerate(self.args)}

    @property
    def names(self) -> tuple:
        return tuple(a.name for a in self.args)

    def bind(self, values: dict) -> list:
        """The argument list of ``values`` (every argument, by name)."""
        missing = [a.name for a in self.args if a.name not in values]
        extra = sorted(set(values) - set(self.position))
        if missing or extra:
            raise TypeError(f"{self.name}: missing arguments {missing}, unknown {extra}")
        return [a.convert(values[a.name]) for a in self.args]

    def bind_one(self, name: str, value):
        """``(position, converted value)`` of one argument."""
        i = self.position[name]
        return i, self.args[i].convert(value)


def _parse_arg(token: str) -> Arg:
    if token.endswith("*"):
        return Arg(token[:-1], "buffer")
    name, _, kind = token.partition(":")
    return Arg(name, kind or "int")


#: Signature of every kernel of ``kernels/multigrid.cl`` by name.
SIGNATURES = {name: Signature(name, text) for name, text in SIGNATURES_TEXT.items()}
