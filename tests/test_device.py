import numpy as np
import pyopencl as cl
import pytest

from pvgcl import DeviceError, device


def test_no_platform_message_says_how_to_fix(monkeypatch):
    monkeypatch.setattr(cl, "get_platforms", lambda: [])
    with pytest.raises(DeviceError) as info:
        device.list_devices()
    assert str(info.value) == ("no OpenCL platform found: install a CPU OpenCL driver with "
                               "`pip install pocl-binary-distribution` (or a GPU vendor's OpenCL driver)")


def test_platform_error_is_the_same_message(monkeypatch):
    def fail():
        raise cl.LogicError("clGetPlatformIDs failed: PLATFORM_NOT_FOUND_KHR")
    monkeypatch.setattr(cl, "get_platforms", fail)
    with pytest.raises(DeviceError, match="pip install pocl-binary-distribution"):
        device.get_context(None)


def test_specifications_resolve_to_the_same_context(monkeypatch):
    monkeypatch.delenv("PYOPENCL_CTX", raising=False)
    default = device.get_context(None)
    assert device.get_context("0:0").device == device.list_devices()[0][2]
    assert device.get_context(default.device) is default
    assert device.get_context(default) is default
    kind = "gpu" if default.is_gpu else "cpu"
    assert device.get_context(kind).device == default.device


def test_pyopencl_ctx_is_honoured(monkeypatch):
    first = device.list_devices()[0][2]
    monkeypatch.setenv("PYOPENCL_CTX", "0:0")
    assert device.get_context(None).device == first


def test_unknown_device_lists_the_available_ones():
    with pytest.raises(DeviceError, match=r"no OpenCL device matches 'no-such-device'; available: 0:0 "):
        device.get_context("no-such-device")


def test_programs_are_built_once_per_options(ctx):
    a = ctx.program("laplacian")
    assert ctx.program("laplacian") is a
    assert ctx.program("laplacian", ("-DUNUSED=1",)) is not a


def test_missing_kernel_source():
    with pytest.raises(DeviceError, match="kernel source nope.cl not found"):
        device.kernel_source("nope")


def test_zeros_and_fill_cover_offsets(ctx):
    a = ctx.zeros(1001, np.float32)
    assert not a.get().any()
    ctx.fill(a, 2.5)
    assert (a.get() == 2.5).all()
    ctx.fill(a[10:20], -1)                     # a view with an offset
    host = a.get()
    assert (host[10:20] == -1).all() and (host[:10] == 2.5).all() and (host[20:] == 2.5).all()
    flags = ctx.zeros(7, np.uint8)
    assert ctx.fill(flags, 3).get().tolist() == [3] * 7
