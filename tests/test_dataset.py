"""Dataset runs (`pvgcl batch`, pvgcl.dataset): bad files, resume after kill -9, Dask."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from skimage import data

import pvgcl
from pvgcl.dataset import vectorize_dataset
from pvgcl.dataset.inputs import assign_outputs, expand_inputs, find_companion

ROOT = Path(__file__).resolve().parents[1]
SIDE = 64  # small portraits keep each run to seconds


def _portrait(seed):
    image = cv2.resize(data.astronaut(), (SIDE, SIDE), interpolation=cv2.INTER_AREA)
    return np.roll(image, 3 * seed, axis=1)  # distinct images


def _folder(tmp_path, n=2, bad=True):
    folder = tmp_path / "photos"
    (folder / "sub").mkdir(parents=True)
    names = []
    for i in range(n):
        name = f"p{i}.png" if i % 2 == 0 else f"sub/p{i}.png"
        cv2.imwrite(str(folder / name), _portrait(i)[:, :, ::-1])
        names.append(name)
    if bad:
        ok, jpeg = cv2.imencode(".jpg", _portrait(9))
        (folder / "broken.jpg").write_bytes(jpeg.tobytes()[:400])   # corrupt
        (folder / "fake.png").write_text("not an image")             # a text file named .png
        (folder / "notes.txt").write_text("dataset notes")           # not an image suffix
        cv2.imwrite(str(folder / "tiny.png"), np.zeros((8, 8, 3), np.uint8))  # too small
    return folder, names


def _records(out):
    lines = (out / "report.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines]


def _base_top_error(pvg_path, image):
    pvg = pvgcl.load(pvg_path)
    return np.abs(pvgcl.render(pvg, levels="base+top") - image / 255.0).max()


def test_batch_records_bad_files_and_vectorizes_the_rest(tmp_path, capsys):
    from pvgcl.cli import main
    folder, names = _folder(tmp_path)
    out = tmp_path / "out"
    retouched = tmp_path / "retouched"
    retouched.mkdir()
    cv2.imwrite(str(retouched / "p0.jpg"), cv2.GaussianBlur(_portrait(0), (0, 0), 1)[:, :, ::-1])
    status = main(["batch", str(folder), "-o", str(out), "--workers", "1", "--quiet",
                   "--retouched-dir", str(retouched), "--render", "base"])
    assert status == 1  # some failed
    rows = {Path(r["input"]).name: r for r in _records(out) if "input" in r}
    assert rows["broken.jpg"]["status"] == "failed" and "truncated or corrupt" in rows["broken.jpg"]["error"]
    assert rows["fake.png"]["status"] == "failed" and "not a readable image" in rows["fake.png"]["error"]
    assert rows["notes.txt"]["status"] == "skipped"
    assert rows["tiny.png"]["status"] == "failed" and "at least 16 pixels" in rows["tiny.png"]["error"]
    for i, name in enumerate(names):
        row = rows[Path(name).name]
        assert row["status"] == "ok" and row["error"] is None
        assert row["output"] == str(out / Path(name).with_suffix(".pvg"))  # mirrored
        assert row["bytes"] == os.path.getsize(row["output"]) and row["curves"] > 0
        assert set(row["timings"]) >= {"read", "curves", "fields", "save", "total"}
        assert 0 < row["dc_pct"] < 100 and row["device"]
        # the output is the photo: base + top renders it
        assert _base_top_error(row["output"], _portrait(i)) <= 1 / 255
        assert row["retouched"] == ("given" if i == 0 else "auto")
        render = cv2.imread(str(Path(row["output"]).with_suffix(".base.png")))
        assert render.shape == (SIDE, SIDE, 3)
    summary = _records(out)[-1]["summary"]
    assert summary["counts"] == {"ok": 2, "exists": 0, "failed": 3, "skipped": 1}
    assert sorted(g["count"] for g in summary["errors"]) == [1, 1, 1]
    assert not (out / "broken.pvg").exists() and not (out / "fake.pvg").exists()


def _temporary_files(folder):
    return [p for p in Path(folder).rglob(".*.tmp")]


def _start_batch(folder, out, wait_for):
    """`pvgcl batch` in a subprocess, returned once ``wait_for`` images are done."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    run = subprocess.Popen([sys.executable, "-m", "pvgcl", "batch", str(folder), "-o", str(out),
                            "--workers", "1", "--quiet"], env=env, stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        report = out / "report.jsonl"
        if report.exists() and report.read_text().count('"ok"') >= wait_for:
            break
        time.sleep(0.05)
    return run


