"""Device benchmark: ``pvgcl bench`` and the measuring code of ``bench/*.py``.

- :mod:`.measure`: wall-time medians, copy bandwidth, per-kernel profiles
  of the solver with its modelled memory traffic, render timings;
- :mod:`.peers`: scipy, pyamg and flip-evaluator timed on the same inputs;
- :mod:`.correctness`: the check every device passes before it is timed;
- :mod:`.suites`: the render, FLIP, vectorize and kernel suites per device;
- :mod:`.report`: the side-by-side table and saved runs (``--compare``);
- :mod:`.cli`: the ``pvgcl bench`` sub-command.
"""
from .correctness import check_device, check_flip, check_render
from .measure import Timing, copy_bandwidth, device_info, profile_solve, render_timings, timed
from .suites import SCHEMA, SCHEMA_VERSION, SUITES, Options, run_benchmark

__all__ = ["check_device", "check_flip", "check_render", "Timing", "copy_bandwidth", "device_info",
           "profile_solve", "render_timings", "timed", "SCHEMA", "SCHEMA_VERSION", "SUITES",
           "Options", "run_benchmark"]
