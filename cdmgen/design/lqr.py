"""An LQR comparison design: integral action on the tracked output, an observer for the rest.

The regulator is the LQR of the plant augmented with the integral of the tracking error,
``z' = y_t - r`` (weights ``design.lqr.q`` by state name, ``qi`` on z, ``r`` on the command).
Only the measured outputs are available (the R-50's flapping state ``a`` is not measured), so
the state is estimated by an observer: a steady-state Kalman filter (``observer: lqe``, white
noise of intensity ``process_noise`` on the command input and ``measurement_noise`` on every
measurement) or pole placement (``observer: poles``, the regulator's poles times ``factor``).
This is an output-feedback controller of the plant's order plus one:

    xh' = A xh + B u + L (y - C xh - D u),   z' = y_t - r,   u = -K xh - ki z

with inputs ``[r; y]``. It is converted exactly (from its float64 matrices) to the polynomial
form ``Ac u = F r - sum_j Bc_j y_j`` so that the same realize / discretize / IR / templates
path builds it, and the same checks (including the CDM indices of its closed loop) apply.
"""

from __future__ import annotations

from collections.abc import Callable
from fractions import Fraction

import numpy as np

from .. import exact
from ..config.core import DesignSpec, LqrSpec
from ..errors import DesignError
from ..plant.core import Plant
from . import analysis, riccati
from .types import ControllerTF, Design, analyze, loop_warnings, signals


def _f(x: object) -> Fraction:
    """A float64 number read exactly (its binary value)."""
    return Fraction(float(x))  # type: ignore[arg-type]


def _exact_float(entry: Callable[[int, int], Fraction], rows: int, cols: int) -> np.ndarray:
    """A float64 matrix whose entries are exact rationals, each rounded once."""
    return np.array([[float(entry(i, j)) for j in range(cols)] for i in range(rows)],
                    dtype=float).reshape(rows, cols)


def lqr_controller(plant: Plant, inp: str, outs: tuple[str, ...], ref: str, spec: LqrSpec
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, float]]:
    """The continuous output-feedback LQR controller ``(Ac, Bc, Cc, Dc)`` over ``[r; y]``.

    Parameters
    ----------
    plant : Plant
        The plant.
    inp : str
        The command (one plant input).
    outs : tuple of str
        The measured outputs the observer reads.
    ref : str
        The tracked output (one of ``outs``).
    spec : LqrSpec
        Weights and observer.

    Returns
    -------
    (ndarray, ndarray, ndarray, ndarray, dict)
        Controller matrices and the named gains (``K_<state>``, ``ki``, ``L_<state>_<y>``).
    """
    import control  # lazy: python-control costs 3 s of import for every CLI call
    a, b_all, c_all, d_all = plant.matrices()
    n = a.shape[0]
    j = plant.input_index(inp)
    rows = [plant.output_index(o, f"design.outputs[{k}]") for k, o in enumerate(outs)]
    b = b_all[:, [j]]
    c = c_all[rows, :]
    d = d_all[np.ix_(rows, [j])]
    t = outs.index(ref)
    qd = np.zeros(n)
    for name, w in spec.q:
        if name not in plant.states:
            raise DesignError(f"{name!r} is not a state of the plant ({', '.join(plant.states)})",
                              f"design.lqr.q.{name}")
        qd[plant.states.index(name)] = w
    if not spec.q:
        # default: unit weight on every measured output (diag C'C, summed exactly)
        qd = _exact_float(lambda i, _j: sum((_f(c[m, i]) ** 2 for m in range(c.shape[0])),
                                            Fraction(0)), n, 1)[:, 0]
    aa = np.block([[a, np.zeros((n, 1))], [c[[t], :], np.zeros((1, 1))]])
    ba = np.vstack([b, d[[t], :]])
    qa = np.diag(np.concatenate([qd, [spec.qi]]))
    ra = np.array([[spec.r]])
    try:
        _k0, x0, _e = control.lqr(aa, ba, qa, ra)
        ka = riccati.care_gain(aa, ba, qa, ra, np.asarray(x0))
    except Exception as exc:  # python-control raises on a non-stabilizable pair
        raise DesignError(f"the LQR has no solution ({exc}): the plant with integral action is "
                          "not stabilizable from this input, or the weights make the problem "
                          "singular", "design.lqr") from None
    k = ka[:, :n]
    ki = float(ka[0, n])
    if spec.observer == "lqe":
        qn = np.array([[spec.process_noise]])
        rn = np.eye(len(outs)) * spec.measurement_noise
        try:
            _l0, p0, _eo = control.lqe(a, b, c, qn, rn)
            # the filter's Riccati equation is the regulator's for (A', C', G Qn G', Rn);
            # G Qn G' is formed exactly (entries b_i qn b_j), then rounded
            gq = _exact_float(lambda i, jj: _f(b[i, 0]) * _f(qn[0, 0]) * _f(b[jj, 0]), n, n)
            el = riccati.care_gain(a.T, c.T, gq, rn, np.asarray(p0)).T
        except Exception as exc:
            raise DesignError(f"the Kalman filter has no solution ({exc}): the plant is not "
                              "detectable from these outputs", "design.lqr.observer") from None
    else:
        a_bk = tuple(tuple(_f(a[i, jj]) - _f(b[i, 0]) * _f(k[0, jj]) for jj in range(n))
                     for i in range(n))
        poles = [p * spec.factor for p in analysis.poles(exact.charpoly(a_bk))]
        try:
            # with several measurements the observer gain is not unique: scipy's choice
            # (and its last bits) can depend on the machine, see docs/guide/determinism.md
            el = np.asarray(control.place(a.T, c.T, poles)).T
        except Exception as exc:
            raise DesignError(f"observer pole placement failed ({exc}); use observer: lqe",
                              "design.lqr.observer") from None
    ny = len(outs)
    # Ac = [[A - B K - L C + L D K, -B ki + L D ki], [0, 0]], each entry formed exactly from
    # the float64 factors and rounded once (a BLAS product's last bit depends on its kernel)
    ld = [[sum((_f(el[i, m]) * _f(d[m, 0]) for m in range(ny)), Fraction(0))]
          for i in range(n)]
    top = _exact_float(lambda i, jj: _f(a[i, jj]) - _f(b[i, 0]) * _f(k[0, jj])
                       - sum((_f(el[i, m]) * _f(c[m, jj]) for m in range(ny)), Fraction(0))
                       + ld[i][0] * _f(k[0, jj]), n, n)
    col = _exact_float(lambda i, _j: -_f(b[i, 0]) * _f(ki) + ld[i][0] * _f(ki), n, 1)
    ac = np.block([[top, col], [np.zeros((1, n)), np.zeros((1, 1))]])
    et = np.zeros((1, ny))
    et[0, t] = 1.0
    bc = np.block([[np.zeros((n, 1)), el], [-np.ones((1, 1)), et]])
    cc = np.hstack([-k, -np.array([[ki]])])
    dc = np.zeros((1, 1 + ny))
    gains = {f"K_{s}": float(k[0, i]) for i, s in enumerate(plant.states)}
    gains["ki"] = ki
    for i, s in enumerate(plant.states):
        for m, o in enumerate(outs):
            gains[f"L_{s}_{o}"] = float(el[i, m])
    return ac, bc, cc, dc, gains


