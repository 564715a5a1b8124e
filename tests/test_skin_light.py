"""The light layers of stage 5: added white, skin material, and lights found twice."""
import numpy as np

from pvgcl.vectorization.regions import BELL_SHARE, extract_regions
from pvgcl.vectorization.skin_light import BROAD_SCALE, added_white, light_free, same_material

SIZE = 128
YY, XX = np.mgrid[:SIZE, :SIZE]
SUPPORT = np.ones((SIZE, SIZE), bool)
#: A skin's chroma direction (red up, blue down) and grey level.
CHROMA = np.array([1.0, -0.2, -0.8], np.float32)
GREY = np.float32(0.62)


def _gaussian(sigma, centre=(64, 64)):
    r2 = (XX - centre[0]) ** 2 + (YY - centre[1]) ** 2
    return np.exp(-r2 / (2 * sigma ** 2)).astype(np.float32)[..., None]


def _white(image):
    return added_white(image, light_free(image, SUPPORT, BROAD_SCALE), SUPPORT)


def test_added_white_of_a_shine_on_blotchy_skin_is_the_shine():
    # skin whose saturation varies from pixel to pixel (blotches, freckles),
    # its brightness even: the light-free skin's saturation is that of the
    # mean colour, lower than most pixels', and took only 14-44 % of a shine
    rng = np.random.default_rng(0)
    blotch = rng.random((SIZE, SIZE)).astype(np.float32)[..., None]
    skin = GREY + (0.10 + 0.08 * blotch) * CHROMA
    for centre in ((40, 64), (64, 64), (90, 64)):
        shine = 0.1 * _gaussian(10.0, centre)
        change = _white(skin + shine) - _white(skin)
        assert abs(change[centre[1], centre[0]] - 0.1) <= 0.005


def test_added_white_of_a_shine_on_the_more_saturated_part_is_the_shine():
    # a redder cheek beside a paler forehead: the shine on the cheek was lost
    skin = GREY + (0.10 + 0.08 * (XX < 64)).astype(np.float32)[..., None] * CHROMA
    shine = 0.1 * _gaussian(10.0, (40, 64))
    change = _white(skin + shine) - _white(skin)
    assert abs(change[64, 40] - 0.1) <= 0.005


def test_wrinkled_skin_is_skin_and_a_beard_on_smooth_skin_is_not():
    rng = np.random.default_rng(1)
    skin = GREY + 0.14 * CHROMA * np.ones((SIZE, SIZE, 1), np.float32)
    grain = rng.normal(0, 1, (SIZE, SIZE)).astype(np.float32)[..., None]
    wrinkled = skin * (1 + 0.12 * grain)
    kept = same_material(wrinkled, light_free(wrinkled, SUPPORT), SUPPORT)
    assert kept.mean() >= 0.9
    beard = (YY > 96)[..., None]
    bearded = np.where(beard, wrinkled, skin)
    kept = same_material(bearded, light_free(bearded, SUPPORT), SUPPORT)
    assert kept[YY <= 90].mean() >= 0.95 and kept[YY > 100].mean() <= 0.05


def test_a_light_at_the_support_edge_is_one_region_and_highlights_are_bells():
    # a shadow half off a disc of skin: the greedy fit takes out little of it
    # at a time, and used to give the same light several times over
    support = (XX - 64) ** 2 + (YY - 64) ** 2 <= 40 ** 2
    skin = GREY + 0.14 * CHROMA * np.ones((SIZE, SIZE, 1), np.float32)
    image = skin * (1 - 0.5 * _gaussian(12.0, (100, 64))) + 0.1 * _gaussian(9.0, (50, 56))
    specs = extract_regions(image, support=support)
    centres = [(s.kind, *np.round(s.polygon.mean(axis=0) / 4)) for s in specs]
    assert len(set(centres)) == len(centres)
    highlights = [s for s in specs if s.kind == "highlight"]
    assert highlights
    for spec in highlights:
        cov = np.cov(spec.polygon.T)
        assert spec.feather >= BELL_SHARE * np.sqrt(2 * np.linalg.eigvalsh(cov)[0]) - 1e-9
