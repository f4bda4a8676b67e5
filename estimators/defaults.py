"""The estimators' and trackers' default parameters, with their units and reasons.

Plain values and no imports, so that the command line takes its option defaults (and
the defaults its help states) from here without loading numpy. The modules that use them
import them from here: :mod:`dsest.estimators.regressions` (ε), :mod:`~dsest.estimators.driver`
(the confidence level), :mod:`~dsest.estimators.derivative` (the velocity window),
:mod:`~dsest.estimators.recursive` (τ and the dead zone), :mod:`dsest.jobs.track` (the
tracks' rate) and the estimate and track configurations (the offsets).
"""

from __future__ import annotations

__all__ = [
    "DEFAULT_CI",
    "DEFAULT_CI_LEVEL",
    "DEFAULT_CONTACT",
    "CONTACT_MODES",
    "DEFAULT_EPS_M",
    "DEFAULT_MIN_EXCITATION_M",
    "DEFAULT_OFFSETS",
    "DEFAULT_RATE_HZ",
    "DEFAULT_TAU_S",
    "DEFAULT_VELOCITY_WINDOW_S",
]

#: Default regularisation ε of the NWLS weights, in metres.
#:
#: 0.1 mm: an order of magnitude below the deflections that carry the fit
#: (|x1 - x2_hat| is about 1–3 cm in the paper's protocol) and about the
#: resolution of the H-MAN's position sensing, so it only changes the weight of
#: samples whose deflection is at the noise floor, where the weight 1/|deflection|
#: would otherwise blow up. It keeps weights bounded by 1e4 /m.
DEFAULT_EPS_M = 1e-4

#: Default confidence level of the intervals.
DEFAULT_CI_LEVEL = 0.95

#: Default intervals of k_hat: ``cycles`` (each half-swing of the movement one
#: independent unit, robust to the samples' autocorrelation), not ``none`` (no interval:
#: a ``ci_level`` of None).
DEFAULT_CI = "cycles"

#: Default origins of displacement and force: ``start`` (the paper's form: the
#: displacement from the trial's first sample, the forces unbiased), not ``fit``.
DEFAULT_OFFSETS = "start"

#: The ``--contact`` modes: ``off`` (every sample, or the ``--select`` ones) or ``auto``
#: (the contact samples: :mod:`dsest.estimators.contact`); ``off`` by default, the paper's.
CONTACT_MODES = ("off", "auto")
DEFAULT_CONTACT = "off"

#: Default length of the differentiator's window, in seconds (the window holds the
#: samples within ± half of it, rounded to an odd number of samples).
DEFAULT_VELOCITY_WINDOW_S = 0.05

#: Default excitation threshold (m): a sample whose regressor amplitude
#: ``(w Phi^2)^(1/p)`` is below it neither updates nor ages the estimate.
#: 1 mm is 20-50x below the displacements and deflections of the paper's
#: protocol (x2 amplitude ~2-3 cm, coupling deflection ~1 cm) and 100x above the
#: H-MAN's position noise (~10 um), so noise at rest never drives the estimate.
DEFAULT_MIN_EXCITATION_M = 1e-3

#: Default time constant (s) of the exponential forgetting.
DEFAULT_TAU_S = 5.0

#: Default output rate of a track, in Hz (one row per method every 1/rate s).
DEFAULT_RATE_HZ = 50.0