def design_lqr(name: str, spec: DesignSpec, plant: Plant) -> Design:
    """Design the LQR comparison controller and express it in the CDM polynomial form.

    Parameters
    ----------
    name : str
        Controller name.
    spec : DesignSpec
        ``method: lqr`` with ``lqr``.
    plant : Plant
        The plant.

    Returns
    -------
    Design
        ``method`` ``lqr``; ``gains`` are the regulator, integral and observer gains.
    """
    assert spec.lqr is not None
    inp, outs, ref = signals(spec, plant)
    ap, bp = plant.polynomials(inp, outs)
    ac_m, bc_m, cc_m, dc_m, gains = lqr_controller(plant, inp, outs, ref, spec.lqr)
    am = exact.matrix(ac_m.tolist())
    den = exact.charpoly(am)
    nums = [exact.numerator_ss(am, [exact.frac(x) for x in bc_m[:, i]],
                               [exact.frac(x) for x in cc_m[0]], exact.frac(dc_m[0, i]))
            for i in range(bc_m.shape[1])]
    f = nums[0]
    bc = tuple(exact.scale(nm, Fraction(-1)) for nm in nums[1:])
    an = analyze(ap, bp, den, bc, f, outs.index(ref))
    ctl = ControllerTF(inp, outs, ref, den, f, bc)
    obs = ("a steady-state Kalman filter" if spec.lqr.observer == "lqe"
           else "an observer by pole placement")
    notes = [f"LQR with integral action on {ref} and {obs} on {', '.join(outs)}"]
    if spec.lqr.observer != "lqe":
        notes.append("observer: poles: scipy's pole placement gives the observer gain, whose "
                     "last bits depend on the machine's BLAS kernels, so the generated C may "
                     "differ between machines (observer: lqe does not; see "
                     "docs/guide/determinism.md)")
    return Design(name, "lqr", plant, ap, bp, ctl, an, None, None, None, None, (), None,
                  tuple(loop_warnings(an, notes)), named_gains=tuple(gains.items()))
