"""Gradients against central differences along random unit directions."""

import jax
import numpy as np


def check_directional(fn, x, *, seed: int, n: int = 3, h: float = 1e-8, rtol: float = 1e-5):
    """jax.grad(fn)(x) . d against (fn(x + h d) - fn(x - h d)) / 2h for n random unit
    directions d, to rtol x max(1, |difference|)."""
    g = np.asarray(jax.grad(fn)(x))
    rng = np.random.default_rng(seed)
    for _ in range(n):
        d = rng.normal(size=np.shape(x))
        d /= np.linalg.norm(d)
        fd = (float(fn(x + h * d)) - float(fn(x - h * d))) / (2 * h)
        assert abs(g @ d - fd) < rtol * max(1.0, abs(fd)), (g @ d, fd)
