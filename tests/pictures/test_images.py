"""PNG files: the pixels written are the pixels read back, for every image kind written."""

import io

import numpy as np
import pytest
from PIL import Image

from dreamplan.pictures.images import encode_png, save_png


@pytest.mark.parametrize("shape", [(1, 1, 3), (5, 7, 3), (192, 384, 3), (4, 3), (6, 2, 4), (259, 2346, 3)])
def test_png_decodes_to_the_same_pixels(shape):
    image = np.random.default_rng(0).integers(0, 256, shape, dtype=np.uint8)
    image[: shape[0] // 2] = image[0]  # repeated rows, as upscaled pictures have
    back = np.asarray(Image.open(io.BytesIO(encode_png(image))))
    assert back.shape == image.shape
    np.testing.assert_array_equal(back, image)


def test_save_png_writes_a_file_anyone_can_open(tmp_path):
    image = np.kron(np.arange(48, dtype=np.uint8).reshape(4, 4, 3), np.ones((8, 8, 1), np.uint8))
    path = save_png(tmp_path / "picture.png", image)
    with Image.open(path) as im:
        assert im.format == "PNG" and im.mode == "RGB" and im.size == (32, 32)
        np.testing.assert_array_equal(np.asarray(im), image)


def test_an_image_png_cannot_hold_is_refused_by_name():
    with pytest.raises(ValueError, match=r"\(H, W, 3\).*got shape \(3, 3, 2\)"):
        encode_png(np.zeros((3, 3, 2), np.uint8))
