"""ARIMA baseline of Fig. 7: per-axis ARIMA(p, d, 0) refitted on a rolling window (statsmodels).

The paper compares with "autoregressive integrated moving average (ARIMA)" without giving the
order or the fitting scheme. Ours:

* one univariate model per axis (x, y, z), fitted on the last ``window`` camera frames (default
  60 = 2 s at 30 Hz); missed frames (NaN) inside the window are filled by linear interpolation
  before fitting (statsmodels' estimators need complete data), missed frames at its start are
  dropped, and missed frames at its end are forecast over (the horizons are counted from the
  newest frame, seen or not);
* ARIMA(p, d, 0) estimated with Burg's method (``statsmodels.tsa.arima.model.ARIMA(...).fit(
  method="burg", return_params=True)``, no trend term): the series is differenced ``d`` times and
  an AR(p) is fitted to it; the forecast is the exact AR recursion integrated back
  (:func:`_ar_forecast`, equal to statsmodels' own ``forecast``, see the tests) because
  statsmodels' full results object costs a Kalman smoother pass per fit. We leave out MA terms (q = 0) because their maximum-likelihood fit costs ~10x more
  (tens of ms per fit here) and a rolling refit needs thousands of fits per trajectory set.
  No trend term either: a drift (``trend="t"``) is estimated by GLS, ~30x slower again; so
  d = 1 forecasts shrink the current velocity towards zero, d = 2 extrapolates it;
* order selection: :func:`select_order` picks (p, d) from a small grid by the mean forecast
  RMSE on *training* trajectories (not by AIC, which is not comparable across d);
* refits are subsampled: a forecast at frame t refits on frames (t - window, t]; the experiment
  evaluates ARIMA only every ``refit_every`` frames and compares the other methods on the same
  frames (and, separately, on all frames).

statsmodels is an optional dependency (extra ``arima``); it is imported inside the functions so
``jaxplan.prediction`` works without it. This module is host code (numpy), not jittable.
"""

from __future__ import annotations

import warnings
from typing import Iterable

import numpy as np

__all__ = ["fill_gaps", "fit_forecast", "rolling_forecast", "select_order"]


def _arima():
    try:
        from statsmodels.tsa.arima.model import ARIMA  # noqa: PLC0415
    except ImportError as err:  # pragma: no cover - depends on the environment
        raise ImportError("the ARIMA baseline needs statsmodels: pip install 'jaxplan[arima]'"
                          ) from err
    return ARIMA


_AR_METHODS = ("burg", "yule_walker")


def _ar_forecast(y: np.ndarray, coef: np.ndarray, d: int, steps: int) -> np.ndarray:
    """Forecast of ARIMA(p, d, 0) without trend from its AR coefficients (exact recursion).

    Differences ``y`` d times, runs ``w_t = sum_i coef_i w_{t-i}`` forward, integrates back.
    Equals statsmodels' ``ARIMAResults.forecast`` (tested), without the Kalman smoother pass
    that statsmodels runs after every fit (~15x the cost of the Burg fit itself).
    """
    levels = [np.asarray(y, float)]
    for _ in range(d):
        levels.append(np.diff(levels[-1]))
    w = list(levels[-1])
    p = len(coef)
    for _ in range(steps):
        w.append(float(np.dot(coef, w[-1:-p - 1:-1])) if p else 0.0)
    fc = np.asarray(w[len(levels[-1]):])
    for level in reversed(levels[:-1]):
        fc = level[-1] + np.cumsum(fc)
    return fc


def fill_gaps(y: np.ndarray) -> np.ndarray | None:
    """Linear interpolation over NaNs of a 1-D series (held at the ends); None if < 2 valid."""
    y = np.asarray(y, float)
    ok = np.isfinite(y)
    if ok.sum() < 2:
        return None
    t = np.arange(len(y))
    return np.interp(t, t[ok], y[ok])


