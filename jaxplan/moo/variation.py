"""Variation operators: SBX crossover, polynomial mutation (as PlatEMO's OperatorGA/OperatorGAhalf
write them), the Gaussian (bare-bones) mutation of eq. (18), and a uniform draw of a valid row
(:func:`random_member`: MMOPSO's gbest and mating choice).

All take explicit keys and work on ``(N, n)`` batches; bounds are ``(n,)``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxplan.moo.reductions import argmax_last


def sbx(key, P1, P2, eta_c, p_c):
    """Simulated binary crossover (Deb & Agrawal 1995), PlatEMO's variant.

    Each variable is crossed with probability 1/2 and each pair with probability ``p_c``; the
    spread factor ``beta`` gets a random sign (so the two children are swapped per variable).

    Args:
        key: PRNG key.
        P1, P2: ``(N, n)`` parents.
        eta_c: distribution index (PlatEMO disC, default 20).
        p_c: crossover probability per pair (PlatEMO proC, default 1).

    Returns:
        ``(C1, C2)`` children, each ``(N, n)``, not yet clipped to bounds.
    """
    N, n = P1.shape
    dt = P1.dtype
    k_mu, k_sign, k_var, k_pair = jax.random.split(key, 4)
    mu = jax.random.uniform(k_mu, (N, n), dt)
    e = 1.0 / (jnp.asarray(eta_c, dt) + 1)
    beta = jnp.where(mu <= 0.5, (2 * mu) ** e, (2 - 2 * mu) ** (-e))
    beta = beta * jnp.where(jax.random.bernoulli(k_sign, 0.5, (N, n)), -1, 1).astype(dt)
    beta = jnp.where(jax.random.uniform(k_var, (N, n), dt) < 0.5, 1, beta)
    beta = jnp.where(jax.random.uniform(k_pair, (N, 1), dt) > p_c, 1, beta)
    mid, half = (P1 + P2) / 2, (P1 - P2) / 2
    return mid + beta * half, mid - beta * half


def polynomial_mutation(key, X, lower, upper, eta_m, p_m):
    """Polynomial mutation (Deb & Goyal 1996), PlatEMO's variant; clips to the bounds first.

    Args:
        key: PRNG key.
        X: ``(N, n)``.
        lower, upper: ``(n,)`` bounds.
        eta_m: distribution index (PlatEMO disM, default 20).
        p_m: expected number of mutated variables (PlatEMO proM, default 1): rate ``p_m / n``.

    Returns:
        ``(N, n)`` mutated, within bounds.
    """
    N, n = X.shape
    dt = X.dtype
    k_site, k_mu = jax.random.split(key)
    site = jax.random.uniform(k_site, (N, n), dt) < p_m / n
    mu = jax.random.uniform(k_mu, (N, n), dt)
    X = jnp.clip(X, lower, upper)
    span = upper - lower
    safe = jnp.where(span > 0, span, 1)
    e = jnp.asarray(eta_m, dt) + 1
    # delta = (2 mu + (1 - 2 mu)(1 - (X - lower)/span)^e)^(1/e) - 1 for mu <= 0.5, else
    # 1 - (2 (1 - mu) + 2 (mu - 1/2)(1 - (upper - X)/span)^e)^(1/e): each branch's operands are
    # selected before the two powers, so every element takes two powers instead of four.
    low = mu <= 0.5
    pw = (1 - jnp.where(low, X - lower, upper - X) / safe) ** e
    root = jnp.where(low, 2 * mu + (1 - 2 * mu) * pw, 2 * (1 - mu) + 2 * (mu - 0.5) * pw) ** (1 / e)
    delta = jnp.where(low, root - 1, 1 - root)
    X = jnp.where(site & (span > 0), X + span * delta, X)
    return jnp.clip(X, lower, upper)


def ga_half(key, P1, P2, lower, upper, eta_c, p_c, eta_m, p_m):
    """One child per parent pair: SBX (first child) then polynomial mutation (PlatEMO OperatorGAhalf)."""
    k1, k2 = jax.random.split(key)
    C1, _ = sbx(k1, P1, P2, eta_c, p_c)
    return polynomial_mutation(k2, C1, lower, upper, eta_m, p_m)


def gaussian_mutation(key, x_pb, x_gb, form: str = "midpoint"):
    """Bare-bones Gaussian sampling of eq. (18).

    ``form="midpoint"`` (default; docs/design.md, "Reading the paper"):
    ``N((x_pb + x_gb)/2, |x_gb - x_pb|)`` per variable.
    ``form="printed"``: the paper's printed mean ``(x_gb - x_pb)/2`` (a typo, kept selectable).

    Args:
        key: PRNG key.
        x_pb, x_gb: ``(N, n)`` pbest and gbest positions.
        form: "midpoint" or "printed" (static).

    Returns:
        ``(N, n)`` samples (not clipped).
    """
    if form == "midpoint":
        mean = (x_pb + x_gb) / 2
    elif form == "printed":
        mean = (x_gb - x_pb) / 2
    else:
        raise ValueError(f"gaussian_mutation: form must be 'midpoint' or 'printed', got {form!r}")
    std = jnp.abs(x_gb - x_pb)
    return mean + std * jax.random.normal(key, x_pb.shape, x_pb.dtype)


def random_member(key, valid, shape):
    """Uniformly random indices of valid rows: ``shape`` int32 (0 when no row is valid).

    The draw of ``jax.random.categorical(key, where(valid, 0, -inf), shape=shape)``: the argmax
    over valid rows of Gumbel noise ``-log(-log u)``, ``u ~ U(tiny, 1)`` of JAX's default float.
    On the CPU the Gumbel map is left out: it is strictly increasing on every value ``u`` can
    take (tested exhaustively in float32), so the argmax of ``u`` itself picks the same row
    without the two logarithms, which were a third of an R2SMMOPSO iteration there, and the
    argmax is :func:`jaxplan.moo.reductions.argmax_last` (a max and a min: the variadic argmax
    reduce had become the larger part of the draw). Elsewhere
    (a GPU, where the logarithms cost little) it is ``jax.random.categorical`` itself; the form
    is picked when the function is lowered (``lax.platform_dependent``).

    Args:
        key: PRNG key.
        valid: ``(A,)`` bool.
        shape: the output's shape (static tuple).
    """
    dt = jnp.result_type(float)

    def argmax_uniform(key, valid):
        u = jax.random.uniform(key, (*shape, valid.shape[-1]), dt, minval=jnp.finfo(dt).tiny, maxval=1.0)
        return argmax_last(jnp.where(valid, u, -jnp.inf))

    def categorical(key, valid):
        return jax.random.categorical(key, jnp.where(valid, 0.0, -jnp.inf), shape=shape).astype(jnp.int32)

    return jax.lax.platform_dependent(key, valid, cpu=argmax_uniform, default=categorical)
