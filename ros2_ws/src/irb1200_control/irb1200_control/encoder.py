"""Encoder model: joint angles quantized to a fixed step, rounding to nearest."""

from __future__ import annotations

import numpy as np


class Quantizer:
    def __init__(self, step_rad: float):
        if not (np.isfinite(step_rad) and step_rad > 0):
            raise ValueError(f"encoder step must be positive, got {step_rad}")
        self.step = step_rad

    def __call__(self, q: np.ndarray) -> np.ndarray:
        return np.round(np.asarray(q, dtype=float) / self.step) * self.step

    def values(self, q) -> list[float]:
        """The same quantization of a short sequence (a JointState's six angles) on Python
        floats, where numpy's per-call cost exceeds the arithmetic; both round half to even."""
        step = self.step
        return [round(x / step) * step for x in q]
