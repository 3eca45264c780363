"""Step 3 of a calibration: fit the chosen candidate in stages (the paper's global search, then LM).

The methods:

- ``"igwo+lm"`` (default, the paper's): a global search by the improved grey wolf optimizer,
  then Levenberg-Marquardt from its best wolf;
- ``"gwo+lm"``: the same with the standard grey wolf optimizer;
- ``"lm"``: Levenberg-Marquardt from the nominal model alone;
- ``"igwo"``, ``"gwo"``: the global search alone (the paper's comparison rows).

What pincal adds to the paper's two-stage method, so that the global stage earns its cost:

1. an *LM probe* first: Levenberg-Marquardt from the nominal model. It is the chosen
   candidate's own fit, made by the model choice already (:mod:`pincal.identification.candidates`);
   its estimate joins the initial pack beside the nominal model, so the global stage starts from
   the best local answer and can only improve on it;
2. an *early stop*: a pack seeded with the probe stops after ``patience`` iterations without
   a relative improvement of its best fitness above ``tolerance``; an unseeded pack runs its
   whole budget;
3. the result is the refined global estimate or the probe, whichever has the lower
   least-squares cost on the identification set: the two-stage result is never worse than
   LM alone on the data it was fitted to.

``CalibrationSettings(seed_with_lm=False)`` gives the paper's plain sequence (random pack, then LM).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from pincal.identification.global_sample import global_stage_fitness
from pincal.identification.gwo import GreyWolfOptimizer, Progress
from pincal.identification.identifiability import FreeParameters
from pincal.identification.igwo import ImprovedGreyWolfOptimizer
from pincal.identification.lm import LmResult, LmSettings, levenberg_marquardt
from pincal.identification.metrics import ErrorStats, error_stats
from pincal.identification.prior import PriorParameters
from pincal.identification.residuals import HeldOutRows
from pincal.identification.result import StageResult
from pincal.identification.selection import ModelChoice
from pincal.identification.settings import CalibrationRequest
from pincal.kinematics.lie import Array


class StageRecorder:
    """Runs stages on the free parameters and records their numbers (errors on both sets, time, how it stopped).

    Args:
        free: the free parameters of the chosen candidate (with its prior rows, if any).
        validation: the problem's predictions of the validation rows, or None.
    """

    def __init__(self, free: FreeParameters, validation: HeldOutRows | None) -> None:
        self.free = free
        self.problem = free.problem
        self.validation = validation
        self.records: list[StageResult] = []
        self._evaluated: dict[bytes, tuple[ErrorStats, ErrorStats | None, float, float]] = {}

    def stats(self, q: Array) -> tuple[ErrorStats, ErrorStats | None]:
        """Errors of the free parameters ``q`` on the identification and validation rows."""
        return self._evaluate(q)[:2]

    def _evaluate(self, q: Array) -> tuple[ErrorStats, ErrorStats | None, float, float]:
        """Errors on both sets, eq. 13 and the least-squares cost of ``q``: one evaluation per set and ``q``."""
        key = np.asarray(q, dtype=float).tobytes()
        if key not in self._evaluated:
            self._evaluated[key] = self._evaluate_new(q)
        return self._evaluated[key]

    def _evaluate_new(self, q: Array) -> tuple[ErrorStats, ErrorStats | None, float, float]:
        p = self.free.expand(q)
        r, dp, dphi = self.problem.evaluate(p)
        valid = None if self.validation is None else error_stats(*self.validation.errors(p))
        starts = self.problem.kind.layout.item_offsets[:-1]
        fitness = float(np.sqrt(np.add.reduceat(r * r, starts)).sum())
        prior_rows = self.free.prior_residuals(q) if isinstance(self.free, PriorParameters) else np.zeros(0)
        cost = float(r @ r) + float(prior_rows @ prior_rows)
        return error_stats(dp, dphi), valid, fitness + float(np.abs(prior_rows).sum()), cost

    def record(self, name: str, q: Array, history: Array, t: float, n_eval: int, n_it: int, note: str) -> StageResult:
        """Record a stage's estimate ``q`` with its history and counts."""
        ident, valid, fitness, cost = self._evaluate(q)
        stage = StageResult(
            name=name,
            parameters=self.problem.kinematic(self.free.expand(q)).copy(),
            fitness=fitness,
            cost=cost,
            history=np.asarray(history, dtype=float),
            identification=ident,
            validation=valid,
            wall_time_s=t,
            n_evaluations=n_eval,
            n_iterations=n_it,
            note=note,
        )
        self.records.append(stage)
        return stage

    def record_lm(self, name: str, res: LmResult) -> StageResult:
        """Record a Levenberg-Marquardt run."""
        return self.record(
            name, res.x, res.history, res.wall_time_s, res.n_jacobians, res.n_iterations, f"stop: {res.reason}"
        )

    def lm(self, name: str, x0: Array, settings: LmSettings, progress: Progress | None) -> LmResult:
        """Run and record Levenberg-Marquardt from ``x0``."""
        res = levenberg_marquardt(self.free.jacobian, self.free.residuals, x0, settings, progress)
        self.record_lm(name, res)
        return res