def test_a_killed_run_resumes_and_redoes_only_the_rest(tmp_path):
    folder, names = _folder(tmp_path, n=5, bad=False)
    out = tmp_path / "out"
    run = _start_batch(folder, out, wait_for=2)
    run.send_signal(signal.SIGKILL)
    run.communicate()
    done = sorted(out.rglob("*.pvg"))
    assert 2 <= len(done) < 5
    before = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in done}
    # a write the kill cut short leaves its temporary file; plant one for certain
    (out / "sub").mkdir(exist_ok=True)
    (out / "sub" / ".p3.pvg.k1ll3d.tmp").write_bytes(b"half a file")
    summary = vectorize_dataset([folder], out, workers=1, progress=False)
    assert summary["counts"]["exists"] == len(done)
    assert summary["counts"]["ok"] == 5 - len(done) and summary["counts"]["failed"] == 0
    assert summary["removed_temporary_files"] >= 1
    assert _temporary_files(out) == []
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == []  # no lock file
    for path, (mtime, content) in before.items():  # not redone
        assert path.stat().st_mtime_ns == mtime and path.read_bytes() == content
    for i, name in enumerate(names):  # every output whole
        assert _base_top_error(out / Path(name).with_suffix(".pvg"), _portrait(i)) <= 1 / 255


