"""What :func:`pincal.calibrate` is asked to do: the settings with their measured defaults, and the checked request.

:class:`CalibrationSettings` holds every knob (pack, search box, LM, weighting, observability,
outliers, cross-validation, the priors compared); :class:`CalibrationRequest` is one call's
choices (method, error model, prior, compliance, frame, outliers, seed), each checked once with a
one-line error naming what was received and what is expected.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pincal.exceptions import InputError
from pincal.identification.global_sample import DEFAULT_GLOBAL_CONFIGURATIONS
from pincal.identification.gwo import PackSettings
from pincal.identification.identifiability import DEFAULT_TOLERANCE
from pincal.identification.kinds import KINDS
from pincal.identification.lm import LmSettings
from pincal.identification.prior import Prior
from pincal.identification.residuals import Weighting
from pincal.kinematics.compliance import ComplianceSettings
from pincal.kinematics.error_model import ERROR_MODELS
from pincal.kinematics.lie import Array

#: The identification methods: the paper's two stages, and the stages alone.
METHODS = ("igwo+lm", "lm", "igwo", "gwo", "gwo+lm")
#: The frames (kinds of measurement) :func:`pincal.calibrate` takes (:data:`pincal.identification.kinds.KINDS`).
FRAMES = tuple(KINDS)
#: ``outliers=``: keep every row, or reject gross errors.
OUTLIER_MODES = (None, "reject")
#: The priors ``prior="auto"`` compares: wide (manufacturing tolerances), then tighter.
DEFAULT_PRIORS = (Prior(10e-3, 10e-3), Prior(1e-3, 1e-3), Prior(0.3e-3, 0.3e-3))
#: Error models ``error_model="auto"`` compares, the paper's first.
AUTO_ERROR_MODELS = ("poe42", "revolute")
#: The smallest residual sigma a prior is scaled by, in weighted units (eq. 13 weighting: mm for
#: positions, and 0.1 mrad per unit for attitudes): a fit that is exact on its rows (as many
#: residuals as parameters) says nothing of the noise, and a prior scaled by its ~1e-12 sigma
#: holds nothing. 1 um is below any tracker's noise, so that real data are never held tighter
#: than they say: 0.01 mm would be, on full poses, because eq. 13 weighs attitudes lightly (the
#: embedded campaign, 0.01 mm and 0.003 deg of noise, has a weighted sigma of 0.0071). Fits
#: with fewer than two distinct residuals per free parameter are refused anyway. With the
#: measurements' sigmas given (``Weighting(sigma_position_m=...)``) the floor is 1: the stated noise.
SIGMA_FLOOR_MM = 1e-3


@dataclass(frozen=True)
class SearchBox:
    """Half-widths of the global stage's search box around the nominal model (zero errors).

    Attributes:
        angle_rad: bound of every angular parameter [rad].
        length_m: bound of every length parameter [m].
    """

    angle_rad: float = 5e-3
    length_m: float = 5e-3

    def bounds(self, units: Sequence[str]) -> tuple[Array, Array]:
        """``(lower, upper)`` corners for parameters of the given units (``"rad"`` or ``"m"`` each)."""
        half = np.array([self.angle_rad if u == "rad" else self.length_m for u in units])
        return -half, half


#: Early stop of a pack seeded with the LM probe: iterations without improvement (docs/method.md:
#: on the hard truths of scripts/benchmark_global.py no seeded pack ever improved on the probe,
#: at 15 as at 5; the paper's unseeded pack runs its whole budget).
SEEDED_PATIENCE = 5
#: Configurations the fitness of a pack seeded with the LM probe runs on: its job is to look for a
#: basin better than the probe's, which a sample of configurations tells apart as well as all of
#: them (the unseeded pack uses ``global_configurations``; LM and the final choice use every row).
SEEDED_CONFIGURATIONS = 30


def _default_pack() -> PackSettings:
    return PackSettings(n_wolves=30, n_iterations=100, c_variant="2r", patience=SEEDED_PATIENCE, tolerance=1e-4)


@dataclass(frozen=True)
class CalibrationSettings:
    """Every knob of :func:`pincal.calibrate`, with the defaults chosen by measurement (docs/method.md).

    Attributes:
        pack: grey-wolf pack size, budget, C variant and early stop.
        box: search box of the global stage.
        lm: Levenberg-Marquardt stopping rules.
        weighting: residual weighting (eq. 13 with k1 = 100 mm^2/rad^2 by default).
        seed_with_lm: run the LM probe and put its estimate into the initial pack.
        fix_unobservable: find the parameters the data cannot identify and fix them at their
            start value (:mod:`pincal.identification.identifiability`).
        observability_tolerance: unit-column distance below which a parameter is unobservable.
        outlier_threshold: with ``outliers="reject"``, rows whose weighted residual norm exceeds
            this multiple of the median are rejected (5: no Gaussian row of 3 or 6 residuals
            ever is, while a gross error far above the noise always is).
        max_outlier_rounds: fit-and-reject rounds at most.
        uncertainty_samples: configurations for the predicted workspace accuracy (0: skip).
        cv_folds: folds of configurations for the cross-validated choice of error model and
            prior (``error_model="auto"`` or ``prior="auto"``) and the cross-validated error.
        priors: the priors toward the nominal model that ``prior="auto"`` compares (beside
            plain least squares and the nominal model itself).
        global_configurations: the global stage's fitness runs on a seeded sample of this
            many configurations when there are more (None: on every row); LM uses every row
            (:mod:`pincal.identification.global_sample`).
        seeded_configurations: the same for a pack seeded with the LM probe
            (:data:`SEEDED_CONFIGURATIONS`; None: ``global_configurations``).
        sigma_floor: the smallest residual sigma a prior is scaled by, in weighted units
            (default :data:`SIGMA_FLOOR_MM`, or 1 when the weighting gives the measurement sigmas).
    """

    pack: PackSettings = field(default_factory=_default_pack)
    box: SearchBox = field(default_factory=SearchBox)
    lm: LmSettings = field(default_factory=LmSettings)
    weighting: Weighting = field(default_factory=Weighting)
    seed_with_lm: bool = True
    fix_unobservable: bool = True
    observability_tolerance: float = DEFAULT_TOLERANCE
    outlier_threshold: float = 5.0
    max_outlier_rounds: int = 10
    uncertainty_samples: int = 250
    cv_folds: int = 5
    priors: tuple[Prior, ...] = DEFAULT_PRIORS
    global_configurations: int | None = DEFAULT_GLOBAL_CONFIGURATIONS
    seeded_configurations: int | None = SEEDED_CONFIGURATIONS
    sigma_floor: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.cv_folds, int) or self.cv_folds < 0:
            raise InputError(f"cv_folds must be a non-negative integer, got {self.cv_folds!r}")
        for prior in self.priors:
            if not isinstance(prior, Prior):
                raise InputError(f"priors: expected Prior objects, got {prior!r}")
        if self.sigma_floor is not None and not (math.isfinite(self.sigma_floor) and self.sigma_floor > 0):
            raise InputError(f"sigma_floor must be finite and positive, got {self.sigma_floor!r}")

    @property
    def residual_sigma_floor(self) -> float:
        """The sigma floor in weighted units (:attr:`sigma_floor`, else the stated noise or 1 um)."""
        if self.sigma_floor is not None:
            return self.sigma_floor
        if self.weighting.sigma_position_m is not None:
            return 1.0
        return SIGMA_FLOOR_MM


@dataclass(frozen=True)
class CalibrationRequest:
    """One call's choices, checked: what to fit, how, and what to compare.

    Attributes:
        method: ``"igwo+lm"``, ``"lm"``, ``"igwo"``, ``"gwo"`` or ``"gwo+lm"``.
        error_models: the error models compared (one when fixed by the caller).
        priors: the priors compared (None: plain least squares).
        auto_model: the error model is chosen by cross-validation.
        auto_prior: the prior is chosen by cross-validation.
        compliance: None (rigid), ``"auto"`` (tested by cross-validation) or the settings of a
            block that is always fitted.
        frame: the kind of measurement (:data:`FRAMES`).
        outliers: None or ``"reject"``.
        seed: seed of the global stage and the folds.
        settings: every other knob.
    """

    method: str
    error_models: tuple[str, ...]
    priors: tuple[Prior | None, ...]
    auto_model: bool
    auto_prior: bool
    compliance: ComplianceSettings | str | None
    frame: str
    outliers: str | None
    seed: int
    settings: CalibrationSettings

    @classmethod
    def of(
        cls,
        method: str = "igwo+lm",
        error_model: str = "auto",
        prior: Prior | str | None = "auto",
        compliance: ComplianceSettings | str | None = "auto",
        frame: str = "base",
        outliers: str | None = None,
        seed: int = 0,
        settings: CalibrationSettings | None = None,
    ) -> CalibrationRequest:
        """Check :func:`pincal.calibrate`'s arguments and gather them.

        Raises:
            InputError: an argument outside its choices, named with what it may be.
        """
        if method not in METHODS:
            raise InputError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
        if frame not in FRAMES:
            raise InputError(f"unknown frame {frame!r}; choose one of {', '.join(FRAMES)}")
        if outliers not in OUTLIER_MODES:
            raise InputError(f"unknown outlier mode {outliers!r}; choose None or 'reject'")
        if error_model != "auto" and error_model not in ERROR_MODELS:
            raise InputError(f"unknown error model {error_model!r}; choose 'auto' or one of {', '.join(ERROR_MODELS)}")
        if isinstance(prior, str) and prior != "auto":
            raise InputError(f"unknown prior {prior!r}; give 'auto', None (plain least squares) or a Prior")
        if prior is not None and not isinstance(prior, (str, Prior)):
            raise InputError(f"prior: expected 'auto', None or a Prior, got {type(prior).__name__}")
        if isinstance(compliance, str) and compliance != "auto":
            raise InputError(f"unknown compliance {compliance!r}; give 'auto', None (rigid) or a ComplianceSettings")
        if compliance is not None and not isinstance(compliance, (str, ComplianceSettings)):
            raise InputError(
                f"compliance: expected 'auto', None (rigid) or a ComplianceSettings, got {type(compliance).__name__} "
                f"{compliance!r}"
            )
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**63:
            raise InputError(f"seed: expected an integer from 0 to 2**63 - 1, got {seed!r}")
        s = settings or CalibrationSettings()
        if not isinstance(s, CalibrationSettings):
            raise InputError(f"settings: expected CalibrationSettings, got {type(s).__name__}")
        auto_model, auto_prior = error_model == "auto", prior == "auto"
        priors: tuple[Prior | None, ...] = (None, *s.priors) if auto_prior else (prior,)  # type: ignore[assignment]
        return cls(
            method=method,
            error_models=AUTO_ERROR_MODELS if auto_model else (error_model,),
            priors=priors,
            auto_model=auto_model,
            auto_prior=auto_prior,
            compliance=compliance,
            frame=frame,
            outliers=outliers,
            seed=int(seed),
            settings=s,
        )

    @property
    def auto(self) -> bool:
        """Anything is chosen by cross-validation (error model, prior or compliance)."""
        return self.auto_model or self.auto_prior or self.compliance == "auto"
