"""Probability edges (Gb colour closed form), the DC mask and its sources."""
import math

import numpy as np
import pytest
from scipy import ndimage as ndi

from pvgcl.errors import InputError
from pvgcl.vectorization import dcmask, edges

SKIN = np.array([0.80, 0.60, 0.50])
LIPS = np.array([0.80, 0.42, 0.50])


def _step_image(h, w, split, a, b, axis=1):
    img = np.empty((h, w, 3), np.float32)
    if axis == 1:
        img[:, :split] = a
        img[:, split:] = b
    else:
        img[:split] = a
        img[split:] = b
    return img


# ----------------------------------------------------------------- edges
def test_structure_tensor_matches_direct_convolution(ctx):
    from skimage import color

    rng = np.random.default_rng(0)
    img = ndi.gaussian_filter(rng.random((70, 90, 3)), (2, 2, 0))
    img = ((img - img.min()) / np.ptp(img)).astype(np.float32)
    got = edges.structure_tensor(img, ctx)
    lo, hi = img.reshape(-1, 3).min(0), img.reshape(-1, 3).max(0)
    lab = color.rgb2lab((img - lo) / (hi - lo))
    lab[..., 1:] *= edges.CHROMA_GAIN
    g = edges.step_filters(edges.window_radius(70, 90))
    ref = np.zeros((3, 70, 90))
    for i in range(3):
        jx = ndi.correlate(lab[..., i], g, mode="reflect")
        jy = ndi.correlate(lab[..., i], g.T, mode="reflect")
        ref += np.stack([jx * jx, jx * jy, jy * jy])
    assert np.abs(got - ref).max() <= 0.02 * np.abs(ref).max()


def test_step_filter_follows_the_closed_form():
    g = edges.step_filters(5)
    assert g.shape == (11, 11)
    assert np.isclose(np.abs(g).sum(), 1.0)
    assert np.allclose(g, -g[:, ::-1]) and np.allclose(g, g[::-1, :])   # odd in x, even in y
    assert g[5, 6] > 0 and g[5, 4] < 0 and g[0, 0] == 0.0               # outside the disc


@pytest.mark.parametrize("axis", [1, 0])
def test_step_edge_position_and_orientation(ctx, axis):
    img = _step_image(64, 96, 40, (0.2, 0.3, 0.7), (0.9, 0.8, 0.2), axis=axis) if axis == 1 else \
        _step_image(96, 64, 40, (0.2, 0.3, 0.7), (0.9, 0.8, 0.2), axis=axis)
    em = edges.probability_edges(img, ctx)
    assert em.strength.dtype == np.float32 and em.strength.min() >= 0 and em.strength.max() <= 1
    assert em.orientation.min() >= 0 and em.orientation.max() < math.pi
    # the edge lies between pixel 39 and 40: position 39.5
    if axis == 1:
        ys, xs = np.nonzero(em.thin[10:-10])
        pos = xs
        expected_theta = math.pi / 2            # vertical tangent
    else:
        ys, xs = np.nonzero(em.thin[:, 10:-10])
        pos = ys
        expected_theta = 0.0                    # horizontal tangent
    assert len(pos) > 30
    assert np.all(np.abs(pos - 39.5) <= 0.5)
    theta = em.orientation[em.thin]
    diff = np.abs(np.angle(np.exp(2j * (theta - expected_theta)))) / 2
    assert diff.max() < 0.05


def test_diagonal_edge_orientation(ctx):
    yy, xx = np.mgrid[0:80, 0:80]
    img = np.where(((xx + yy) < 80)[..., None], (0.1, 0.2, 0.3), (0.9, 0.7, 0.5)).astype(np.float32)
    em = edges.probability_edges(img, ctx)
    theta = em.orientation[em.thin & (np.abs(xx - 40) < 20)]
    # the edge x + y = 79.5 runs along (1, -1): angle 3π/4
    assert np.allclose(theta, 3 * math.pi / 4, atol=0.05)


