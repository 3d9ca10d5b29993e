from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.support.embed_data import textured_image
from vtslam_cli.errors import InputError
from vtslam_cli.io.images import read_image_bgr


def test_reads_bgr(tmp_path: Path) -> None:
    image = textured_image(0)
    cv2.imwrite(str(tmp_path / "a.png"), image)
    out = read_image_bgr(tmp_path / "a.png")
    assert out.dtype == np.uint8 and np.array_equal(out, image)


@pytest.mark.parametrize(("case", "match"), [("missing", "not found"), ("empty", "empty"),
                                             ("garbage", "cannot be decoded"), ("truncated", "truncated")])
def test_bad_images_name_the_file(tmp_path: Path, case: str, match: str) -> None:
    path = tmp_path / "frame.jpeg"
    if case == "empty":
        path.write_bytes(b"")
    elif case == "garbage":
        path.write_bytes(b"\x00not an image at all")
    elif case == "truncated":
        cv2.imwrite(str(path), textured_image(1, (120, 160)))
        path.write_bytes(path.read_bytes()[:400])
    with pytest.raises(InputError, match=match) as caught:
        read_image_bgr(path)
    assert str(path) in str(caught.value) and "\n" not in str(caught.value)
