"""``pvgcl bench``: exact CLI errors, the saved-run schema, ``--compare``,
the correctness gate (with deliberately wrong results) and the traffic model."""
from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from pvgcl.benchmark import correctness, measure, peers, report
from pvgcl.benchmark.suites import SCHEMA, SCHEMA_VERSION, Options, run_benchmark
from pvgcl.cli import main
from pvgcl.device import get_context, list_devices


def error_lines(capsys):
    return capsys.readouterr().err.strip().splitlines()


def available_text():
    from pvgcl.device import describe
    return "; ".join(f"{i} {describe(d)}" for i, _, d in list_devices())


# ---------------------------------------------------------------- CLI errors
def test_bad_device_name_is_one_line_and_exit_2(capsys):
    assert main(["bench", "--device", "no-such-device", "--quick"]) == 2
    assert error_lines(capsys) == [
        f"pvgcl: error: no OpenCL device matches 'no-such-device'; available: {available_text()}"]


def test_absent_gpu_is_one_line_and_exit_2(capsys, ctx):
    import pyopencl as cl
    if any(d.type & cl.device_type.GPU for _, _, d in list_devices()):
        pytest.skip("this machine has a GPU")
    assert main(["bench", "--device", "cpu", "gpu", "--quick"]) == 2
    assert error_lines(capsys) == [f"pvgcl: error: no OpenCL GPU device; available: {available_text()}"]


@pytest.mark.parametrize("argv, message", [
    (["--suite", "render,speed"], "--suite: unknown suite 'speed'; choose among render, flip, "
                                  "vectorize, kernels"),
    (["--sizes", "512,big"], "--sizes must be comma-separated integers, got '512,big'"),
    (["--sizes", "32"], "--sizes must be image sides from 64 to 8192 px, got '32'"),
    (["--repeats", "0"], "--repeats must be at least 1, got 0"),
])
def test_bad_options_are_one_line_and_exit_2(capsys, argv, message):
    assert main(["bench", *argv]) == 2
    assert error_lines(capsys) == [f"pvgcl: error: {message}"]


def test_compare_rejects_what_is_not_a_saved_run(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"rows": []}))
    assert main(["bench", "--compare", str(bad)]) == 2
    assert error_lines(capsys) == [
        f"pvgcl: error: {bad} is not a pvgcl bench result (no \"schema\": \"{SCHEMA}\")"]
    bad.write_text("{not json")
    assert main(["bench", "--compare", str(bad)]) == 2
    assert error_lines(capsys)[0].startswith(f"pvgcl: error: {bad} is not JSON (")


# ---------------------------------------------------------- saved runs, table
def saved_run(cold_ms, bandwidth, name="dev"):
    """A minimal saved run, as a user's file from another machine would be."""
    device = {"spec": "0:0", "name": name, "vendor": "V", "driver": "1", "opencl_version": "OpenCL 3.0",
              "compute_units": 8, "global_memory_bytes": 8 << 30, "status": "passed",
              "correctness": {"passed": True, "error": None,
                              "render": {"passed": True, "max_err": 0.1 / 255},
                              "flip": {"passed": True, "max_err": 1e-6, "oracle": "flip-evaluator"}},
              "copy_bandwidth_GBps": bandwidth,
              "render": {"512": {"cold_ms": cold_ms, "first_ms": 2 * cold_ms, "iterations": 6,
                                 "speedup": {"spsolve": 1000 / cold_ms}}}}
    return {"schema": SCHEMA, "schema_version": SCHEMA_VERSION, "pvgcl_version": "0.1.0",
            "date": "2026-12-12T05:00:00+00:00", "host": {"platform": "x", "cpus": 2,
                                                         "load_average": [[1.0], [1.5]]},
            "peers": {"absent": {}, "render": {"512": {"spsolve": {"time_s": 1.0}}}},
            "devices": [device]}


