"""CelebAMask-HQ face-parsing label ids: the one table every module uses.

A label map (what :func:`pvgcl.parse_face` returns and ``--parsing`` reads)
is an H×W uint8 array of these ids.  The groups below are the parts the
pipeline, the edits and the metrics treat alike.
"""
import numpy as np

#: Label names in id order (CelebAMask-HQ's 19 classes).
NAMES = ("background", "skin", "nose", "eyeglasses", "left_eye", "right_eye", "left_brow",
         "right_brow", "left_ear", "right_ear", "mouth", "upper_lip", "lower_lip", "hair", "hat",
         "earring", "necklace", "neck", "cloth")
(BACKGROUND, SKIN, NOSE, EYEGLASSES, L_EYE, R_EYE, L_BROW, R_BROW, L_EAR, R_EAR, MOUTH,
 U_LIP, L_LIP, HAIR, HAT, EARRING, NECKLACE, NECK, CLOTH) = range(len(NAMES))

#: The face region of the metrics and of the parser's score: skin with the
#: nose, eyes, brows, mouth and lips.
FACE = (SKIN, NOSE, L_EYE, R_EYE, L_BROW, R_BROW, MOUTH, U_LIP, L_LIP)
#: Features that must stay sharp: eyeglasses, eyes, brows, mouth, lips.
FEATURES = (EYEGLASSES, L_EYE, R_EYE, L_BROW, R_BROW, MOUTH, U_LIP, L_LIP)
#: Skin-coloured parts: skin, nose, ears and neck.
SKIN_PARTS = (SKIN, NOSE, L_EAR, R_EAR, NECK)
#: Accessories: hat, earring, necklace.
ACCESSORIES = (HAT, EARRING, NECKLACE)


def parts_mask(labels, ids):
    """``np.isin(labels, ids)``: where a label map holds one of ``ids``.

    A uint8 map (every label map of the pipeline) goes through a 256-entry
    lookup table, a fifth of ``np.isin``'s time at a megapixel.
    """
    labels = np.asarray(labels)
    if labels.dtype != np.uint8:
        return np.isin(labels, ids)
    table = np.zeros(256, bool)
    table[[int(i) for i in np.ravel(ids) if 0 <= i < 256]] = True
    return np.take(table, labels)
