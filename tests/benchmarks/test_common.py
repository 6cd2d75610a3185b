"""What every benchmark's JSON records of the machine: enough to tell whether two results can
be compared bit for bit (the same BLAS kernels and MuJoCo), not only the same code."""

from __future__ import annotations

from importlib.metadata import version

import numpy as np

from benchmarks._common import environment


def test_the_environment_names_the_blas_kernels_and_the_physics():
    np.ones((4, 4)) @ np.ones((4, 4))  # numpy's BLAS is loaded with numpy; use it anyway
    env = environment()
    assert env["numpy"] == np.__version__
    assert env["mujoco"] == version("mujoco")
    # OpenBLAS reports the kernels it chose for this CPU ("Haswell", "SkylakeX", "Zen", ...):
    # the runs of two machines whose kernels differ are not comparable to the bit.
    assert "openblas" in env["blas"]
    assert env["blas"] != "unknown"
    assert env["cpu"]
