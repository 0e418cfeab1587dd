"""No refactor changes an image: the matrix of ``tests/image_hashes.py`` against its recorded hashes.

``tests/data/image_hashes.json`` was written on ``main`` after the colour change (issue 13), before the
method registry and the package layout of issue 14; every one of its 168 renders (every method, model
and the options that select other code paths, perspective and orthographic, NaN voxels) must come out
bit for bit the same. Float32 kernels compiled for another processor or Warp version may round
differently, which is no regression: there the test skips, saying why.
"""

import json
from pathlib import Path

import pytest

import image_hashes

RECORDED = Path(__file__).with_name("data") / "image_hashes.json"


def test_every_image_is_bit_identical_to_the_recorded_one():
    recorded = json.loads(RECORDED.read_text())
    here = image_hashes.platform_key()
    if recorded["platform"] != here:
        pytest.skip(f"hashes recorded on {recorded['platform']}, this is {here}")
    diff = image_hashes.check(RECORDED)
    assert not diff, f"{len(diff)} of {len(recorded['images'])} images differ: {sorted(diff)[:5]}"
