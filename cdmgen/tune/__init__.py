"""The tune stage: a configuration in, the same configuration with tuned CDM knobs out.

``tune(cfg)`` searches each loop's gammas, tau, pinned ``fixed`` values and (within the
bounds of the config's ``tune:`` section) controller degrees for a design that meets the
configuration's requirements nominal and at every perturbation corner, and, where all are
met, has the largest worst margin ratio (:mod:`.score`). Candidates are evaluated in floating
point (:mod:`.matching`, :mod:`.fast`, :mod:`.small`, :mod:`.space`, :mod:`.problem`) by a
deterministic search (:mod:`.search`); the winner is designed exactly and built as the
target runs it before it is reported (:mod:`.run`), and written into the user's text
(:mod:`.edit`).
"""

from .run import DEFAULT_EVALS, DEFAULT_SEED, TuneResult, tune

__all__ = ["DEFAULT_EVALS", "DEFAULT_SEED", "TuneResult", "tune"]
