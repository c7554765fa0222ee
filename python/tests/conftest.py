"""Shared fixtures: the repository root and the Rust test vectors.

The vectors are written at test time by the Rust program
``tests/examples/python_vectors.rs`` (``cargo run --release -p tfa-tests
--example python_vectors``): seeded random states stepped by the generated
controllers of ``tfa-generated`` and by the Rust interpreter. Set
``TFA_VECTORS`` to a file it wrote to skip the cargo call (CI does: it runs
the binary its test step built).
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
                "--manifest-path", str(REPO / "Cargo.toml"),
                "-p", "tfa-tests", "--example", "python_vectors", "--", str(path),
            ],
            check=True,
        )
    with open(path) as f:
        return json.load(f)
