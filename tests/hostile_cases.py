"""Hostile-input helpers shared by the test_hostile*.py modules: .pvg containers built by hand,
the CLI's one-line errors, peak traced memory."""
from __future__ import annotations

import json
import tracemalloc
import zipfile

MiB = 1024 ** 2


class peak_memory:
    """Context manager: ``.peak`` is the largest traced allocation in bytes."""

    def __enter__(self):
        tracemalloc.start()
        return self

    def __exit__(self, *exc):
        self.peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return False


def one_line_error(capsys, code):
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, err
    assert len(err) == 1 and err[0].startswith("pvgcl: error: "), err
    return err[0]


def write_pvg(path, manifest, extra=(), raw_manifest=None):
    """A .pvg zip with ``manifest`` (a dict, or ``raw_manifest`` bytes) and extra members."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        zf.writestr("manifest.json", raw_manifest if raw_manifest is not None
                    else json.dumps(manifest))
        for name, data in extra:
            zf.writestr(name, data)
    return path


def manifest_with(**changes):
    base = {"format": "pvgcl.pvg", "version": 1, "width": 64, "height": 48,
            "curves": [], "regions": [], "fields": {}, "metadata": {}}
    base.update(changes)
    return base


def curve_entry(points, colour=(0.5, 0.5, 0.5)):
    return {"points": points, "left": list(colour), "right": list(colour)}


def region_entry(polygon, laplacian=(1.0, 1.0, 1.0)):
    return {"polygon": polygon, "laplacian": list(laplacian), "kind": "highlight"}