@dataclass(frozen=True, eq=False)
class StagedFit:
    """The stages run on the chosen candidate, and the estimate chosen among them.

    Attributes:
        free: the free parameters (the chosen candidate's parameterisation).
        stages: every stage run, in order.
        chosen: the name of the stage whose estimate is the result.
        q: the estimate (free parameters).
        lm: the Levenberg-Marquardt run that ended at ``q`` (its Jacobian serves the
            uncertainty), or None.
    """

    free: FreeParameters
    stages: tuple[StageResult, ...]
    chosen: str
    q: Array
    lm: LmResult | None

    @property
    def parameters(self) -> Array:
        """The whole parameter vector of the estimate."""
        return self.free.expand(self.q)


def fit_in_stages(
    choice: ModelChoice,
    request: CalibrationRequest,
    validation: HeldOutRows | None,
    progress: Progress | None = None,
) -> StagedFit:
    """Fit the chosen candidate by the request's method (module docstring).

    Args:
        choice: the chosen candidate and its fit on every row.
        request: method, seed and settings.
        validation: the chosen problem on the validation rows, or None.
        progress: ``progress(stage, iteration, n_iterations, best)`` after every iteration.
    """
    s, method = request.settings, request.method
    fit = choice.fit
    free = fit.free
    run = StageRecorder(free, validation)
    zero = free.zero()
    if choice.candidate.nominal:
        run.record(
            "nominal", zero, np.array([free.cost(zero)]), 0.0, 0, 0, "kept: cross-validation found nothing better"
        )
        return StagedFit(free, tuple(run.records), "nominal", zero, None)
    assert fit.lm is not None
    if method == "lm":
        run.record_lm("lm", fit.lm)
        return StagedFit(free, tuple(run.records), "lm", fit.q, fit.lm)
    global_name = method.split("+")[0]
    refine = method.endswith("+lm")
    candidates: list[tuple[str, Array, LmResult | None]] = []
    initial = [zero]
    _, half = s.box.bounds(free.param_units)  # around the start (nominal kinematics, fitted nuisance)
    probe = fit.lm if refine and s.seed_with_lm else None
    if probe is not None:
        run.record_lm("lm-probe", probe)
        candidates.append(("lm-probe", probe.x, probe))
        initial.append(probe.x)
        half = np.maximum(half, 1.5 * np.abs(probe.x - zero))  # the probe must fit in the box
    lower, upper = zero - half, zero + half
    # The early stop serves a pack that starts from the probe; a random pack needs its budget.
    pack = s.pack if len(initial) > 1 else dataclasses.replace(s.pack, patience=None)
    optimizer_cls = ImprovedGreyWolfOptimizer if global_name == "igwo" else GreyWolfOptimizer
    sample = s.global_configurations if probe is None or s.seeded_configurations is None else s.seeded_configurations
    fitness, n_sampled = global_stage_fitness(free, sample, request.seed)
    found = optimizer_cls(pack, seed=request.seed).minimize(fitness, lower, upper, np.array(initial), progress)
    note = f"{'early stop' if found.stopped_early else 'budget'} after {found.n_iterations} iterations"
    if n_sampled is not None:
        note += f"; fitness on {n_sampled} sampled configurations"
    run.record(global_name, found.x, found.history, found.wall_time_s, found.n_evaluations, found.n_iterations, note)
    if refine and probe is not None and np.array_equal(found.x, probe.x):
        # The pack found nothing better than the probe: LM from there would repeat the probe.
        run.record("lm", found.x, probe.history[-1:], 0.0, 0, 0, "not run: the global stage kept the probe")
    elif refine:
        res = run.lm("lm", found.x, s.lm, progress)
        candidates.append(("lm", res.x, res))
    else:
        candidates.append((global_name, found.x, None))
    # The lowest least-squares cost on the identification rows wins (the probe included).
    costs = [float(free.cost(q)) for _, q, _ in candidates]
    name, q, lm = candidates[int(np.argmin(costs))]
    return StagedFit(free, tuple(run.records), name, q, lm)
