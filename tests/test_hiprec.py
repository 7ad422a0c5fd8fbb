"""Machine-independent numbers: roots, rounding, small matrices, the Riccati gain, bit for bit.

Each result is compared with an exact value computed another way (fractions, IEEE square
roots) as bit patterns, or with itself from other starting values: the point of
:mod:`cdmgen.hiprec` is that no float starting value (LAPACK's, which differs by kernel)
shows in the result.
"""

from __future__ import annotations

import math
from fractions import Fraction as Q

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from cdmgen import exact, hiprec
from cdmgen.codegen.lower import _nearest_power_of_two
from cdmgen.design import analysis, riccati

MP = hiprec.MP


def _poly_from(real: list[Q], quads: list[tuple[Q, Q]]) -> exact.Poly:
    """prod (s - r) * prod (s^2 - 2 sigma s + sigma^2 + w^2), exactly."""
    p: exact.Poly = (Q(1),)
    for r in real:
        p = exact.mul(p, (Q(1), -r))
    for s, w in quads:
        p = exact.mul(p, (Q(1), -2 * s, s * s + w * w))
    return p


rationals = st.fractions(min_value=-50, max_value=50, max_denominator=64).filter(
    lambda q: q != 0)


@given(st.lists(rationals, min_size=1, max_size=6, unique=True),
       st.lists(st.tuples(rationals, st.fractions(min_value=Q(1, 8), max_value=40,
                                                   max_denominator=16)),
                max_size=3, unique_by=lambda t: t[0]))
@settings(max_examples=80, deadline=None)
def test_roots_are_the_exact_roots_correctly_rounded(real: list[Q],
                                                     quads: list[tuple[Q, Q]]) -> None:
    got = analysis.poles(_poly_from(real, quads))
    want = sorted([complex(float(r), 0.0) for r in real]
                  + [complex(float(s), sgn * float(w)) for s, w in quads for sgn in (1, -1)],
                  key=lambda z: (z.real, z.imag))
    assert [(z.real.hex(), z.imag.hex()) for z in got] == \
        [(z.real.hex(), z.imag.hex()) for z in want]


def test_irrational_roots_are_the_ieee_square_roots() -> None:
    # s^2 - c: +-sqrt(c), which IEEE 754 rounds correctly; s^2 + c: +-j sqrt(c)
    for c in (2, 3, 5, 7, 1e-3, 12345.678, 1e30):
        cq = Q(c)
        root = math.sqrt(float(cq))
        if float(cq) != cq:
            continue
        assert analysis.poles((Q(1), Q(0), -cq)) == [complex(-root), complex(root)]
        assert analysis.poles((Q(1), Q(0), cq)) == [complex(0, -root), complex(0, root)]


def test_multiple_roots_and_clusters_are_exact() -> None:
    p = _poly_from([Q(-1)] * 3 + [Q(-2)], [])
    assert analysis.poles(p) == [-2, -1, -1, -1]
    p = _poly_from([Q(-1), Q(-1)], [(Q(-1, 2), Q(3))] * 2)
    got = analysis.poles(p)
    assert got == [-1, -1, complex(-0.5, -3), complex(-0.5, -3), complex(-0.5, 3),
                   complex(-0.5, 3)]
    # a cluster LAPACK resolves to about 1e-8 only: the refinement has it to the last bit
    e = Q(1, 10**12)
    p = _poly_from([Q(-1), Q(-1) - e, Q(3)], [])
    assert analysis.poles(p) == [float(Q(-1) - e), -1.0, 3.0]
    # roots at the origin are exact zeros
    assert analysis.poles((Q(1), Q(3), Q(0), Q(0))) == [-3, 0, 0]


def _random_poly(seed: int, n: int) -> exact.Poly:
    rng = np.random.default_rng(seed)
    return tuple(Q(float(x)) for x in np.concatenate([[1.0], rng.standard_normal(n)]))


@pytest.mark.parametrize("seed", range(12))
def test_the_roots_do_not_depend_on_the_starting_values(seed: int) -> None:
    p = _random_poly(seed, 6 + seed)
    fast = hiprec.roots(p)
    # another start: LAPACK's roots moved by 1e-7 (conjugates kept), and no float start at
    # all (exact square-free factors, mpmath's own iteration): the same bits
    starts = np.roots([float(c) for c in p])
    rng = np.random.default_rng(seed + 100)
    moved = [z * (1 + 1e-7 * rng.standard_normal()) if z.imag >= 0 else z for z in starts]
    coeffs = hiprec._poly_mp(p)
    again = hiprec._refine_all(coeffs, moved)
    robust = hiprec._robust(p)
    assert again is not None

    def bits(zs: object) -> list[tuple[str, str]]:
        return sorted((hiprec.complex_of(z).real.hex(), hiprec.complex_of(z).imag.hex())
                      for z in zs)  # type: ignore[attr-defined]

    assert bits(fast) == bits(again) == bits(robust)
    assert len(fast) == len(p) - 1
    # and they are roots: LAPACK agrees to its own accuracy
    np.testing.assert_allclose(np.sort_complex([hiprec.complex_of(z) for z in fast]),
                               np.sort_complex(starts), rtol=1e-8)