def test_compare_prints_one_column_per_device_with_ratios(tmp_path, capsys):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps(saved_run(100.0, 20.0, "cpu")))
    b.write_text(json.dumps(saved_run(25.0, 500.0, "gpu")))
    assert main(["bench", "--compare", str(a), str(b)]) == 0
    lines = capsys.readouterr().out.splitlines()
    heading = next(line for line in lines if "a.json:0:0" in line)
    assert heading.split() == ["a.json:0:0", "b.json:0:0"]

    def row(label):
        return next(line for line in lines if line.startswith("  " + label + " ")).split()

    assert row("cold ms")[-3:] == ["100.0", "25.0", "(0.25×)"]
    assert row("first (empty pool) ms")[-3:] == ["200.0", "50.0", "(0.25×)"]
    assert row("copy bandwidth GB/s")[-3:] == ["20.0", "500.0", "(25.00×)"]
    assert row("× faster than spsolve")[-3:] == ["10.0", "40.0", "(4.00×)"]
    assert row("name")[-2:] == ["cpu", "gpu"]
    assert "(r×) = this column ÷ the first column" in lines
    assert any(line.startswith("a.json: peers (host CPU, same run): spsolve 512² 1000 ms")
               for line in lines)


def test_failed_device_shows_its_error_in_the_table():
    doc = saved_run(100.0, 20.0)
    failed = copy.deepcopy(doc["devices"][0])
    failed.update(status="failed", correctness={"passed": False, "error": "render differs"})
    del failed["render"], failed["copy_bandwidth_GBps"]
    doc["devices"].append(failed)
    text = report.run_table(doc)
    row = next(line for line in text.splitlines() if line.startswith("  correctness"))
    assert row.split("  ")[-1].strip() == "FAILED: render differs"
    cold = next(line for line in text.splitlines() if line.startswith("  cold ms"))
    assert cold.split()[-1] == "—"


def test_bench_run_writes_the_documented_schema_and_compares(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["bench", "--sizes", "128", "--repeats", "1", "--json", str(out)]) == 0
    table = capsys.readouterr().out
    doc = json.loads(out.read_text())
    for key in ("schema", "schema_version", "pvgcl_version", "date", "host", "options", "peers",
                "devices"):
        assert key in doc, key
    assert doc["schema"] == SCHEMA and doc["options"]["sizes"] == [128]
    import pvgcl
    assert doc["pvgcl_version"] == pvgcl.__version__
    (dev,) = doc["devices"]
    ctx = get_context(None)
    assert dev["name"] == ctx.device.name.strip() and dev["platform"] == ctx.device.platform.name.strip()
    for key in ("vendor", "driver", "opencl_version", "platform_version", "compute_units",
                "global_memory_bytes", "copy_bandwidth_GBps"):
        assert dev[key] not in (None, ""), key
    assert dev["status"] == "passed" and dev["correctness"]["passed"]
    render = dev["render"]["128"]
    for key in ("cold_ms", "first_ms", "warm_edit_ms", "iterations", "vcycle_ms",
                "bytes_per_iteration", "effective_GBps", "bandwidth_pct"):
        assert render[key] > 0, key
    assert render["speedup"]["spsolve"] > 0
    assert dev["flip"]["128"]["ms_per_Mpx"] > 0
    assert set(dev["vectorize"]["128"]["stages_ms"]) >= {"edges", "curves", "total"}
    assert 0 < len(dev["kernels"]["128"]["top_ms"]) <= 6
    assert "-- render 128² (synthetic PVG)" in table
    assert main(["bench", "--compare", str(out), str(out)]) == 0
    cold = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("  cold ms"))
    assert cold.split()[-1] == "(1.00×)"


# ------------------------------------------------------------ correctness gate
def faulty_render(pvg, ctx):
    return correctness.device_render(pvg, ctx) + 0.01


def test_gate_catches_a_wrong_render(ctx):
    result = correctness.check_render(ctx, faulty_render)
    assert not result["passed"]
    # the offset of 2.55/255, give or take the device's own error (≤ 0.5/255)
    assert 2.05 / 255 <= result["max_err"] <= 3.05 / 255
    assert result["error"] == (f"render differs from the exact solve by {result['max_err'] * 255:.3f}"
                               "/255 (tolerance 0.5/255)")
    assert correctness.check_render(ctx)["passed"]


def test_gate_reports_a_device_that_raises(ctx):
    def broken(pvg, ctx):
        raise RuntimeError("clBuildProgram failed\nlog ...")
    assert correctness.check_render(ctx, broken)["error"] == \
        "render failed: RuntimeError: clBuildProgram failed"


