"""Obstacle perception and prediction (the paper's section 3.1, eqs. 2-8; Fig. 7 baselines).

Public names (a contract: code outside the repository calls them):
    ca_model, CAModel                  constant-acceleration model (F, Q, H, R)
    transition, process_noise          ``F(t)`` of eq. (3) and the white-jerk ``Q(t)``
    kf_predict, kf_update, kf_filter   Kalman filter steps and the scanned filter
    kf_init, kf_track                  start from measurements; track with a start flag
    measurement_ok, innovation_nis     a usable measurement; its normalised innovation squared
    GATE_CHI2, RESTART_AFTER           the innovation gate (NIS > 100 rejected) and its restart
    track_init, track_step, TrackState one frame of kf_track (for a real-time lax.scan)
    forecast, forecast_state           mean and covariance on an arbitrary time grid
    damped_forecast, damped_transition Singer-type damped extrapolation (0/0 = the paper's CA)
    position_sigma                     sqrt of the largest covariance eigenvalue (k-sigma inflation)
    crossing                           obstacle scenario through a given point at a given time
Submodules: kalman (the filter), forecasting (the model over any lead time, and forecasts),
motion (ground-truth obstacle motion, crossing sampler), camera (Kinect-like sensor), lstm (JAX
LSTM baseline), arima (statsmodels baseline; not imported here, it needs the ``arima`` extra).

This package does not import robot code (docs/design.md, "Layers").
"""

from jaxplan.prediction import camera, forecasting, kalman, motion
from jaxplan.prediction.forecasting import (
    damped_forecast,
    damped_transition,
    forecast,
    forecast_state,
    position_sigma,
    process_noise,
    transition,
)
from jaxplan.prediction.kalman import (
    GATE_CHI2,
    RESTART_AFTER,
    CAModel,
    TrackState,
    ca_model,
    kf_filter,
    kf_init,
    kf_predict,
    kf_track,
    kf_update,
    innovation_nis,
    measurement_ok,
    track_init,
    track_step,
)
from jaxplan.prediction.motion import crossing

__all__ = [
    "CAModel", "ca_model", "transition", "process_noise", "kf_predict", "kf_update", "kf_filter",
    "kf_init", "kf_track", "measurement_ok", "innovation_nis", "GATE_CHI2", "RESTART_AFTER", "TrackState", "track_init", "track_step", "forecast", "forecast_state",
    "damped_forecast", "damped_transition", "position_sigma", "crossing",
    "camera", "forecasting", "kalman", "motion",
]
