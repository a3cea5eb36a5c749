"""sin and cos of one angle together, as a polynomial (float64 and float32).

NOTE: XLA's CPU sin and cos are separate calls with their own range reductions; the
criterion needs both of ~9 angles at every sample, and a shared reduction plus two short
polynomials is several times cheaper and fuses with the arithmetic around it
(benchmarks/NOTES.md). The reduction subtracts k pi/2 in three parts (Cody-Waite), exact
for |x| <= ANGLE_MAX; the Taylor polynomials on |r| <= pi/4 are accurate to about one ulp
(tests/test_fast_criterion.py). The derivative is defined as the exact pair (cos, -sin).
Angles beyond ANGLE_MAX still give finite values in [-1, 1], but not accurate ones:
the criterion penalises gaits whose angles reach that far (docs/gait.md).
"""

from __future__ import annotations

import functools
from fractions import Fraction

import jax
import jax.numpy as jnp
import numpy as np

ANGLE_MAX = 1.0e4  # rad: the range of exact reduction (|k| < 2^13)

# pi/2 to 60 digits, split into three float64 parts of 40, 40 and 53 bits
_PI_2 = Fraction("1.57079632679489661923132169163975144209858469968755291048747")


def _split(x: Fraction, bits: int) -> float:
    """x rounded toward zero to `bits` significant bits."""
    e = int(np.floor(np.log2(float(x))))
    scale = Fraction(2) ** (bits - 1 - e)
    return float(Fraction(int(x * scale)) / scale)


_P1 = _split(_PI_2, 40)
_P2 = _split(_PI_2 - Fraction(_P1), 40)
_P3 = float(_PI_2 - Fraction(_P1) - Fraction(_P2))
_TWO_OVER_PI = float(1 / _PI_2)

# Taylor coefficients: sin r = r (1 + r2 (S1 + r2 (S2 + ...))), cos r = 1 + r2 (C1 + ...)
_S = tuple((-1) ** k / float(np.prod(np.arange(1, 2 * k + 2, dtype=float))) for k in range(1, 8))
_C = tuple((-1) ** k / float(np.prod(np.arange(1, 2 * k + 1, dtype=float))) for k in range(1, 9))


def _horner(coefs, x):
    out = coefs[-1]
    for c in coefs[-2::-1]:
        out = c + x * out
    return out


@jax.custom_jvp
def sincos(x):
    """(sin x, cos x), elementwise, one range reduction for both."""
    return _sincos(jnp.asarray(x))


# NOTE: jitted (and inlined where it is called) so that jax traces the polynomial once
# per shape and reuses it: the criterion calls sincos ~50 times in one trace, and a
# custom_jvp function traces its body afresh at each call (benchmarks/NOTES.md 30). The
# program's operations are the same either way.
@functools.partial(jax.jit, inline=True)
def _sincos(x):
    k = jnp.round(jnp.clip(x, -ANGLE_MAX, ANGLE_MAX) * _TWO_OVER_PI)
    r = ((x - k * _P1) - k * _P2) - k * _P3
    r = jnp.clip(r, -0.7854, 0.7854)  # only beyond ANGLE_MAX is it ever clipped
    r2 = r * r
    s = r + r * r2 * _horner(_S, r2)
    c = 1.0 + r2 * _horner(_C, r2)
    n = k - 4.0 * jnp.floor(k * 0.25)  # quadrant 0..3
    odd = (n == 1.0) | (n == 3.0)
    sin_x = jnp.where(odd, c, s)
    cos_x = jnp.where(odd, s, c)
    sin_x = jnp.where(n >= 2.0, -sin_x, sin_x)
    cos_x = jnp.where((n == 1.0) | (n == 2.0), -cos_x, cos_x)
    return sin_x, cos_x


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    s, c = sincos(x)
    return (s, c), (c * dx, -s * dx)
