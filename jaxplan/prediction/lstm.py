"""LSTM forecaster baseline of Fig. 7, in JAX (cell + ``lax.scan``), trained with optax.

The paper compares its Kalman prediction with "the long short term memory (LSTM)" without
details; this is our small, direct multi-horizon version:

* input: the last ``window`` camera frames (T_w, 3), NaN = missed frame. Each frame becomes 4
  features: its position minus the *anchor* (the newest valid frame of the window), divided by
  ``scale`` (m), with missed frames forward-filled, plus a 0/1 valid flag.
* one LSTM layer (``hidden`` units, standard gates i, f, g, o; forget-gate bias 1) over the
  window with ``lax.scan``, then a linear head from the last hidden state to the displacement
  (times ``scale``) from the anchor at each of the ``horizons`` (frames ahead of the newest
  frame, default 1..15 = 33 ms .. 0.5 s at 30 Hz).
* trained on truth positions of generated trajectories (all motion models, camera noise and
  dropouts as in the evaluation), MSE of the scaled displacement, Adam. Training trajectories
  come from a key disjoint from the evaluation keys (see ``experiments/prediction.py``).

Pure functions: :func:`init_params`, :func:`apply` (one window, vmap outside), :func:`train`
(host loop over jitted chunks of optax steps), :func:`save` / :func:`load` (``.npz``: weights
plus the static config).
"""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax import lax

from jaxplan import provenance
from jaxplan._precision import mm

__all__ = ["LSTMConfig", "LSTMParams", "init_params", "features", "apply", "loss_fn",
           "windows", "train", "save", "load"]


@dataclasses.dataclass(frozen=True)
class LSTMConfig:
    """Static structure of the forecaster (shapes; not traced).

    Attributes:
        window: frames of history fed in. hidden: LSTM units.
        horizons: frames ahead (>= 1) predicted, e.g. ``(1, 2, ..., 15)``.
        scale: length scale of inputs and outputs (m).
    """

    window: int = 30
    hidden: int = 32
    horizons: tuple[int, ...] = tuple(range(1, 16))
    scale: float = 0.1

    def __post_init__(self):
        if self.window < 2 or self.hidden < 1 or not self.horizons or min(self.horizons) < 1:
            raise ValueError(f"LSTMConfig: need window >= 2, hidden >= 1, horizons >= 1; got "
                             f"{self}")
        if not self.scale > 0:
            raise ValueError(f"LSTMConfig: scale must be > 0, got {self.scale}")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class LSTMParams:
    """Weights: ``W_x`` (4, 4H), ``W_h`` (H, 4H), ``b`` (4H,), ``W_out`` (H, 3K), ``b_out`` (3K,)."""

    W_x: jax.Array
    W_h: jax.Array
    b: jax.Array
    W_out: jax.Array
    b_out: jax.Array


_N_FEAT = 4


def init_params(key: jax.Array, config: LSTMConfig, dtype=jnp.float32) -> LSTMParams:
    """Glorot-uniform weights, zero biases except forget gate = 1, zero head."""
    kx, kh = jax.random.split(key)
    H, K = config.hidden, len(config.horizons)
    glorot = jax.nn.initializers.glorot_uniform()
    b = jnp.zeros((4 * H,), dtype).at[H:2 * H].set(1.0)
    return LSTMParams(glorot(kx, (_N_FEAT, 4 * H), dtype), glorot(kh, (H, 4 * H), dtype), b,
                      jnp.zeros((H, 3 * K), dtype), jnp.zeros((3 * K,), dtype))