def fit_forecast(history: np.ndarray, horizons: Iterable[int], order=(2, 1, 0),
                 method: str = "burg") -> np.ndarray:
    """Fit one ARIMA per axis on ``history`` and forecast ``horizons`` frames ahead.

    Args:
        history: (W, 3) frames (m), newest last, NaN = missed.
        horizons: frames ahead (>= 1) to return.
        order: (p, d, q); q must be 0 for ``method="burg"``.
        method: a statsmodels ARIMA estimation method.

    Returns:
        (len(horizons), 3) forecasts (m); NaN where the window has < max(8, p + d + 2) valid
        frames on an axis or the fit fails.
    """
    ARIMA = _arima()
    horizons = np.asarray(list(horizons), int)
    if horizons.size == 0 or horizons.min() < 1:
        raise ValueError(f"fit_forecast: horizons must be >= 1, got {horizons.tolist()}")
    p, d, q = order
    out = np.full((horizons.size, 3), np.nan)
    need = max(8, p + d + 2)
    for axis in range(3):
        col = np.asarray(history, float)[:, axis]
        ok = np.flatnonzero(np.isfinite(col))
        if ok.size < need:
            continue
        lag = len(col) - 1 - ok[-1]  # trailing missed frames: forecast further instead
        y = fill_gaps(col[ok[0]:ok[-1] + 1])
        steps = int(horizons.max() + lag)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                model = ARIMA(y, order=(p, d, q), trend="n")
                if q == 0 and method in _AR_METHODS:
                    coef = np.asarray(model.fit(method=method, return_params=True))[:p]
                    fc = _ar_forecast(y, coef, d, steps)
                else:
                    fc = np.asarray(model.fit(method=method).forecast(steps))
        except (ValueError, np.linalg.LinAlgError):
            continue
        out[:, axis] = fc[horizons - 1 + lag]
    return out


def rolling_forecast(zs: np.ndarray, eval_frames: Iterable[int], horizons: Iterable[int], *,
                     window: int = 60, order=(2, 1, 0), method: str = "burg") -> np.ndarray:
    """Refit on the last ``window`` frames at each of ``eval_frames`` and forecast.

    Args:
        zs: (T, 3) camera frames (m). eval_frames: frame indices t (the forecast uses frames
            up to and including t). horizons: frames ahead.
        window, order, method: as in :func:`fit_forecast`.

    Returns:
        (n_eval, K, 3) forecasts of frames ``t + horizons``.
    """
    if window < 4:
        raise ValueError(f"rolling_forecast: window must be >= 4 frames, got {window}")
    zs = np.asarray(zs, float)
    horizons = list(horizons)
    return np.stack([fit_forecast(zs[max(0, t + 1 - window):t + 1], horizons, order, method)
                     for t in eval_frames])


def select_order(zs_list, truth_list, eval_frames, horizons, candidates=None, *,
                 window: int = 60, method: str = "burg") -> tuple[tuple, dict]:
    """Pick (p, d, 0) with the smallest mean forecast RMSE on training trajectories.

    Args:
        zs_list, truth_list: sequences of (T, 3) frames and true positions (training set).
        eval_frames: frames at which to forecast. horizons: frames ahead (scores average them).
        candidates: orders to try (default p in 1..3, d in 1..2).

    Returns:
        ``(best_order, {str(order): rmse})``.
    """
    candidates = candidates or [(p, d, 0) for d in (1, 2) for p in (1, 2, 3)]
    horizons = np.asarray(list(horizons), int)
    scores = {}
    for order in candidates:
        errs = []
        for zs, truth in zip(zs_list, truth_list):
            pred = rolling_forecast(zs, eval_frames, horizons, window=window, order=order,
                                    method=method)
            tgt = np.asarray(truth)[np.asarray(eval_frames)[:, None] + horizons[None, :]]
            errs.append((pred - tgt) ** 2)
        e = np.concatenate(errs)
        scores[str(tuple(order))] = float(np.sqrt(np.nanmean(e)))
    best = min(candidates, key=lambda o: scores[str(tuple(o))])
    return tuple(best), scores