def test_large_image_uses_the_work_resolution_and_stays_accurate(ctx):
    img = _step_image(720, 720, 361, (0.2, 0.3, 0.7), (0.9, 0.8, 0.2))
    assert edges._work_factor(720, 720) > 1
    em = edges.probability_edges(img, ctx)
    ys, xs = np.nonzero(em.thin[50:-50])
    assert len(xs) > 500
    assert np.all(np.abs(xs - 360.5) <= 0.5)


def _nms_inputs(h, w, seed):
    """Strengths with plateaus (eighths) and random unit normals (nx >= 0, as
    tensor_eigen writes them, axis-aligned ones included), a few invalid."""
    rng = np.random.default_rng(seed)
    strength = np.round(ndi.gaussian_filter(rng.random((h, w)), 1.5) * 40) / 8
    strength[rng.random((h, w)) < 0.05] = 0.0
    phi = rng.uniform(-np.pi / 2, np.pi / 2, (h, w))
    axis = rng.random((h, w)) < 0.2
    phi[axis] = rng.choice([-np.pi / 2, 0.0, np.pi / 4, np.pi / 2], axis.sum())
    normal = np.stack([np.cos(phi), np.sin(phi)]).astype(np.float32)
    normal[0][phi == 0.0] = 1.0
    normal[0][np.abs(phi) == np.pi / 2] = 0.0
    normal[:, h // 2, w // 3] = (1.5, 0.0)     # not unit: outside the candidates
    normal[:, h // 3, w // 2] = (np.nan, 0.0)
    return strength.astype(np.float32), normal


NMS_LO, NMS_SPAN = np.float32(0.125), np.float32(2.5)


def _nms(ctx, strength, normal, floor, vx):
    """edge_nms built with VX = vx: its (nms, unit) outputs."""
    h, w = strength.shape
    opts = tuple(o if not o.startswith("-DVX=") else f"-DVX={vx}"
                 for o in edges.kernel_options(ctx))
    nms, unit = ctx.empty((h, w), np.float32), ctx.empty((h, w), np.float32)
    ctx.kernel("edges", "edge_nms", opts)(
        ctx.queue, (-(-w // vx), h), None, ctx.to_device(strength).data,
        ctx.to_device(normal).data, nms.data, unit.data, np.int32(w), np.int32(h),
        np.float32(floor), NMS_LO, NMS_SPAN)
    return nms.get(), unit.get()


def _nms_reference(strength, normal, floor):
    """edge_nms in float64 numpy: bilinear samples at 1..NMS_RADIUS px along
    ±normal (coordinates clamped to the image), strict maximum forwards."""
    h, w = strength.shape
    s = strength.astype(np.float64)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    keep = (s > 0) & (s >= floor)
    margin = np.full((h, w), np.inf)
    for r in range(1, edges.NMS_RADIUS + 1):
        for sign in (1, -1):
            fx = np.clip(np.nan_to_num(xx + sign * r * normal[0], nan=0.0), 0, w - 1)
            fy = np.clip(np.nan_to_num(yy + sign * r * normal[1], nan=0.0), 0, h - 1)
            x0, y0 = fx.astype(int), fy.astype(int)
            x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
            tx, ty = fx - x0, fy - y0
            v = ((s[y0, x0] * (1 - tx) + s[y0, x1] * tx) * (1 - ty)
                 + (s[y1, x0] * (1 - tx) + s[y1, x1] * tx) * ty)
            keep &= (s > v) if sign > 0 else (s >= v)
            margin = np.minimum(margin, np.abs(s - v))
    return np.where(keep, strength, 0.0), margin


@pytest.mark.parametrize("shape", [(45, 83), (21, 40), (4, 37)])
def test_edge_nms_cpu_path_equals_the_one_pixel_kernel(ctx, shape):
    # The CPU path (VX pixels per work-item, corners picked from candidate
    # offsets) must give the one-pixel kernel's values bit for bit, ties and
    # borders included; both follow a float64 reference away from near-ties.
    strength, normal = _nms_inputs(*shape, seed=shape[1])
    floor = 0.5
    got, unit = _nms(ctx, strength, normal, floor, edges.vector_width(ctx))
    plain, plain_unit = _nms(ctx, strength, normal, floor, 1)
    np.testing.assert_array_equal(got.view(np.uint32), plain.view(np.uint32))
    np.testing.assert_array_equal(unit.view(np.uint32), plain_unit.view(np.uint32))
    # normalised as numpy does it in float32
    np.testing.assert_array_equal(unit, (strength - NMS_LO) / NMS_SPAN)
    ref, margin = _nms_reference(strength, normal, floor)
    clear = margin > 1e-4
    assert clear.mean() > 0.5 and (got > 0).mean() > 0.05
    np.testing.assert_array_equal(got[clear], np.where(ref > 0, unit, 0.0)[clear])


@pytest.mark.parametrize("shape, pad", [((37, 53), 4), ((3, 40), 5), ((20, 16), 8)])
def test_lab_layers_cpu_path_equals_the_one_pixel_kernel(ctx, shape, pad):
    # VX pixels per work-item (lanes past the row's end, reflections deeper
    # than the image) against the one-pixel kernel, bit for bit.
    rng = np.random.default_rng(shape[0])
    img = rng.random((*shape, 3)).astype(np.float32)
    img[0, :5] = (0.0, 0.02, 1.0)                  # both branches of sRGB and of f(t)
    h, w = shape
    pw, ph = w + 2 * pad, h + 2 * pad

    def layers(vx):
        opts = tuple(o if not o.startswith("-DVX=") else f"-DVX={vx}"
                     for o in edges.kernel_options(ctx))
        out = ctx.empty((3, ph, pw), np.float32)
        ctx.kernel("edges", "lab_layers", opts)(
            ctx.queue, (-(-pw // vx), ph), None, ctx.to_device(img).data, out.data,
            np.int32(w), np.int32(h), np.int32(pad), *(np.float32(v) for v in (0.05, 0.0, 0.1)),
            *(np.float32(v) for v in (1.1, 1.0, 1.2)), np.float32(edges.CHROMA_GAIN))
        return out.get()

    got, plain = layers(edges.vector_width(ctx)), layers(1)
    np.testing.assert_array_equal(got.view(np.uint32), plain.view(np.uint32))
    rows = np.abs(np.arange(-pad, h + pad) + 0.5)   # symmetric reflection, any depth
    cols = np.abs(np.arange(-pad, w + pad) + 0.5)
    iy = (np.floor(rows) % (2 * h)).astype(int)
    ix = (np.floor(cols) % (2 * w)).astype(int)
    iy = np.where(iy < h, iy, 2 * h - 1 - iy)
    ix = np.where(ix < w, ix, 2 * w - 1 - ix)
    np.testing.assert_array_equal(got, got[:, pad + iy][:, :, pad + ix])


def test_hysteresis_keeps_the_8_connected_components_reaching_high():
    low, high = 0.3, 0.8
    rng = np.random.default_rng(4)
    ridge = ndi.gaussian_filter(rng.random((60, 80)), 1.0)
    ridge = ((ridge - ridge.min()) / np.ptp(ridge)).astype(np.float32)
    labels, n = ndi.label(ridge >= low, structure=np.ones((3, 3)))
    reach = np.zeros(n + 1, bool)
    reach[labels[ridge >= high]] = True
    reach[0] = False
    expected = reach[labels]
    got = edges.hysteresis(ridge, low, high)
    assert 1 < n and 0 < expected.sum() < (ridge >= low).sum()
    assert got.dtype == bool and np.array_equal(got, expected)
    assert np.array_equal(edges.hysteresis(ridge, low, low), ridge >= low)


def test_flat_image_has_no_edges(ctx):
    em = edges.probability_edges(np.full((20, 30, 3), 0.4, np.float32), ctx)
    assert not em.thin.any() and em.strength.max() == 0


def test_bad_images_are_rejected(ctx):
    with pytest.raises(InputError):
        edges.probability_edges(np.zeros((10, 10)), ctx)
    bad = np.zeros((10, 10, 3))
    bad[0, 0, 0] = np.nan
    with pytest.raises(InputError):
        edges.probability_edges(bad, ctx)


# ------------------------------------------------------------ smoothing
def _reference_smooth(prob, sigma=1.0, threshold=0.35, window=5, fraction=0.2):
    """Straightforward loops: Gaussian (3σ, symmetric border), threshold,
    centred-window bottom-fraction drop, Gaussian, threshold."""
    r = math.ceil(3 * sigma)
    k = np.exp(-np.arange(-r, r + 1) ** 2 / (2 * sigma ** 2))
    k /= k.sum()
    h, w = prob.shape

    def refl(i, n):
        while i < 0 or i >= n:
            i = -i - 1 if i < 0 else 2 * n - 1 - i
        return i

    def gauss_thresh(a):
        tmp = np.zeros_like(a)
        for y in range(h):
            for x in range(w):
                tmp[y, x] = sum(k[t + r] * a[y, refl(x + t, w)] for t in range(-r, r + 1))
        out = np.zeros_like(a)
        for y in range(h):
            for x in range(w):
                out[y, x] = sum(k[t + r] * tmp[refl(y + t, h), x] for t in range(-r, r + 1))
        out[out < threshold] = 0
        return out

    a = gauss_thresh(prob.astype(np.float64))
    half, drop = window // 2, int(fraction * window * window)
    b = np.zeros_like(a)
    for y in range(h):
        for x in range(w):
            win = sorted(a[refl(y + dy, h), refl(x + dx, w)]
                         for dy in range(-half, half + 1) for dx in range(-half, half + 1))
            # the pixel is among the bottom `drop` values iff it is below win[drop]
            b[y, x] = a[y, x] if a[y, x] >= win[drop] else 0.0
    return gauss_thresh(b)


def test_smooth_mask_matches_reference(ctx):
    rng = np.random.default_rng(3)
    prob = ndi.gaussian_filter(rng.random((22, 27)), 1.2)
    prob = (prob - prob.min()) / np.ptp(prob)
    got = dcmask.smooth_mask(prob, ctx=ctx)
    ref = _reference_smooth(prob)
    assert got.dtype == np.float32
    assert (got > 0).sum() > 20
    np.testing.assert_allclose(got, ref, atol=1e-5)


def test_rank_drop_keeps_plateaus_and_drops_the_bottom(ctx):
    flat = np.full((9, 9), 0.7, np.float32)
    assert np.array_equal(dcmask.rank_drop(flat, ctx=ctx), flat)
    ramp = np.tile(np.arange(9, dtype=np.float32), (9, 1))
    out = dcmask.rank_drop(ramp, ctx=ctx)
    # in a 5-column ramp window the lowest column (5 values) is the bottom 20 %
    assert np.all(out[:, 2:] == ramp[:, 2:]) and np.all(out[:, 0] == 0)


@pytest.mark.parametrize("shape, window", [((40, 70), 5), ((33, 17), 3), ((3, 4), 7)])
def test_rank_drop_matches_a_sliding_window_reference(ctx, shape, window):
    rng = np.random.default_rng(window)
    prob = np.round(rng.random(shape) * 12).astype(np.float32) / 12  # ties
    prob[rng.random(shape) < 0.05] = 0.0
    r, drop = window // 2, int(math.floor(dcmask.RANK_DROP * window * window + 1e-9))
    windows = np.lib.stride_tricks.sliding_window_view(
        np.pad(prob, r, mode="symmetric"), (window, window))
    below = (windows <= prob[:, :, None, None]).sum(axis=(2, 3))
    expected = np.where(below > drop, prob, 0.0)
    np.testing.assert_array_equal(dcmask.rank_drop(prob, window, ctx=ctx), expected)


# ------------------------------------------------------- material edges
def _maps(img):
    from pvgcl.illumination import highlights, shadows
    return highlights(img), shadows(img)


def _edge_response(mask, rows, cols):
    return float(mask[rows, cols].max())


def test_material_detector_drops_light_keeps_colour(ctx):
    h, w = 96, 160
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    # left half: a shading ramp and a white highlight on skin, same material
    shade = np.clip(0.55 + 0.45 * np.tanh((xx - 40) / 3.0), 0, 1)
    img = SKIN[None, None, :] * (0.45 + 0.55 * shade[..., None])
    blob = 0.35 * np.exp(-((xx - 20) ** 2 + (yy - 65) ** 2) / (2 * 4.0 ** 2))
    img = img + blob[..., None]
    # right half: lips on skin, a chromatic edge of similar contrast
    lips = (xx > 120)[..., None]
    img = np.where(xx[..., None] >= 80, np.where(lips, LIPS, SKIN), img)
    img = np.clip(img, 0, 1).astype(np.float32)
    hl, sh = _maps(img)
    mask = dcmask.dc_mask(img, hl, sh, ctx=ctx)
    assert mask.dtype == np.float32 and 0 <= mask.min() and mask.max() <= 1
    shading = _edge_response(mask, slice(5, 50), slice(30, 50))
    highlight = _edge_response(mask, slice(52, 78), slice(6, 34))
    chroma = _edge_response(mask, slice(10, 86), slice(115, 126))
    assert shading == 0.0 and highlight == 0.0
    assert chroma > 0.5
    # the colour contrasts are similar (luminance step of the shading is larger)
    assert np.abs(SKIN - LIPS).max() <= 0.45 * SKIN.max()


def test_label_boundaries_count_as_material_edges(ctx):
    # dark hair on skin: nearly the same chromaticity, but a parsing boundary
    img = np.where((np.arange(80) < 40)[None, :, None], SKIN * 0.3, SKIN)
    img = np.broadcast_to(img, (60, 80, 3)).astype(np.float32)
    hl, sh = _maps(img)
    labels = np.where(np.arange(80) < 40, 13, 1)[None, :].repeat(60, 0)
    with_labels = dcmask.dc_mask(img, hl, sh, parsing=labels, ctx=ctx)
    assert with_labels[10:50, 36:44].max() > 0.5


# ----------------------------------------------------------------- ONNX
def _tiny_model(path, outputs=7, size=512, weight=(0.01, 0.0, 0.0)):
    """1×3×S×S → `outputs` maps 1×1×S×S: a 1×1 conv (logits = w·x), copied."""
    import onnx
    from onnx import TensorProto, helper

    w = np.asarray(weight, np.float32).reshape(1, 3, 1, 1)
    nodes = [helper.make_node("Conv", ["x", "w"], ["fused"])]
    outs = []
    for i in range(outputs):
        nodes.append(helper.make_node("Identity", ["fused"], [f"y{i}"]))
        outs.append(helper.make_tensor_value_info(f"y{i}", TensorProto.FLOAT, [1, 1, size, size]))
    graph = helper.make_graph(
        nodes, "tiny_dexined",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3, size, size])], outs,
        initializer=[helper.make_tensor("w", TensorProto.FLOAT, w.shape, w.ravel())])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.save(model, str(path))
    return path


def test_onnx_model_conventions(tmp_path):
    pytest.importorskip("onnx")
    model = _tiny_model(tmp_path / "tiny.onnx")
    rng = np.random.default_rng(1)
    img = rng.random((512, 512, 3)).astype(np.float32)
    prob = dcmask.run_edge_model(model, img)
    # the conv reads channel 0 of the network input: blue, in 0–255 minus its mean
    expected = 1 / (1 + np.exp(-0.01 * (img[:, :, 2] * 255 - dcmask.MODEL_MEAN_BGR[0])))
    assert prob.shape == (512, 512) and prob.dtype == np.float32
    np.testing.assert_allclose(prob, expected, atol=1e-4)
    # other sizes are resized to the network and back
    small = dcmask.run_edge_model(model, img[:200, :300])
    assert small.shape == (200, 300)
    # and dc_mask takes the model path
    m = dcmask.dc_mask(img[:64, :64], np.zeros((64, 64)), np.zeros((64, 64)), edge_model=model)
    assert m.shape == (64, 64)


def test_onnx_errors_are_clear(tmp_path):
    pytest.importorskip("onnx")
    img = np.zeros((32, 32, 3), np.float32)
    with pytest.raises(InputError, match="does not exist"):
        dcmask.run_edge_model(tmp_path / "missing.onnx", img)
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"this is not a protobuf at all" * 10)
    with pytest.raises(InputError, match="not a valid ONNX"):
        dcmask.run_edge_model(junk, img)
    two = _tiny_model(tmp_path / "two.onnx", outputs=2, size=64)
    with pytest.raises(InputError, match="7 maps"):
        dcmask.run_edge_model(two, img)