def test_conjugate_pairs_are_exact_and_real_roots_real() -> None:
    for seed in range(6):
        zs = analysis.poles(_random_poly(seed, 9))
        for z in zs:
            assert z.conjugate() in zs
        assert sum(1 for z in zs if z.imag == 0) % 2 == 1  # odd degree: a real root


@given(st.integers(min_value=-1160, max_value=940), st.integers(min_value=1, max_value=2**80))
@settings(max_examples=300, deadline=None)
def test_to_float_rounds_correctly_subnormals_and_ties_included(e: int, m: int) -> None:
    x = Q(m) * Q(2) ** e
    assert hiprec.to_float(hiprec.mpf(x)).hex() == float(x).hex()
    assert hiprec.to_float(-hiprec.mpf(x)).hex() == (-float(x)).hex()


def test_a_tie_and_the_unambiguity_test() -> None:
    one = MP.mpf(1)
    tie = one + MP.ldexp(1, -53)  # halfway between 1 and its successor
    assert hiprec.to_float(tie) == 1.0  # ties to even
    assert not hiprec.rounds_unambiguously(tie, MP.ldexp(1, -100))
    assert hiprec.rounds_unambiguously(one + MP.ldexp(1, -60), MP.ldexp(1, -70))
    assert hiprec.to_float(tie + MP.ldexp(1, -150)) == math.nextafter(1.0, 2.0)


def test_small_matrix_solve_inverse_and_expm_against_fractions_and_scipy() -> None:
    a = [[Q(4), Q(1), Q(-2)], [Q(1, 3), Q(5), Q(1)], [Q(2), Q(-1), Q(7, 2)]]
    b = [Q(1), Q(-2), Q(3)]
    want = exact.solve(a, b)
    got = hiprec.solve(hiprec.matrix(a), [[x] for x in hiprec.vector(b)])
    assert [hiprec.to_float(r[0]) for r in got] == [float(x) for x in want]
    inv = hiprec.inverse(hiprec.matrix(a))
    eye = hiprec.mul(hiprec.matrix(a), inv)
    assert np.abs(hiprec.to_array(eye) - np.eye(3)).max() < 1e-50  # 192 bits
    m = np.array([[-1.0, 2.0], [-3.0, -0.5]]) * 0.1
    np.testing.assert_allclose(hiprec.to_array(hiprec.expm(hiprec.matrix(m.tolist()))),
                               scipy.linalg.expm(m), rtol=1e-14)
    with pytest.raises(ZeroDivisionError):
        hiprec.solve(hiprec.matrix([[1, 2], [2, 4]]), hiprec.matrix([[1], [1]]))


def _care_problem(seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    n, m = 5, 2
    a = rng.standard_normal((n, n))
    b = rng.standard_normal((n, m))
    q = np.diag(rng.uniform(0.1, 10, n))
    r = np.diag(rng.uniform(0.1, 10, m))
    return a, b, q, r


@pytest.mark.parametrize("seed", range(4))
def test_the_riccati_gain_does_not_depend_on_lapacks_solution(seed: int) -> None:
    a, b, q, r = _care_problem(seed)
    x = scipy.linalg.solve_continuous_are(a, b, q, r)
    k = riccati.care_gain(a, b, q, r, x)
    np.testing.assert_allclose(k, np.linalg.solve(r, b.T @ x), rtol=1e-9, atol=1e-12)
    rng = np.random.default_rng(seed + 7)
    for scale in (1e-12, 1e-8, 1e-5):
        e = rng.standard_normal(x.shape) * scale * np.abs(x).max()
        k2 = riccati.care_gain(a, b, q, r, x + e + e.T)
        assert k2.tobytes() == k.tobytes(), scale
    # a start far from the stabilizing solution fails loudly, it does not return a gain
    with pytest.raises(ArithmeticError):
        riccati.care_gain(a, b, q, r, -x)


@given(st.floats(min_value=1e-300, max_value=1e300))
@settings(max_examples=300, deadline=None)
def test_nearest_power_of_two_is_round_log2(x: float) -> None:
    k = _nearest_power_of_two(x)
    assert abs(Q(x) - Q(2) ** k) <= abs(Q(x) - Q(2) ** (k + 1)) or \
        Q(x) ** 2 < Q(2) ** (2 * k + 1)
    lo, hi = Q(2) ** (2 * k - 1), Q(2) ** (2 * k + 1)  # 2^(k -/+ 1/2), squared
    assert lo <= Q(x) ** 2 < hi
