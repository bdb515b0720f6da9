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


def test_a_batch_of_pngs_is_recorded_once_and_written_whole(tmp_path, monkeypatch):
    from dreamplan import outdir
    from dreamplan.pictures.images import save_pngs

    records = []
    real = outdir.OutputClaim._write_record
    monkeypatch.setattr(outdir.OutputClaim, "_write_record", lambda self: records.append(1) or real(self))
    rng = np.random.default_rng(2)
    pictures = [
        (tmp_path / "out" / f"imagined_{k}_align.png", rng.integers(0, 256, (16, 24, 3), np.uint8)) for k in range(6)
    ]
    with outdir.claim_out_dir(tmp_path / "out", command="imagine", owned=["imagined_*.png"]) as claim:
        before = len(records)
        assert save_pngs(pictures) == [p for p, _ in pictures]
        assert len(records) - before == 1  # one record for the six files, written before any of them
        assert claim.entries == [p.name for p, _ in pictures]
    for path, image in pictures:
        np.testing.assert_array_equal(np.asarray(Image.open(path)), image)


def test_a_png_of_a_batch_that_cannot_be_written_is_named_and_the_rest_are_written(tmp_path):
    from dreamplan.errors import OutputError
    from dreamplan.pictures.images import save_pngs

    (tmp_path / "b.png").mkdir()  # not a regular file: refused
    image = np.zeros((4, 4, 3), np.uint8)
    with pytest.raises(OutputError, match="b.png"):
        save_pngs([(tmp_path / "a.png", image), (tmp_path / "b.png", image), (tmp_path / "c.png", image)])
    assert (tmp_path / "a.png").is_file() and (tmp_path / "c.png").is_file()