def test_dask_local_cluster_gives_the_same_outputs_as_local_workers(tmp_path):
    """Two Dask workers as threads of this process (processes=False, to keep the test
    quick; `--scheduler local` starts worker processes)."""
    from dask.distributed import Client, LocalCluster
    folder, names = _folder(tmp_path, n=3, bad=False)
    vectorize_dataset([folder], tmp_path / "local", workers=1, progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        summary = vectorize_dataset([folder], tmp_path / "dask", client=client, progress=False)
    assert summary["counts"]["ok"] == 3 and summary["runner"] == "dask"
    for name in names:
        rel = Path(name).with_suffix(".pvg")
        a, b = pvgcl.load(tmp_path / "local" / rel), pvgcl.load(tmp_path / "dask" / rel)
        assert len(a.curves) == len(b.curves) and len(a.regions) == len(b.regions)
        for ca, cb in zip(a.curves, b.curves):
            assert np.array_equal(ca.points, cb.points) and np.array_equal(ca.left, cb.left)
        for field in ("fine", "residual"):
            assert np.array_equal(a.fields[field].laplacian, b.fields[field].laplacian)


def test_inputs_folders_globs_lists_and_parallel_folders(tmp_path, monkeypatch):
    folder, names = _folder(tmp_path, n=2)
    (folder / "p0.jpg").write_bytes(b"x")  # p0.png and p0.jpg: both keep their suffix
    retouched = tmp_path / "retouched"
    (retouched / "sub").mkdir(parents=True)
    (retouched / "sub" / "p1.jpg").write_bytes(b"x")  # same stem, other suffix
    monkeypatch.chdir(tmp_path)
    (tmp_path / "list.txt").write_text("# the dataset\nphotos/p0.png\n\nphotos/sub/p1.png\nmissing.png\n")
    tasks, problems = expand_inputs(["@list.txt"])
    assert [t.rel for t in tasks] == ["p0.png", "sub/p1.png"]
    assert problems == [{"input": "missing.png", "status": "failed", "error": "no such file or folder"}]
    tasks, problems = expand_inputs(["photos/**/*.png"])
    assert sorted(t.rel for t in tasks) == ["fake.png", "p0.png", "sub/p1.png", "tiny.png"]
    tasks, problems = expand_inputs([folder, folder / "p0.png"], exclude=folder / "sub")
    assert sorted(t.rel for t in tasks) == ["broken.jpg", "fake.png", "p0.jpg", "p0.png", "tiny.png"]
    assert [p["status"] for p in problems] == ["skipped"]
    assert assign_outputs(tasks, tmp_path / "out") == []
    outputs = sorted(Path(t.output).name for t in tasks)
    assert outputs == ["broken.pvg", "fake.pvg", "p0.jpg.pvg", "p0.png.pvg", "tiny.pvg"]
    assert find_companion(retouched, "sub/p1.png") == str(retouched / "sub" / "p1.jpg")
    assert find_companion(retouched, "p0.png") is None


def test_one_run_per_output_folder(tmp_path):
    import fcntl
    out = tmp_path / "out"
    out.mkdir()
    fd = os.open(out / ".pvgcl-batch.lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        with pytest.raises(pvgcl.InputError, match="another pvgcl batch is writing to"):
            vectorize_dataset([tmp_path], out, workers=1, progress=False)
    finally:
        os.close(fd)


def test_vectorizer_is_exported():
    from pvgcl.vectorization import Vectorizer
    assert pvgcl.Vectorizer is Vectorizer


def crash_on_poison(task, settings):
    """A worker job that kills its process on one image (runs in spawned workers)."""
    if Path(task.input).name == "poison.png":
        os._exit(3)
    return {"input": task.input, "output": task.output, "status": "ok", "error": None}


def test_a_worker_that_dies_costs_only_its_image(tmp_path):
    from pvgcl.dataset.inputs import Task
    from pvgcl.dataset.runners import run_local
    tasks = [Task(input=str(tmp_path / name), rel=name, output=str(tmp_path / (name + ".pvg")))
             for name in ("a.png", "poison.png", "b.png", "c.png")]
    records = []
    left = run_local(tasks, {"threads": 1}, 2, records.append, lambda: None, job=crash_on_poison)
    assert left == []
    status = {Path(r["input"]).name: (r["status"], r["error"]) for r in records}
    assert len(records) == 4
    assert status["poison.png"][0] == "failed" and "worker process died" in status["poison.png"][1]
    assert all(status[n] == ("ok", None) for n in ("a.png", "b.png", "c.png"))


def test_ctrl_c_stops_after_the_images_in_progress(tmp_path):
    # a worker runs one image and holds one more: after the first is done at
    # most those two (a third, if the signal comes late) finish, fewer than 6
    folder, names = _folder(tmp_path, n=6, bad=False)
    out = tmp_path / "out"
    run = _start_batch(folder, out, wait_for=1)
    run.send_signal(signal.SIGINT)
    _, err = run.communicate(timeout=120)
    assert run.returncode == 130, err
    assert b"stopping after the images in progress" in err
    summary = _records(out)[-1]["summary"]
    assert summary["interrupted"] is True and summary["counts"]["failed"] == 0
    assert _temporary_files(out) == []
    done = summary["counts"]["ok"]
    assert len(list(out.rglob("*.pvg"))) == done < 6
    assert vectorize_dataset([folder], out, workers=1, progress=False)["counts"]["ok"] == 6 - done


@pytest.mark.parametrize("flags, message", [
    (["--edge-model", "nope.onnx"], "edge model 'nope.onnx' does not exist"),
    (["--parsing-dir", "nope"], "folder 'nope' does not exist"),
    (["--edge-model", "/"], "edge model '/' is a directory, not a file"),
    (["--retouched-dir", __file__], f"folder {__file__!r} is a file, not a folder"),
    (["--quality", "0"], "--quality must be from 1 to 100, got 0"),
    (["--workers", "0"], "workers must be at least 1, got 0"),
])
def test_bad_settings_are_one_line_errors(tmp_path, capsys, flags, message):
    from pvgcl.cli import main
    assert main(["batch", str(tmp_path), "-o", str(tmp_path / "out"), *flags]) == 2
    assert capsys.readouterr().err.strip() == f"pvgcl: error: {message}"


FAULTS_PROBE = """
import resource, sys
import numpy as np
from pvgcl.dataset.worker import relax_allocator
print(relax_allocator())
a = np.ones((1024, 1024, 3), np.float32); del a
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(10):
    a = np.ones((1024, 1024, 3), np.float32) * 2; b = a + 1; del a, b
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator")
def test_a_workers_allocator_is_relaxed_so_arrays_reuse_memory(tmp_path):
    """Unrelaxed, under Dask's MALLOC_TRIM_THRESHOLD_ or glibc's adaptive
    thresholds, the probe's 12 MB arrays are faulted in anew (5 000-10 000 page
    faults); relaxed, with the variable or without, they reuse freed memory."""
    def probe(env, relax=True):
        code = FAULTS_PROBE if relax else FAULTS_PROBE.replace("relax_allocator()", "True")
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env=env, check=True).stdout.split()
        return out[0] == "True", int(out[1])
    base = {k: v for k, v in os.environ.items() if k != "MALLOC_TRIM_THRESHOLD_"}
    dask = dict(base, MALLOC_TRIM_THRESHOLD_="65536")
    for env in (dask, base):
        assert probe(env, relax=False)[1] > 4000
        relaxed, faults = probe(env)
        assert relaxed and faults < 2000


_COLLECTOR_PROBE = r"""
import gc, weakref
from pvgcl.dataset import worker
worker.vectorizer({"threads": 1})
frozen, tracked = gc.get_freeze_count(), len(gc.get_objects())

class Node:
    pass

node = Node()
node.loop = node                 # a reference cycle made after the freeze
gone = weakref.ref(node)
del node
gc.collect()
print(frozen, tracked, gone() is None, gc.get_threshold()[0])
"""


def test_a_workers_collector_ignores_what_exists_once_its_vectorizer_is_built():
    """The modules and the OpenCL context are frozen out of the collector's
    passes; cycles made later are still collected."""
    from pvgcl.dataset.worker import GC_YOUNG_THRESHOLD
    out = subprocess.run([sys.executable, "-c", _COLLECTOR_PROBE], capture_output=True,
                         text=True, timeout=120, check=True,
                         env=dict(os.environ, PYTHONPATH=str(Path(__file__).parents[1])))
    frozen, tracked, collected, young = out.stdout.split()
    assert int(frozen) > 10 * int(tracked) and int(frozen) > 10_000
    assert collected == "True" and int(young) == GC_YOUNG_THRESHOLD


_FREED_PROBE = r"""
import sys, weakref
import cv2
from skimage import data
from pvgcl.dataset import worker
from pvgcl.dataset.inputs import Task
from pvgcl.vectorization import Vectorizer
cv2.imwrite(sys.argv[1] + "/in.png", cv2.resize(data.astronaut(), (96, 96))[:, :, ::-1])
made = []
run = Vectorizer.run
def spy(self, *args, **kwargs):
    pvg = run(self, *args, **kwargs)
    made.append(weakref.ref(pvg))
    return pvg
Vectorizer.run = spy
record = worker.process(Task(input=sys.argv[1] + "/in.png", rel="in.png",
                             output=sys.argv[1] + "/in.pvg"), {"threads": 1})
print(record["status"], len(made), made[0]() is None)
"""


def test_a_worker_frees_each_images_pvg_before_the_next():
    """The PVG is a reference cycle (primitives name their owner): the worker
    collects it at the end of the task, so its memory serves the next image."""
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run([sys.executable, "-c", _FREED_PROBE, tmp], capture_output=True,
                             text=True, timeout=300, check=True,
                             env=dict(os.environ, PYTHONPATH=str(Path(__file__).parents[1])))
    assert out.stdout.split() == ["ok", "1", "True"]


_EXIT_PROBE = r"""
import atexit, sys
from pathlib import Path
log = Path(sys.argv[1])
if sys.argv[2] == "worker":
    from pvgcl.dataset.worker import init_process
    init_process({})

class Teardown:
    def __init__(self, handle):
        self.handle = handle

    def __del__(self):          # runs when the interpreter tears its modules down
        self.handle.write("teardown\n")
        self.handle.close()

atexit.register(lambda: log.open("a").write("atexit\n"))
probe = Teardown(open(log, "a", buffering=1))
print("done", flush=False)
"""


@pytest.mark.parametrize("kind", ["worker", "plain"])
def test_a_local_worker_exits_without_the_interpreter_teardown(tmp_path, kind):
    """After the worker initializer, exit handlers registered later still run
    and buffered output is flushed, but the interpreter is not torn down."""
    log = tmp_path / "log.txt"
    done = subprocess.run([sys.executable, "-c", _EXIT_PROBE, str(log), kind],
                          capture_output=True, text=True, timeout=120,
                          env=dict(os.environ, PYTHONPATH=str(Path(__file__).parents[1])))
    assert done.returncode == 0 and done.stdout == "done\n"
    lines = log.read_text().split()
    assert lines == (["atexit"] if kind == "worker" else ["atexit", "teardown"])