def test_gate_catches_a_wrong_flip_against_either_oracle(ctx, monkeypatch):
    def faulty_flip(reference, test, ctx):
        emap, mean = correctness.device_flip(reference, test, ctx)
        return emap * 1.01, mean * 1.01
    assert correctness.check_flip(ctx)["passed"]
    bad = correctness.check_flip(ctx, faulty_flip)
    assert not bad["passed"] and bad["error"].startswith("FLIP differs from the ")
    monkeypatch.setattr(correctness, "available", lambda module: False)
    good = correctness.check_flip(ctx)
    assert good["passed"] and good["oracle"] == "known answer"
    bad = correctness.check_flip(ctx, faulty_flip)
    assert not bad["passed"] and bad["error"].startswith("FLIP differs from the known answer: |Δ mean|")


def test_flip_known_answer_is_flip_evaluators():
    pytest.importorskip("flip_evaluator")
    from pvgcl.benchmark.data import flip_pair
    from pvgcl.metrics import DEFAULT_PPD
    emap, _ = peers.flip_evaluator_map(*flip_pair(correctness.GATE_SIZE), DEFAULT_PPD)
    theirs = {"mean": emap.mean(dtype=np.float64), "p50": np.percentile(emap, 50),
              "p90": np.percentile(emap, 90), "p99": np.percentile(emap, 99)}
    for key, value in correctness.FLIP_KNOWN_ANSWER.items():
        assert abs(value - theirs[key]) <= 1e-7, key


def test_a_failing_device_is_not_timed(ctx):
    options = Options(suites=("render", "flip"), sizes=(128,), repeats=1, peers=False)
    doc = run_benchmark([("0:0", ctx)], options, render_fn=faulty_render)
    (dev,) = doc["devices"]
    assert dev["status"] == "failed" and dev["error"].startswith("render differs from the exact")
    assert not {"render", "flip", "copy_bandwidth_GBps"} & set(dev)


# -------------------------------------------------------------- traffic model
def test_kernel_argument_names_come_from_the_kernel_source():
    names = measure.kernel_argument_names()
    assert names["mg_cg_direction"] == ["z", "p_in", "p_out", "q", "x", "sd", "W", "H", "P", "cg",
                                        "part", "ctl"]
    assert set(measure.LOOP_KERNELS) <= set(names)
    for kernel, args in measure.IN_PLACE.items():
        assert args <= set(names[kernel]), kernel


def test_launch_bytes_counts_buffers_once_and_in_place_ones_twice(ctx):
    import pyopencl as cl
    a, b = (cl.Buffer(ctx.context, cl.mem_flags.READ_WRITE, n) for n in (1024, 4096))
    names = {"mg_cg_direction": ["z", "p_in", "p_out", "q", "x"], "other": ["u", "v", "n"]}
    assert measure.launch_bytes("mg_cg_direction", [a, a, a, a, b], names) == 1024 + 2 * 4096
    assert measure.launch_bytes("other", [a, b, np.int32(3)], names) == 1024 + 4096
    assert measure.launch_bytes("other", [b, b], names) == 4096


# ------------------------------------------------------- devices, absent peers
def test_device_list_resolves_all_and_drops_repeats(ctx):
    from pvgcl.benchmark.cli import resolve_devices
    chosen = resolve_devices(["all", "0:0", "cpu"])
    assert [spec for spec, _ in chosen] == [index for index, _, _ in list_devices()]
    assert len({id(c) for _, c in chosen}) == len(chosen)


def test_absent_peers_are_noted_not_errors(ctx, monkeypatch):
    from pvgcl.benchmark import suites
    installed = peers.available
    monkeypatch.setattr(peers, "available", lambda module: module != "pyamg" and installed(module))
    monkeypatch.setattr(suites, "available", lambda module: False)   # no flip-evaluator
    options = Options(suites=("render", "flip"), sizes=(64,), repeats=1, peers=True)
    doc = run_benchmark([("0:0", ctx)], options)
    assert set(doc["peers"]["absent"]) == {"pyamg"}     # flip-evaluator is installed here
    assert set(doc["peers"]["render"]["64"]) == {"spsolve"}
    assert doc["peers"]["flip"] == {}
    (dev,) = doc["devices"]
    assert set(dev["render"]["64"]["speedup"]) == {"spsolve"} and dev["flip"]["64"]["speedup"] == {}
    lines = report.header_lines(doc)
    assert "peer pyamg: not installed (pip install pyamg); no solver ratio" in lines
    text = report.run_table(doc)
    assert next(line for line in text.splitlines()
                if line.startswith("  × faster than pyamg")).split()[-1] == "—"
