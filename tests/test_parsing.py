"""The face parser: built-in (with and without YuNet), the ONNX model path."""
from pathlib import Path

import numpy as np
import pytest

from pvgcl.errors import InputError
from pvgcl.vectorization import parsing

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
YUNET = DATA.parent / "models" / "face_detection_yunet_2026may.onnx"
FACE_IDS = (1, 2, 4, 5, 6, 7, 10, 11, 12)


def _astronaut():
    from skimage import data
    return data.astronaut().astype(np.float32) / 255


@pytest.mark.parametrize("with_detector", [False, True])
def test_parse_face_of_the_astronaut(with_detector):
    if with_detector and not YUNET.is_file():
        pytest.skip(f"YuNet model {YUNET} is absent (only in the development workspace)")
    img = _astronaut()
    lab = parsing.parse_face(img, detector=YUNET if with_detector else None)
    assert lab.shape == img.shape[:2] and lab.dtype == np.uint8
    assert set(np.unique(lab)) <= set(parsing.LABELS)
    assert lab[125, 200] == 1 and lab[120, 245] == 1   # her cheeks
    assert lab[45, 220] == 13                     # her blonde hair is hair, not skin
    assert lab[30, 60] == 0                       # the flag
    assert lab[450, 200] == 18                    # the suit


def test_parse_face_without_a_face_warns_and_labels_background():
    rng = np.random.default_rng(0)
    img = np.clip(rng.normal(0.5, 0.02, (96, 96, 3)), 0, 1).astype(np.float32)
    with pytest.warns(UserWarning, match="no face found"):
        lab = parsing.parse_face(img)
    assert (lab == 0).all()


def test_parse_face_rejects_bad_images():
    with pytest.raises(InputError, match=r"^image is 4×4 pixels; both sides must be at least 16 pixels$"):
        parsing.parse_face(np.zeros((4, 4)))
    with pytest.raises(InputError, match=r"^image has 5 channels \(shape \(20, 20, 5\)\); expected 1 \(gray\), 3 \(RGB\) or 4 \(RGBA\)$"):
        parsing.parse_face(np.zeros((20, 20, 5), np.float32))
    bad = np.zeros((20, 20, 3), np.float32)
    bad[0, 0, 0] = np.nan
    with pytest.raises(InputError, match=r"^image contains 1 NaN or infinite values$"):
        parsing.parse_face(bad)


def test_parse_face_takes_what_the_vectorizer_takes(tmp_path):
    """8-bit arrays and image files are the same portrait as floats in [0, 1]
    (an 8-bit array used to be read as values up to 255: no face at all)."""
    from skimage import data
    from pvgcl.io.images import write_image
    photo = data.astronaut()[::2, ::2]
    expected = parsing.parse_face(photo.astype(np.float32) / 255)
    assert (expected == 13).any() and (expected == 1).any()      # hair and skin found
    assert np.array_equal(parsing.parse_face(photo), expected)
    write_image(tmp_path / "astronaut.png", photo)
    assert np.array_equal(parsing.parse_face(tmp_path / "astronaut.png"), expected)


def _iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


def test_parse_face_on_the_shared_label_maps():
    if not (DATA / "parsing").is_dir():
        pytest.skip(f"shared data folder {DATA} is absent (only in the development workspace)")
    from pvgcl.io.images import read_image, read_label_map
    hair, face = [], []
    for path in sorted((DATA / "parsing").glob("*_gt.png"))[:2]:
        name = path.stem.rsplit("_", 1)[0]
        img = read_image(DATA / "portraits" / f"{name}.jpg")
        img = img[::2, ::2].copy()
        truth = read_label_map(path, img.shape[:2])
        lab = parsing.parse_face(img, detector=YUNET if YUNET.is_file() else None)
        hair.append(_iou(truth == 13, lab == 13))
        face.append(_iou(np.isin(truth, FACE_IDS), np.isin(lab, FACE_IDS)))
    # Loose floors (bench/parsing.py measures the targets on all maps).
    assert min(hair) > 0.6 and min(face) > 0.75


def test_warm_teeth_are_the_mouth():
    """celebahq_test_1's teeth carry chroma 17-27 (a warm photo): they were
    all lips (95 % of the shared map's mouth), which a lip recolour tinted."""
    if not (DATA / "parsing").is_dir():
        pytest.skip(f"shared data folder {DATA} is absent (only in the development workspace)")
    from pvgcl.io.images import read_image, read_label_map
    img = read_image(DATA / "portraits" / "celebahq_test_1.jpg")
    truth = read_label_map(DATA / "parsing" / "celebahq_test_1_pred.png", img.shape[:2]) == 10
    lab = parsing.parse_face(img)
    assert _iou(truth, lab == 10) > 0.3
    assert np.isin(lab[truth], (11, 12)).mean() < 0.7


