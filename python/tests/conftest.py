"""Shared fixtures: the repository root and the Rust test vectors.

The vectors are written at test time by the Rust program
``python/vectors`` (``tfa-python-vectors``): seeded random states stepped
by the generated controllers of ``tfa-generated`` and by the Rust
interpreter. Set ``TFA_VECTORS`` to a file it wrote to skip the build
(CI does, after building it once).
"""

import json
import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def repo():
    return REPO


@pytest.fixture(scope="session")
def vectors(tmp_path_factory):
    path = os.environ.get("TFA_VECTORS")
    if not path:
        path = tmp_path_factory.mktemp("vectors") / "vectors.json"
        subprocess.run(
            [
                "cargo", "run", "--release", "-q",
                "--manifest-path", str(REPO / "python" / "Cargo.toml"),
                "-p", "tfa-python-vectors", "--", str(path),
            ],
            check=True,
        )
    with open(path) as f:
        return json.load(f)
