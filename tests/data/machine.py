"""The name of what decides float rounding on this machine, stored in the fixtures that hold
numbers computed here (docs/design.md section 15): on a machine of the same name their tests
ask for equal bits, elsewhere for agreement within the rounding of the arithmetic."""

from __future__ import annotations

import platform

import mujoco
import numpy as np
import torch


def machine() -> str:
    """CPU model, the instruction sets numpy and torch dispatch to, and the versions of the
    libraries whose kernels do the arithmetic."""
    try:
        with open("/proc/cpuinfo") as f:
            model = next((line.split(":", 1)[1].strip() for line in f
                          if line.startswith(("model name", "Model"))), platform.processor())
    except OSError:
        model = platform.processor()
    from numpy._core._multiarray_umath import __cpu_features__
    numpy_isa = ([k for k in ("X86_V2", "X86_V3", "X86_V4", "ASIMD", "SVE")
                  if __cpu_features__.get(k)] or ["baseline"])[-1]
    return " | ".join((platform.machine(), model, f"numpy {np.__version__} {numpy_isa}",
                       f"torch {torch.__version__} {torch.backends.cpu.get_cpu_capability()}",
                       f"mujoco {mujoco.__version__}"))


def within_rounding(key: str, got: np.ndarray, want: np.ndarray, share: float,
                    axis: int | None = None) -> None:
    """Integers, booleans and strings equal; floats within `share` of the array's largest
    magnitude (per slice along `axis` if given), NaN where the other has NaN."""
    assert got.shape == want.shape and got.dtype == want.dtype, (key, got.shape, want.shape)
    if want.dtype.kind != "f":
        np.testing.assert_array_equal(got, want, err_msg=key, strict=True)
        return
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want), err_msg=key)
    scale = np.nanmax(np.abs(want), axis=axis, initial=0.0)
    gap = np.abs(got.astype(np.float64) - want.astype(np.float64))
    worst = np.nanmax(gap - share * np.maximum(scale, 1e-300), initial=-1.0)
    assert worst <= 0, f"{key}: differs by more than {share} of its scale"