def _tiny_model(path, in_shape=(1, 3, 64, 64), classes=19, bias_class=13):
    """A 1×1 convolution net: class scores are a fixed function of RGB."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    weight = np.zeros((classes, in_shape[1], 1, 1), np.float32)
    bias = np.zeros(classes, np.float32)
    if classes > bias_class:
        weight[bias_class, 0, 0, 0] = 1.0        # class 13 wins where red is high
        bias[1] = 0.5                            # class 1 elsewhere
    graph = helper.make_graph(
        [helper.make_node("Conv", ["x", "w", "b"], ["y"])], "tiny",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, list(in_shape))],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT,
                                       [in_shape[0], classes, in_shape[2], in_shape[3]])],
        [numpy_helper.from_array(weight, "w"), numpy_helper.from_array(bias, "b")])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.save(model, str(path))
    return path


def test_parsing_model_path(tmp_path):
    model = _tiny_model(tmp_path / "tiny.onnx")
    img = np.zeros((80, 120, 3), np.float32)
    img[:, 60:, 0] = 1.0                          # right half red
    lab = parsing.parse_face(img, model=model)
    assert lab.shape == (80, 120) and lab.dtype == np.uint8
    # Normalised red: (1 - 0.485) / 0.229 = 2.25 > 0.5 → hair; (0 - 0.485)/0.229 < 0.5 → skin.
    assert (lab[:, :55] == 1).all() and (lab[:, 65:] == 13).all()


def test_parsing_model_of_the_wrong_shape(tmp_path):
    model = _tiny_model(tmp_path / "bad.onnx", classes=5)
    msg = ("face-parsing model must take one N×3×H×W image and return N×19×H×W class scores; "
           "it takes [(1, 3, 64, 64)] and returns [(1, 5, 64, 64)]")
    with pytest.raises(InputError) as err:
        parsing.parse_face(np.zeros((32, 32, 3), np.float32), model=model)
    assert str(err.value) == msg


def test_parsing_model_missing_file(tmp_path):
    with pytest.raises(InputError, match="face-parsing model .* does not exist"):
        parsing.parse_face(np.zeros((32, 32, 3), np.float32), model=tmp_path / "none.onnx")


@pytest.mark.parametrize("coarse_factor, refine", [(1.0, True), (1.5, True), (2.0, True),
                                                   (1.6, False), (2.0, False)])
def test_grabcut_coarse_to_fine_finds_a_disc(coarse_factor, refine):
    # A noisy orange disc on a noisy blue ground, seeded only near its centre
    # and in the corners: the cut (direct, coarse to fine or coarse only, as
    # the person cut runs) is the disc, and the seeds keep their side.
    import cv2
    from pvgcl.vectorization import face_parts
    rng = np.random.default_rng(1)
    yy, xx = np.mgrid[0:160, 0:192]
    disc = (yy - 84) ** 2 + (xx - 90) ** 2 < 50 ** 2
    bgr = np.where(disc[..., None], (40, 120, 230), (200, 90, 30)) + rng.normal(0, 18, (160, 192, 3))
    bgr = np.clip(bgr, 0, 255).astype(np.uint8)
    trimap = np.full(disc.shape, cv2.GC_PR_BGD, np.uint8)
    trimap[(yy - 84) ** 2 + (xx - 90) ** 2 < 70 ** 2] = cv2.GC_PR_FGD
    trimap[(yy - 84) ** 2 + (xx - 90) ** 2 < 10 ** 2] = cv2.GC_FGD
    trimap[:12, :12] = cv2.GC_BGD
    cut = face_parts._grabcut(bgr, trimap, coarse_factor, refine=refine)
    assert cut.shape == disc.shape and cut.dtype == bool
    assert _iou(cut, disc) > 0.97
    assert cut[trimap == cv2.GC_FGD].all() and not cut[trimap == cv2.GC_BGD].any()


def _disc_scene():
    """A noisy orange disc on a noisy blue ground and a trimap seeded near its
    centre and in a corner (BGR uint8, trimap, disc)."""
    import cv2
    rng = np.random.default_rng(1)
    yy, xx = np.mgrid[0:160, 0:192]
    r2 = (yy - 84) ** 2 + (xx - 90) ** 2
    disc = r2 < 50 ** 2
    bgr = np.where(disc[..., None], (40, 120, 230), (200, 90, 30)) + rng.normal(0, 18, (160, 192, 3))
    trimap = np.full(disc.shape, cv2.GC_PR_BGD, np.uint8)
    trimap[r2 < 70 ** 2] = cv2.GC_PR_FGD
    trimap[r2 < 10 ** 2] = cv2.GC_FGD
    trimap[:12, :12] = cv2.GC_BGD
    return np.clip(bgr, 0, 255).astype(np.uint8), trimap, disc


def test_grabcut_iterations_one_call_each_are_one_cut_and_stop_when_still():
    """GrabCut's iterations run one call each are the cut of one call of all
    of them (bit for bit); with a share, they stop after the first iteration
    that moves at most that share of the pixels."""
    import cv2
    from pvgcl.vectorization import face_parts as fp
    bgr, trimap, disc = _disc_scene()
    cv2.setRNGSeed(0)
    whole = trimap.copy()
    cv2.grabCut(bgr, whole, None, np.zeros((1, 65)), np.zeros((1, 65)), fp.GRABCUT_ITERATIONS,
                cv2.GC_INIT_WITH_MASK)
    moved = []
    real = cv2.grabCut

    def counting(image, mask, *args):
        before = np.isin(mask, fp.FOREGROUND)
        out = real(image, mask, *args)
        moved.append(int((np.isin(mask, fp.FOREGROUND) != before).sum()))
        return out

    cv2.grabCut = counting
    try:
        cv2.setRNGSeed(0)
        stepwise = trimap.copy()
        ran = fp._iterate_until_still(bgr, stepwise, (np.zeros((1, 65)), np.zeros((1, 65))),
                                      fp.GRABCUT_ITERATIONS, cv2.GC_INIT_WITH_MASK, -1.0)
        np.testing.assert_array_equal(stepwise, whole)
        assert ran == fp.GRABCUT_ITERATIONS
        moved.clear()
        cut = fp._grabcut(bgr, trimap, still_share=0.01)
    finally:
        cv2.grabCut = real
    # the disc is found at once; the next iteration moves (almost) nothing
    assert len(moved) < fp.GRABCUT_ITERATIONS and moved[-1] <= 0.01 * disc.size
    assert all(m > 0.01 * disc.size for m in moved[1:-1])
    assert _iou(cut, disc) > 0.97


def test_texture_energy_tells_strands_from_a_blur_at_any_brightness():
    import cv2
    from pvgcl.vectorization.face_parts import texture_energy
    rng = np.random.default_rng(2)
    strands = np.repeat(rng.uniform(0.3, 0.7, (1, 256)), 256, axis=0)     # vertical strands
    strands = cv2.GaussianBlur(strands.astype(np.float32), (0, 0), 0.7)
    blurred = cv2.GaussianBlur(strands, (0, 0), 8)
    rgb = lambda grey: np.repeat(grey[..., None], 3, axis=2)              # noqa: E731
    e_strands = texture_energy(rgb(strands), (64, 64))[16:48, 16:48].mean()
    e_blur = texture_energy(rgb(blurred), (64, 64))[16:48, 16:48].mean()
    e_dark = texture_energy(rgb(0.3 * strands), (64, 64))[16:48, 16:48].mean()
    assert e_strands > 10 * e_blur
    assert 0.6 < e_dark / e_strands < 1.2         # contrast, not brightness


def test_smooth_hair_beside_the_head_is_background():
    # A parse with hair all around the face: a smooth blob of "hair" that
    # joins the background becomes background; textured hair, and a smooth
    # patch enclosed by hair or on the face's edge, stay.
    from pvgcl.vectorization import face_parts as fp
    shape = (192, 192)
    frame = fp.FaceFrame(np.array([[80.0, 80], [112, 80], [96, 100], [84, 118], [108, 118]]), shape)
    labels = np.zeros(shape, np.uint8)
    head = ((frame.U - frame.centre_u) / 1.8) ** 2 + ((frame.V + 0.4) / 2.0) ** 2 < 1
    labels[head] = fp.HAIR
    labels[frame.face_radius() < 1] = fp.SKIN
    energy = np.ones(shape, np.float32)
    yy, xx = np.mgrid[0:192, 0:192]
    wall = head & (xx > 140) & (yy > 60) & (yy < 120)            # reaches the head's edge
    enclosed = head & ((xx - 96) ** 2 + (yy - 28) ** 2 < 8 ** 2)  # inside the crown's hair
    rim = (frame.face_radius() > 1) & (frame.face_radius() < 1.1) & head
    for patch in (wall, enclosed, rim):
        energy[patch] = 0.05
    fp._drop_smooth_hair(labels, energy, frame)
    assert (labels[wall & ~(frame.face_radius(fp.SMOOTH_HAIR_FACE_MARGIN) < 1)] == fp.BG).mean() > 0.95
    assert (labels[enclosed] == fp.HAIR).all()
    assert (labels[rim] == fp.HAIR).all()
    textured = head & (labels != fp.SKIN) & (energy == 1) & (xx < 60)
    assert textured.any() and (labels[textured] == fp.HAIR).all()


def test_wall_inside_the_hair_border_is_background():
    # GrabCut carried the hair label 3 px into a smooth white wall: those
    # pixels become background; hair-coloured pixels of the band, smooth or
    # not, and textured wall-coloured ones stay hair.
    import cv2
    from pvgcl.vectorization import face_parts as fp
    shape = (96, 96)
    rng = np.random.default_rng(3)
    rgb = np.empty(shape + (3,), np.float32)
    rgb[:, :48] = (0.25, 0.13, 0.07) + rng.normal(0, 0.03, (96, 48, 1))   # hair
    rgb[:, 48:] = (0.9, 0.89, 0.87)                                        # wall
    bgr = (np.clip(rgb[:, :, ::-1], 0, 1) * 255).astype(np.uint8)
    labels = np.zeros(shape, np.uint8)
    labels[:, :51] = fp.HAIR
    energy = np.ones(shape, np.float32)
    energy[:, 48:] = 0.05
    energy[:, 46:48] = 0.05                 # the hair's own smooth edge
    energy[60:70, 48:51] = 1.0              # textured: not a wall
    lab = cv2.cvtColor(bgr, cv2.COLOR_BGR2Lab).astype(np.float64)
    fp._refine_hair_border(labels, lab, energy)
    wall_band = np.zeros(shape, bool)
    wall_band[:, 48:51] = True
    wall_band[60:70] = False
    assert (labels[wall_band] == fp.BG).all()
    assert (labels[:, :48] == fp.HAIR).all()
    assert (labels[60:70, 48:51] == fp.HAIR).all()


def _full_haar_scan(image):
    """The face box of a scan from HAAR_MIN_FACE, neighbours 5 then 3 (the
    reference the coarse-first scan must agree with)."""
    import cv2
    scale = min(1.0, parsing.HAAR_SIDE / max(image.shape[:2]))
    gray = cv2.cvtColor((np.clip(image, 0, 1) * 255).astype(np.uint8), cv2.COLOR_RGB2GRAY)
    if scale < 1:
        gray = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    side = max(12, int(parsing.HAAR_MIN_FACE * max(gray.shape)))
    for neighbours in (5, 3):
        faces = parsing._haar_cascade().detectMultiScale(gray, 1.1, neighbours, minSize=(side, side))
        for box in sorted(faces, key=lambda f: -f[2] * f[3]):
            if parsing._has_eyes(gray, *box[:3]):
                return np.asarray(box, np.float64) / scale
    return None


def test_haar_face_scans_coarse_first_and_finds_the_full_scans_box(monkeypatch):
    """A face that fills most of the image is taken from the coarse scan; a
    small one (the astronaut's) from the full scan; both boxes are the full
    scan's."""
    img = _astronaut()
    tight = img[45:182, 151:288]                 # her face fills 70 % of it
    scans = []
    original = parsing._largest_with_eyes
    monkeypatch.setattr(parsing, "_largest_with_eyes",
                        lambda c, g, n, m: scans.append(m) or original(c, g, n, m))
    for image, coarse_only in ((tight, True), (img, False)):
        scans.clear()
        face = parsing._haar_face(image)
        np.testing.assert_array_equal(face["box"], _full_haar_scan(image))
        long_side = min(max(image.shape[:2]), parsing.HAAR_SIDE)
        assert (max(12, int(parsing.HAAR_MIN_FACE * long_side)) not in scans) == coarse_only


def test_parts_mask_is_isin_for_any_label_map():
    from pvgcl.labels import FACE, SKIN_PARTS, parts_mask
    rng = np.random.default_rng(0)
    for dtype in (np.uint8, np.int32):
        lab = rng.integers(0, 19, (50, 60)).astype(dtype)
        for ids in (SKIN_PARTS, FACE, (), (300, 1, -2), np.array([1, 17])):
            np.testing.assert_array_equal(parts_mask(lab, ids), np.isin(lab, ids))


def test_a_dark_collar_below_the_chin_is_clothing_not_hair():
    """The astronaut's black turtleneck is nearer her hair's colour than the
    orange suit's, but no hair of the head reaches it: clothing (it was hair,
    and a hair recolour painted it).  Her hair stays hair."""
    from skimage import data
    lab = parsing.parse_face(data.astronaut())
    collar = lab[170:210, 180:250]                 # below the chin, in front of the neck
    assert (collar == 13).mean() == 0.0
    assert (collar == 18).mean() > 0.5
    assert (lab[20:100, 150:300] == 13).sum() > 5000  # the hair on her head