def features(zs: jax.Array, scale) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Window (W, 3) -> features (W, 4), anchor (3,) (newest valid frame), any_valid flag."""
    valid = jnp.all(jnp.isfinite(zs), -1)
    idx = jnp.arange(zs.shape[0])
    last = lax.cummax(jnp.where(valid, idx, -1))
    newest = jnp.max(jnp.where(valid, idx, -1))
    anchor = zs[jnp.maximum(newest, 0)]
    filled = jnp.where((last >= 0)[:, None], zs[jnp.maximum(last, 0)], anchor)
    any_valid = newest >= 0
    anchor = jnp.where(any_valid, anchor, 0.0)
    filled = jnp.where(any_valid, filled, 0.0)
    feats = jnp.concatenate([(filled - anchor) / scale, valid[:, None].astype(zs.dtype)], -1)
    return feats, anchor, any_valid


def _cell(params: LSTMParams, carry, x):
    h, c = carry
    gates = mm(x, params.W_x) + mm(h, params.W_h) + params.b
    i, f, g, o = jnp.split(gates, 4)
    c = jax.nn.sigmoid(f) * c + jax.nn.sigmoid(i) * jnp.tanh(g)
    h = jax.nn.sigmoid(o) * jnp.tanh(c)
    return (h, c), None


def apply(params: LSTMParams, config: LSTMConfig, zs: jax.Array) -> jax.Array:
    """Forecast from one window of frames.

    Args:
        params: weights. config: static structure.
        zs: (window, 3) camera frames (m), newest last; NaN rows = missed frames.

    Returns:
        (K, 3) predicted positions (m) ``horizons[k]`` frames after the newest frame; NaN if the
        window has no valid frame.
    """
    feats, anchor, ok = features(zs, config.scale)
    feats = feats.astype(params.W_x.dtype)
    H = config.hidden
    h0 = jnp.zeros((H,), params.W_x.dtype)
    (h, _), _ = lax.scan(lambda cr, x: _cell(params, cr, x), (h0, h0), feats)
    disp = (mm(h, params.W_out) + params.b_out).reshape(len(config.horizons), 3)
    out = anchor + config.scale * disp
    return jnp.where(ok, out, jnp.nan)


def windows(zs: jax.Array, window: int) -> jax.Array:
    """All windows ending at each frame: (T, 3) -> (T, window, 3), NaN-padded at the start."""
    pad = jnp.full((window - 1, 3), jnp.nan, zs.dtype)
    z = jnp.concatenate([pad, zs], 0)
    idx = jnp.arange(zs.shape[0])[:, None] + jnp.arange(window)[None, :]
    return z[idx]


def loss_fn(params: LSTMParams, config: LSTMConfig, zs_w: jax.Array,
            targets: jax.Array) -> jax.Array:
    """Mean squared scaled error over a batch: windows (B, W, 3), targets (B, K, 3) (m)."""
    pred = jax.vmap(lambda z: apply(params, config, z))(zs_w)
    err = (pred - targets) / config.scale
    ok = jnp.all(jnp.isfinite(err), (-1, -2), keepdims=True)
    err = jnp.where(ok, err, 0.0)
    return jnp.sum(err**2) / jnp.maximum(jnp.sum(ok) * err.shape[-2] * 3, 1)


def train(key: jax.Array, config: LSTMConfig, zs: jax.Array, truth: jax.Array, *,
          steps: int = 3000, batch: int = 256, lr: float = 3e-3, chunk: int = 250,
          log: Callable[[str], None] | None = None) -> tuple[LSTMParams, list[float]]:
    """Train on trajectories (host loop over jitted chunks of optax Adam steps).

    Args:
        key: PRNG key (init and batch sampling).
        config: structure. zs: (N, T, 3) camera frames. truth: (N, T, 3) true positions.
        steps, batch, lr: Adam steps, batch size and peak learning rate (cosine decay).
        chunk: steps per jitted call (progress is logged between chunks).
        log: optional progress printer.

    Returns:
        Trained params and the mean loss of each chunk.
    """
    if steps < 1 or batch < 1 or not lr > 0:
        raise ValueError(f"train: steps, batch >= 1 and lr > 0 required; got {steps}, {batch}, "
                         f"{lr}")
    zs, truth = jnp.asarray(zs, jnp.float32), jnp.asarray(truth, jnp.float32)
    n_traj, n_t, _ = zs.shape
    t_hi = n_t - max(config.horizons)
    W = config.window
    if t_hi <= 0:
        raise ValueError("train: trajectories are shorter than the longest horizon")
    k_init, k_data = jax.random.split(key)
    params = init_params(k_init, config)
    state = _optimizer(lr, steps).init(params)
    zpad = jnp.concatenate([jnp.full((n_traj, W - 1, 3), jnp.nan, jnp.float32), zs], 1)
    history = []
    keys = jax.random.split(k_data, steps)
    for s in range(0, steps, chunk):
        ks = keys[s:s + chunk]
        if ks.shape[0] < chunk:  # keep one compiled shape: pad the last chunk's keys
            ks = jnp.concatenate([ks, keys[:chunk - ks.shape[0]]])
        params, state, losses = _run_chunk(params, state, ks, zpad, truth, config=config,
                                           batch=batch, lr=lr, steps=steps)
        history.append(float(jnp.mean(losses)))
        if log:
            log(f"lstm train step {min(s + chunk, steps)}/{steps} loss {history[-1]:.4f}")
    return params, history


def _optimizer(lr: float, steps: int) -> optax.GradientTransformation:
    sched = optax.cosine_decay_schedule(lr, steps, alpha=0.05)
    return optax.chain(optax.clip_by_global_norm(1.0), optax.adam(sched))


@functools.partial(jax.jit, static_argnames=("config", "batch", "lr", "steps"))
def _run_chunk(params, state, keys, zpad, truth, *, config, batch, lr, steps):
    """A chunk of Adam steps (module-level jit: a second ``train`` call does not recompile)."""
    opt = _optimizer(lr, steps)
    W, hz = config.window, jnp.asarray(config.horizons)
    n_traj = zpad.shape[0]
    t_hi = truth.shape[1] - max(config.horizons)

    def one_step(carry, k):
        params, state = carry
        ki, kt = jax.random.split(k)
        i = jax.random.randint(ki, (batch,), 0, n_traj)
        t = jax.random.randint(kt, (batch,), 0, t_hi)
        zw = zpad[i[:, None], t[:, None] + jnp.arange(W)[None, :]]
        tgt = truth[i[:, None], t[:, None] + hz[None, :]]
        loss, g = jax.value_and_grad(loss_fn)(params, config, zw, tgt)
        upd, state = opt.update(g, state, params)
        return (optax.apply_updates(params, upd), state), loss

    (params, state), losses = lax.scan(one_step, (params, state), keys)
    return params, state, losses


def save(path: str | Path, params: LSTMParams, config: LSTMConfig, info: dict | None = None
         ) -> Path:
    """Write weights and config to an ``.npz`` (atomic); ``info`` is stored as JSON text."""
    cfg = json.dumps(provenance.to_jsonable(dataclasses.asdict(config)))
    arrays = {f.name: np.asarray(getattr(params, f.name)) for f in dataclasses.fields(params)}
    return provenance.write_npz(path, config=np.array(cfg),
                                info=np.array(json.dumps(provenance.to_jsonable(info or {}))),
                                **arrays)


def load(path: str | Path) -> tuple[LSTMParams, LSTMConfig, dict]:
    """Read what :func:`save` wrote: ``(params, config, info)``.

    Raises:
        ValueError: if the file is missing or not an LSTM weights file.
    """
    path = Path(path)
    if not path.exists():
        raise ValueError(f"LSTM weights file {path} not found (train with --retrain-lstm)")
    with np.load(path) as f:
        names = [fl.name for fl in dataclasses.fields(LSTMParams)]
        if "config" not in f or any(n not in f for n in names):
            raise ValueError(f"{path} is not an LSTM weights file written by lstm.save")
        cfg = json.loads(str(f["config"]))
        cfg["horizons"] = tuple(cfg["horizons"])
        params = LSTMParams(**{n: jnp.asarray(f[n]) for n in names})
        info = json.loads(str(f["info"])) if "info" in f else {}
    return params, LSTMConfig(**cfg), info
