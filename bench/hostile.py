"""Replay hostile inputs against the CLI (issue 13), each in its own process.

Generates crafted ``.pvg`` files, images and commands in a temporary folder,
runs every ``pvgcl`` command in a subprocess, and reports per case the exit
status, the error line, the child's peak RSS (``os.wait4``), the wall time,
whether an input changed and whether a temporary file leaked.  A case passes
when it exits 0 or 2 (with exactly one ``pvgcl: error:`` line), peaks under
``--max-rss`` MiB, changes no input and leaves no ``*.tmp``.  Also runs
``--kills`` ``kill -9`` trials of ``pvgcl vectorize`` and checks that the next
run leaves no temporary behind.

    python3 bench/hostile.py [--max-rss 2048] [--kills 10] [--only NAME]
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _manifest(**changes):
    base = {"format": "pvgcl.pvg", "version": 1, "width": 64, "height": 48,
            "curves": [], "regions": [], "fields": {}, "metadata": {}}
    base.update(changes)
    return base


def _zip(path, text, members=(), duplicate=False):
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("manifest.json", text)
        if duplicate:
            import warnings
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                zf.writestr("manifest.json", text)
        for name, data in members:
            zf.writestr(name, data)
    return path


def _curve(points):
    return {"points": points, "left": [0.5, 0.5, 0.5], "right": [0.2, 0.2, 0.2]}


def _region(polygon, laplacian=(1.0, 1.0, 1.0)):
    return {"polygon": polygon, "laplacian": list(laplacian), "kind": "highlight"}


def build_files(d: Path) -> dict:
    """Crafted inputs: name -> path."""
    import pvgcl
    files = {}

    def pvg_text(name, text, **kw):
        files[name] = _zip(d / f"{name}.pvg", text, **kw)

    def pvg(name, **changes):
        pvg_text(name, json.dumps(_manifest(**changes)))

    pvg("ok", curves=[_curve([[5, 5], [60, 40]])], regions=[_region([[10, 10], [30, 10], [30, 30]])])
    for x in ("1e6", "1e8", "1e12", "1e308"):
        pvg(f"far_curve_{x}", curves=[_curve([[5, 5], [float(x), 5]])])
    pvg("curves_100k", width=1024, height=1024,
        curves=[_curve([[i % 1000, i // 100 % 1000], [i % 1000 + 10, i // 100 % 1000 + 3]])
                for i in range(100_000)])
    pvg("curves_over_limit", curves=[_curve([[0, 0], [1, 1]])] * 100_001)
    for unit in ("{}", "[]", "0"):
        pvg_text(f"json_amplification_{unit}", "[" + (unit + ",") * 30_000_000 + unit + "]")
    pvg_text("manifest_250MB", "[" + "{}," * 83_000_000 + "{}]")
    for name, width in (("width_Infinity", "Infinity"), ("width_1e400", "1e400"),
                        ("width_10e309", "1" + "0" * 309), ("width_4301_digits", "1" * 4301),
                        ("width_true", "true"), ("width_1.0", "64.0"), ("width_string", '"64"'),
                        ("width_negative", "-64"), ("width_NaN", "NaN")):
        pvg_text(name, '{"format": "pvgcl.pvg", "version": 1, "width": ' + width +
                 ', "height": 48, "curves": []}')
    pvg("version_true", version=True)
    pvg("version_1.0", version=1.0)
    pvg("version_2", version=2)
    pvg_text("duplicate_entries", json.dumps(_manifest()), duplicate=True)
    pvg_text("metadata_5000_deep", json.dumps(_manifest())[:-1].replace(
        '"metadata": {}', '"metadata": ' + "[" * 5000 + "]" * 5000) + "}")
    for value in ("1e30", "1e308"):
        v = float(value)
        pvg(f"region_laplacian_{value}", regions=[_region([[1, 1], [9, 1], [1, 9]], (v, v, v))])
        pvg(f"region_polygon_{value}", regions=[_region([[1, 1], [v, 1], [1, 9]])])
        pvg(f"curve_colour_{value}", curves=[{"points": [[1, 1], [9, 9]], "left": [v, 0, 0],
                                              "right": [0, 0, 0]}])
    soft = {"kind": "highlight", "profile": "soft", "amplitude": [0.1, 0.1, 0.1]}
    pvg("soft_light_1e6_wide", regions=[dict(soft, polygon=[[0, 0], [1e6, 0], [0, 1e6]])])
    pvg("soft_light_feather_1e6", regions=[dict(soft, polygon=[[1, 1], [40, 1], [1, 40]],
                                                feather=1e6)])
    field = pvgcl.HierarchicalPVG(64, 48)
    field.set_field("fine", np.zeros((48, 64, 3)))
    pvgcl.save(field, d / "field.pvg")
    with zipfile.ZipFile(d / "field.pvg") as zf:
        manifest = json.loads(zf.read("manifest.json"))
        members = [(n, zf.read(n)) for n in zf.namelist() if n != "manifest.json"]
    for value in (1e30, 1e308):
        manifest["fields"]["fine"]["coefficient"] = value
        pvg_text(f"field_coefficient_{value:g}", json.dumps(manifest), members=members)
    pvgcl.save(pvgcl.HierarchicalPVG(8192, 8192), d / "empty_8192.pvg")
    files["empty_8192"] = d / "empty_8192.pvg"
    (d / "empty.pvg").write_bytes(b"")
    files["empty_file"] = d / "empty.pvg"
    (d / "random.pvg").write_bytes(random.Random(0).randbytes(5000))
    files["random_bytes"] = d / "random.pvg"
    ok = files["ok"].read_bytes()
    (d / "truncated.pvg").write_bytes(ok[: len(ok) // 2])
    files["truncated"] = d / "truncated.pvg"
    (d / "folder.pvg").mkdir()
    files["folder"] = d / "folder.pvg"
    files.update(_build_images(d))
    return files


def _build_images(d: Path) -> dict:
    """Crafted images: name -> path."""
    import cv2
    from PIL import Image

    files = {}
    rng = np.random.default_rng(0)
    photo = (rng.uniform(0, 1, (64, 64, 3)) * 255).astype(np.uint8)
    cv2.imwrite(str(d / "photo.png"), photo)
    files["photo"] = d / "photo.png"
    cv2.imwrite(str(d / "photo2.png"), photo[::-1])
    files["photo2"] = d / "photo2.png"
    Image.new("1", (8192, 8192)).save(d / "black_8192.png")
    files["black_8192"] = d / "black_8192.png"
    cv2.imwrite(str(d / "f32.tif"), rng.uniform(0, 1, (64, 64, 3)).astype(np.float32))
    files["float_tiff"] = d / "f32.tif"
    cv2.imwrite(str(d / "i32.tif"), (rng.uniform(0, 1, (64, 64, 3)) * 65535).astype(np.int32))
    files["int32_tiff"] = d / "i32.tif"
    cv2.imwrite(str(d / "i32big.tif"), np.full((64, 64, 3), 1 << 20, np.int32))
    files["int32_tiff_big"] = d / "i32big.tif"
    (d / "prev").mkdir()
    cv2.imwrite(str(d / "prev" / "dc.png"), photo)
    files["preview_user_dc"] = d / "prev" / "dc.png"
    (d / "edge_dir").mkdir()
    return files


def cases(d: Path, f: dict):
    """(name, argv) pairs."""
    out = []
    for name in f:
        if name.endswith(("photo", "photo2", "preview_user_dc")) or "tiff" in name or \
                name == "black_8192":
            continue
        out.append((f"info {name}", ["info", str(f[name])]))
    o = str(d / "out.png")
    out += [
        ("render empty_8192", ["render", str(f["empty_8192"]), "-o", o]),
        ("render curves_100k", ["render", str(f["curves_100k"]), "-o", o]),
        ("render far_curve_1e6", ["render", str(f["far_curve_1e6"]), "-o", o]),
        ("render soft_light_1e6_wide", ["render", str(f["soft_light_1e6_wide"]), "-o", o]),
        ("render soft_light_feather_1e6", ["render", str(f["soft_light_feather_1e6"]), "-o", o]),
    ]
    for scale in ("1e308", "32", "16", "inf", "nan", "-1", "0", "1e-308"):
        out.append((f"render --scale {scale}", ["render", str(f["ok"]), "-o", o, "--scale", scale]))
    for spec in ("a:b", ":", "0:0:0", "-1:-1", "99:0", "nosuchdevice"):
        out.append((f"render --device={spec}", ["render", str(f["ok"]), "-o", o, f"--device={spec}"]))
    for ppd in ("1e6", "3e5", "1e9", "0", "nan", "-5", "1"):
        out.append((f"metric --ppd {ppd}", ["metric", str(f["photo"]), str(f["photo2"]), "--ppd", ppd]))
    out += [
        ("svg in -o in", ["svg", str(f["ok"]), "-o", str(f["ok"])]),
        ("render in -o in", ["render", str(f["ok"]), "-o", str(f["ok"])]),
        ("metric --map ref", ["metric", str(f["photo"]), str(f["photo2"]), "--map", str(f["photo"])]),
        ("vectorize -o input", ["vectorize", str(f["photo"]), "-o", str(f["photo"])]),
        ("vectorize black_8192", ["vectorize", str(f["black_8192"]), "-o", str(d / "v.pvg")]),
        ("vectorize --preview over user dc.png",
         ["vectorize", str(f["preview_user_dc"]), "-o", str(d / "v.pvg"), "--preview", str(d / "prev")]),
        ("vectorize --preview over a user's dc.png",
         ["vectorize", str(f["photo"]), "-o", str(d / "v.pvg"), "--preview", str(d / "prev")]),
        ("vectorize --preview a file",
         ["vectorize", str(f["photo"]), "-o", str(d / "v.pvg"), "--preview", str(f["photo2"])]),
        ("vectorize --edge-model dir",
         ["vectorize", str(f["photo"]), "-o", str(d / "v.pvg"), "--edge-model", str(d / "edge_dir")]),
        ("vectorize float tiff", ["vectorize", str(f["float_tiff"]), "-o", str(d / "t.pvg")]),
        ("vectorize int32 tiff", ["vectorize", str(f["int32_tiff"]), "-o", str(d / "t.pvg")]),
        ("vectorize int32 tiff out of range", ["vectorize", str(f["int32_tiff_big"]), "-o", str(d / "t.pvg")]),
    ]
    return out


def _digest(paths):
    result = {}
    for p in paths:
        p = Path(p)
        if p.is_file():
            result[str(p)] = hashlib.sha256(p.read_bytes()).hexdigest()
    return result


#: Runs the CLI and, at exit, writes the process's peak RSS (KiB) to $HOSTILE_RSS.
_WRAPPER = ("import atexit, os, resource, sys\n"
            "atexit.register(lambda: open(os.environ['HOSTILE_RSS'], 'w').write(\n"
            "    str(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)))\n"
            "from pvgcl.cli import main\n"
            "sys.exit(main(sys.argv[1:]))\n")


def run_case(argv, env, timeout, rss_file: Path):
    """Exit status, stderr, peak RSS in MiB (nan if unknown), seconds."""
    rss_file.unlink(missing_ok=True)
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", _WRAPPER, *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=dict(env, HOSTILE_RSS=str(rss_file)))
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    seconds = time.perf_counter() - start
    try:
        peak = int(rss_file.read_text()) / 1024
    except (OSError, ValueError):
        peak = float("nan")
    return proc.returncode, err.decode(errors="replace"), peak, seconds


def kill_trials(d: Path, photo: Path, env, trials: int):
    leaked = 0
    rng = random.Random(1)
    for i in range(trials):
        target = d / f"kill{i}.pvg"
        proc = subprocess.Popen([sys.executable, "-m", "pvgcl", "vectorize", str(photo), "-o",
                                 str(target)], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, env=env)
        time.sleep(rng.uniform(1.5, 5.0))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        subprocess.run([sys.executable, "-m", "pvgcl", "vectorize", str(photo), "-o",
                        str(target)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                       env=env, check=False)
        leaked += sum(1 for p in d.iterdir() if p.name.startswith(f".kill{i}.pvg."))
    return leaked


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--max-rss", type=float, default=2048, help="MiB (default 2048)")
    parser.add_argument("--kills", type=int, default=10)
    parser.add_argument("--only", default=None, help="run the cases whose name contains this")
    parser.add_argument("--timeout", type=float, default=120)
    parser.add_argument("--build", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    if args.build:
        files = build_files(Path(args.build))
        Path(args.build, "files.json").write_text(json.dumps({k: str(v) for k, v in files.items()}))
        return 0
    with tempfile.TemporaryDirectory(prefix="pvgcl-hostile-") as tmp:
        d = Path(tmp)
        # built in another process: a child's peak RSS starts at its parent's
        subprocess.run([sys.executable, __file__, "--build", tmp], env=env, check=True)
        files = {k: Path(v) for k, v in json.loads((d / "files.json").read_text()).items()}
        failures = 0
        all_cases = [c for c in cases(d, files) if args.only is None or args.only in c[0]]
        print(f"{len(all_cases)} cases, files in {d} (largest {max(p.stat().st_size for p in files.values() if p.is_file()) / 1024:.0f} KiB)")
        print(f"{'case':<44} {'exit':>4} {'MiB':>6} {'s':>6}  result")
        for name, argv in all_cases:
            before = _digest(files.values())
            code, err, peak, seconds = run_case(argv, env, args.timeout, Path(tmp + ".rss"))
            lines = [line for line in err.strip().splitlines() if line]
            changed = [p for p, h in _digest(files.values()).items() if before.get(p) != h]
            leaked = [p.name for p in d.rglob("*.tmp")]
            ok = code in (0, 2) and (code == 0 or (len(lines) == 1 and lines[0].startswith("pvgcl: error:")))
            ok = ok and not changed and not leaked and not (peak > args.max_rss)
            failures += not ok
            shown = lines[-1] if lines else "ok"
            print(f"{name[:44]:<44} {code:>4} {peak:>6.0f} {seconds:>6.1f}  "
                  f"{'PASS' if ok else 'FAIL'} {shown[:110]}"
                  + (f" CHANGED {changed}" if changed else "") + (f" LEAKED {leaked}" if leaked else ""))
        if args.kills and args.only is None:
            leaked = kill_trials(d, files["photo"], env, args.kills)
            print(f"kill -9 trials: {args.kills}, temporaries left after the next run: {leaked}")
            failures += leaked > 0
        print(f"{failures} failing case(s)")
    Path(tmp + ".rss").unlink(missing_ok=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
