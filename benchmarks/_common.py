"""Small helpers shared by the benchmarks: seeded streams, results files, messages."""

from __future__ import annotations

import json
import math
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np


def stream(seed: int, *keys: int) -> np.random.Generator:
    """Give an independent generator for (seed, keys...): same keys, same numbers, any order."""
    return np.random.default_rng([seed, *keys])


def say(message: str) -> None:
    """Print a message for the person running the benchmark on stderr (stdout stays for data)."""
    print(message, file=sys.stderr, flush=True)


def _jsonable(value: Any) -> Any:
    """Give value with numpy scalars and arrays turned into JSON types and NaN/inf into null."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, data: dict[str, Any]) -> Path:
    """Give the path written: data as compact JSON (results/ is kept small), its folder created
    if missing."""
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(_jsonable(data), separators=(",", ":"), allow_nan=False)
    path.write_text(text + "\n")
    return path


def save_figure(fig: Any, path: Path, dpi: int = 120) -> Path:
    """Give the path written: the matplotlib figure laid out, saved as PNG and closed."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    # 64 colours are plenty for line plots and keep results/ small (Pillow comes with matplotlib).
    from PIL import Image

    with Image.open(path) as image:
        small = image.convert("RGB").quantize(colors=64)
    small.save(path, optimize=True)
    return path


def environment() -> dict[str, str]:
    """Give the versions and machine a result was measured with."""
    import scipy

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "machine": platform.machine(),
        "cpu": _cpu_model(),
        "blas": _blas_kernels(),
        "mujoco": _version_of("mujoco"),
        "system": platform.system(),
    }


def machine(env: dict[str, Any]) -> dict[str, str]:
    """Gives what decides whether two runs of the same seeded code are the same runs: the CPU
    and the kernels its BLAS chose ("unknown" where an older result did not record them)."""
    return {"cpu": str(env.get("cpu", "unknown")), "blas": str(env.get("blas", "unknown"))}


def other_machine(there: dict[str, Any], here: dict[str, Any]) -> bool:
    """Tells whether two results' machines (`machine`) differ: a known field that differs (an
    unknown one is not taken as a difference)."""
    a, b = machine(there), machine(here)
    return any(a[k] != b[k] and "unknown" not in (a[k], b[k]) for k in a)


def _blas_kernels() -> str:
    """Gives each loaded BLAS with the kernels it chose for this CPU (OpenBLAS's
    "architecture"): two machines whose kernels differ round differently in the last bits, so
    a chaotic run (a GP's, MuJoCo's) takes another path on each."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return "unknown"
    found = [
        f"{info.get('internal_api')} {info.get('version')} {info.get('architecture', '')}".strip()
        for info in threadpool_info()
        if info.get("user_api") == "blas"
    ]
    return "; ".join(sorted(set(found))) or "unknown"


def _version_of(package: str) -> str:
    """Gives an installed package's version, or "not installed"."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(package)
    except PackageNotFoundError:
        return "not installed"


def _cpu_model() -> str:
    """Gives the CPU's model name (Linux), else what platform knows. BLAS picks its kernels by
    CPU, so the last bits of a result, and a chaotic run's path, can differ between CPUs."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def git_revision(*paths: str) -> dict[str, Any]:
    """Give the commit the code was run at and whether the given paths had local changes."""

    def git(*args: str) -> str:
        done = subprocess.run(["git", *args], capture_output=True, text=True, check=False)
        return done.stdout.strip() if done.returncode == 0 else ""

    return {
        "commit": git("rev-parse", "HEAD") or None,
        "local_changes": bool(git("status", "--porcelain", "--", *paths)),
    }
