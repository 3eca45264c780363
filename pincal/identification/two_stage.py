"""``pincal.calibrate``: the paper's two-stage identification (IGWO, then LM) and its rivals.

The methods:

- ``"igwo+lm"`` (default, the paper's): a global search by the improved grey wolf optimizer,
  then Levenberg-Marquardt from its best wolf;
- ``"gwo+lm"``: the same with the standard grey wolf optimizer;
- ``"lm"``: Levenberg-Marquardt from the nominal model alone;
- ``"igwo"``, ``"gwo"``: the global search alone (the paper's comparison rows).

What pincal adds to the paper's two-stage method, so that the global stage earns its cost:

1. an *LM probe* first: Levenberg-Marquardt from the nominal model (a few ms). Its estimate
   joins the initial pack beside the nominal model, so the global stage starts from the best
   local answer and can only improve on it;
2. an *early stop*: a pack seeded with the probe stops after ``patience`` iterations without
   a relative improvement of its best fitness above ``tolerance`` (where it cannot improve on
   the start, it costs ``patience`` iterations only); an unseeded pack runs its whole budget;
3. the result is the refined global estimate or the probe, whichever has the lower
   least-squares cost on the identification set: the two-stage result is never worse than
   LM alone on the data it was fitted to.

``seed_with_lm=False`` gives the paper's plain sequence (random pack, then LM).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ..error_model import ErrorModel, make_error_model
from ..exceptions import InputError
from ..lie import Array
from ..measurements import MeasurementSet
from ..metrics import ErrorStats, evaluate
from ..observability import observability
from ..poe import PoeModel
from ..residuals import CalibrationProblem, Weighting
from .gwo import GreyWolfOptimizer, PackSettings, Progress
from .igwo import ImprovedGreyWolfOptimizer
from .lm import LmResult, LmSettings, levenberg_marquardt
from .result import IdentificationResult, StageResult

METHODS = ("igwo+lm", "lm", "igwo", "gwo", "gwo+lm")


@dataclass(frozen=True)
class SearchBox:
    """Half-widths of the global stage's search box around the nominal model (zero errors).

    Attributes:
        angle_rad: bound of every angular parameter [rad].
        length_m: bound of every length parameter [m].
    """

    angle_rad: float = 5e-3
    length_m: float = 5e-3

    def bounds(self, error_model: ErrorModel) -> tuple[Array, Array]:
        """``(lower, upper)`` corners for an error model's parameters."""
        half = np.array([self.angle_rad if u == "rad" else self.length_m for u in error_model.param_units])
        return -half, half


def _default_pack() -> PackSettings:
    return PackSettings(n_wolves=30, n_iterations=100, c_variant="2r", patience=15, tolerance=1e-4)


@dataclass(frozen=True)
class CalibrationSettings:
    """Every knob of :func:`calibrate`, with the defaults chosen by measurement (README).

    Attributes:
        pack: grey-wolf pack size, budget, C variant and early stop.
        box: search box of the global stage.
        lm: Levenberg-Marquardt stopping rules.
        weighting: residual weighting (eq. 13 with k1 = 100 mm^2/rad^2 by default).
        seed_with_lm: run the LM probe and put its estimate into the initial pack.
    """

    pack: PackSettings = field(default_factory=_default_pack)
    box: SearchBox = field(default_factory=SearchBox)
    lm: LmSettings = field(default_factory=LmSettings)
    weighting: Weighting = field(default_factory=Weighting)
    seed_with_lm: bool = True


