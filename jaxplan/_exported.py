"""Traced programs kept on disk, so that a second process neither traces nor compiles them.

The persistent XLA compilation cache (:func:`jaxplan.enable_compile_cache`) saves the *compile*
of a program, but a new process still has to *trace* it first to know its cache key -- for the
loop's frame step that is most of a warm start (MJX's Python is slow to trace). :func:`compiled`
therefore also keeps the traced program: the first call exports it (``jax.export``, StableHLO
plus the input and output tree structures) into ``<cache>-traced/``; a later process with the
same sources, shapes, dtypes, static settings, JAX version, backend and flags loads it, and the
compile that follows is a hit of the XLA cache. Without a compilation cache (``off``, as in the
tests) it is a plain ``jax.jit(fn).lower(*args).compile()``.
"""

from __future__ import annotations

import hashlib
import os
import pickle
from pathlib import Path
from typing import Any, Callable

import jax
import jax.numpy as jnp

from jaxplan import provenance


def folder() -> Path | None:
    """Where the traced programs live: beside the XLA compilation cache; None when it is off."""
    where = os.environ.get("JAXPLAN_COMPILE_CACHE", os.path.expanduser("~/.cache/jaxplan/xla"))
    if where == "off" or not jax.config.jax_compilation_cache_dir:
        return None
    return Path(where.rstrip("/") + "-traced")


def _specs(leaves) -> list[jax.ShapeDtypeStruct]:
    """Abstract values of the leaves, weak types kept (a Python float stays weakly typed)."""
    return [jax.ShapeDtypeStruct(jnp.shape(x), jnp.result_type(x),
                                 weak_type=getattr(x, "weak_type", isinstance(x, (bool, int, float, complex))))
            for x in leaves]


def _key(name: str, treedef, specs) -> str:
    h = hashlib.sha256()
    for part in (name, str(treedef), repr([(s.shape, str(s.dtype), s.weak_type) for s in specs]),
                 provenance.source_digest(), jax.__version__, jax.default_backend(),
                 str(jax.config.jax_enable_x64), os.environ.get("XLA_FLAGS", "")):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:24]


def compiled(fn: Callable, *args: Any, name: str):
    """``fn`` compiled for ``args`` (pytrees), as a callable of the same arguments.

    Returns ``(call, loaded)``: ``call(*args)`` runs the compiled program (same pytree in and
    out as ``fn``); ``loaded`` says the traced program came from disk.
    """
    where = folder()
    try:
        import flatbuffers  # noqa: F401, PLC0415  (jax.export's serialization needs it)
    except ImportError:
        where = None
    if where is None:
        return jax.jit(fn).lower(*args).compile(), False
    leaves, treedef = jax.tree_util.tree_flatten(args)
    specs = _specs(leaves)
    path = where / f"{name}-{_key(name, treedef, specs)}.pkl"
    loaded = path.is_file()
    if loaded:
        blob = pickle.loads(path.read_bytes())
        exported, out_tree = jax.export.deserialize(blob["exported"]), blob["out_tree"]
    else:
        box = {}

        def flat(*xs):
            out, box["tree"] = jax.tree_util.tree_flatten(fn(*jax.tree_util.tree_unflatten(treedef, xs)))
            return out

        exported = jax.export.export(jax.jit(flat))(*specs)
        out_tree = box["tree"]
        provenance.write_bytes(path, pickle.dumps({"exported": exported.serialize(), "out_tree": out_tree}))
    program = jax.jit(exported.call).lower(*leaves).compile()

    def call(*a):
        return jax.tree_util.tree_unflatten(out_tree, program(*jax.tree_util.tree_leaves(a)))

    return call, loaded