class _Stages:
    """Runs stages and records their numbers."""

    def __init__(self, problem: CalibrationProblem, validation: MeasurementSet | None, tool_points: Array | None):
        self.problem = problem
        self.validation = validation
        self.tool_points = tool_points
        self.records: list[StageResult] = []

    def stats(self, p: Array) -> tuple[ErrorStats, ErrorStats | None]:
        poe = self.problem.error_model.poe(p)
        ident = evaluate(poe, self.problem.measurements, self.tool_points)
        valid = None if self.validation is None else evaluate(poe, self.validation, self.tool_points)
        return ident, valid

    def record(self, name: str, p: Array, history: Array, t: float, n_eval: int, n_it: int, note: str) -> StageResult:
        ident, valid = self.stats(p)
        stage = StageResult(
            name=name,
            parameters=p.copy(),
            fitness=float(self.problem.fitness(p)),
            cost=float(self.problem.cost(p)),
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

    def lm(self, name: str, x0: Array, settings: LmSettings, progress: Progress | None) -> LmResult:
        res = levenberg_marquardt(self.problem.jacobian, self.problem.residuals, x0, settings, progress)
        self.record(name, res.x, res.history, res.wall_time_s, res.n_jacobians, res.n_iterations, f"stop: {res.reason}")
        return res


def calibrate(
    poe: PoeModel,
    measurements: MeasurementSet,
    method: str = "igwo+lm",
    error_model: str = "poe42",
    seed: int = 0,
    validation: MeasurementSet | None = None,
    *,
    settings: CalibrationSettings | None = None,
    tool_points: ArrayLike | None = None,
    progress: Progress | None = None,
) -> IdentificationResult:
    """Identify the kinematic errors of a robot from measurements (the paper's method by default).

    Args:
        poe: the nominal model (e.g. ``PoeModel.from_pinocchio(model, "flange", "shoulder")``).
        measurements: identification rows, in the model's base frame.
        method: ``"igwo+lm"`` (default), ``"lm"``, ``"igwo"``, ``"gwo"`` or ``"gwo+lm"``.
        error_model: ``"poe42"`` (the paper's 6n + 6 twist coordinates) or ``"revolute"``
            (every estimate exactly a URDF).
        seed: seed of the global stage's random generator.
        validation: rows to validate on (not used for fitting), or None.
        settings: pack, search box, LM and weighting settings (defaults documented in the README).
        tool_points: ``(K, 3)`` measured point per target in the tool frame [m]; default the
            tool origin.
        progress: ``progress(stage, iteration, n_iterations, best)`` after every iteration
            of every stage (e.g. a progress bar).

    Returns:
        The calibrated model and every stage's numbers (:class:`IdentificationResult`).
    """
    start = time.perf_counter()
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    s = settings or CalibrationSettings()
    em = make_error_model(error_model, poe)
    points = None if tool_points is None else np.asarray(tool_points, dtype=float)
    problem = CalibrationProblem(em, measurements, s.weighting, points)
    if validation is not None:
        CalibrationProblem(em, validation, s.weighting, points)  # same checks on the validation rows
    run = _Stages(problem, validation, points)
    zero = em.zero()

    global_name = method.split("+")[0] if method != "lm" else None
    refine = method == "lm" or method.endswith("+lm")
    candidates: list[tuple[str, Array]] = []
    if global_name is None:
        res = run.lm("lm", zero, s.lm, progress)
        candidates.append(("lm", res.x))
    else:
        initial = [zero]
        lower, upper = s.box.bounds(em)
        if refine and s.seed_with_lm:
            probe = run.lm("lm-probe", zero, s.lm, progress)
            candidates.append(("lm-probe", probe.x))
            initial.append(probe.x)
            # The probe must fit in the box: widen the box where the probe lies outside it.
            upper = np.maximum(upper, 1.5 * np.abs(probe.x))
            lower = -upper
        # The early stop serves a pack that starts from the probe; a random pack needs its budget.
        pack = s.pack if len(initial) > 1 else dataclasses.replace(s.pack, patience=None)
        optimizer_cls = ImprovedGreyWolfOptimizer if global_name == "igwo" else GreyWolfOptimizer
        optimizer = optimizer_cls(pack, seed=seed)
        found = optimizer.minimize(problem.fitness, lower, upper, np.array(initial), progress)
        note = f"{'early stop' if found.stopped_early else 'budget'} after {found.n_iterations} iterations"
        run.record(
            global_name, found.x, found.history, found.wall_time_s, found.n_evaluations, found.n_iterations, note
        )
        if refine:
            res = run.lm("lm", found.x, s.lm, progress)
            candidates.append(("lm", res.x))
        else:
            candidates.append((global_name, found.x))

    # The lowest least-squares cost on the identification rows wins (the probe included).
    costs = [float(problem.cost(p)) for _, p in candidates]
    chosen, p_final = candidates[int(np.argmin(costs))]
    model = em.poe(p_final)
    ident_before, valid_before = run.stats(zero)
    ident_after, valid_after = run.stats(p_final)
    return IdentificationResult(
        model=model,
        nominal=poe,
        error_model=em,
        parameters=p_final.copy(),
        method=method,
        seed=seed,
        weighting=s.weighting,
        stages=tuple(run.records),
        chosen=chosen,
        identification_before=ident_before,
        identification_after=ident_after,
        validation_before=valid_before,
        validation_after=valid_after,
        observability=observability(problem),
        identification=measurements,
        validation=validation,
        total_time_s=time.perf_counter() - start,
    )
