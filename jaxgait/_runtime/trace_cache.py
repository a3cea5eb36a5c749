"""Traced programs kept on disk, so that a later process skips jax's tracing and lowering.

A gait's dynamics is thousands of scalar operations per sample: tracing and lowering one
of jaxgait's programs takes seconds, and JAX's persistent compilation cache keeps only
XLA's half of the work (a warm tiny study spent half its time tracing, benchmarks/NOTES.md
§33). `trace_cached` keeps the other half. On the first call with a new signature it
exports the function (`jax.export`: the lowered program and its calling convention),
writes it to the `traces/` folder of the compilation cache and calls the exported
program; a later process with the same signature reads it back and calls it, and XLA's
compile comes from the compilation cache as before. The program is the one jax would
have traced, so the numbers are the same.

The signature is everything the traced program depends on: the function's name, the
source of every jaxgait module (an edit anywhere is a new signature), the versions of
jax, jaxlib and equinox, the jax settings that change a trace (float64 mode, matmul
precision, dtype promotion), the backend, and the arguments' tree structure, shapes,
dtypes and weak types and the values of the static ones. A static value is part
of a signature only when its repr is its value (numbers, strings, booleans, None, or an
object with a `_trace_key` method such as `jg.objective`'s functions); any other (a
function of the user's) makes the call bypass the cache. So do traced arguments (under
the caller's jit, vmap or grad the function is inlined into the caller's program, as
before), arrays spread over several devices, and `jax.disable_jit()`.

It is on while JAX's compilation cache is (`jg.enable_compilation_cache()`, the `jaxgait`
command, the test session); JAXGAIT_TRACE_CACHE=0 turns it off. The files are trusted
code, as the compilation cache's are: keep the folder writable by you only.
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import jaxlib
import numpy as np

from ..files import atomic_write
from .env import FALSE

_FORMAT = 1  # bump when the file's layout changes
_SCALARS = (bool, int, float, complex)
_SAFE_STATIC = (*_SCALARS, str, type(None))
_BYPASS = object()


def _on() -> bool:
    return os.environ.get("JAXGAIT_TRACE_CACHE", "1") not in FALSE


def _folder() -> Path | None:
    """<compilation cache>/traces, or None while JAX's compilation cache is off."""
    base = jax.config.jax_compilation_cache_dir
    if not base or not _on() or jax.config.jax_disable_jit:
        return None
    return Path(base) / "traces"


# the whole package (this module lives in jaxgait/_runtime/): an edit to any module of
# jaxgait makes every signature new
PACKAGE_ROOT = Path(__file__).resolve().parents[1]


def source_digest(root: Path) -> bytes:
    """sha256 of every .py file under `root`, with its relative path."""
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.digest()


@functools.cache
def _environment() -> bytes:
    """What every signature holds: the source of jaxgait and the versions it runs on."""
    h = hashlib.sha256(source_digest(PACKAGE_ROOT))
    for part in (jax.__version__, jaxlib.__version__, eqx.__version__, _FORMAT):
        h.update(repr(part).encode())
    return h.digest()


def _static_key(x) -> str | None:
    """A static value's key, or None when its repr does not identify it."""
    if isinstance(x, _SAFE_STATIC):
        return f"{type(x).__name__}:{x!r}"
    key = getattr(type(x), "_trace_key", None)
    return None if key is None else f"{type(x).__qualname__}:{key(x)}"


def _aval(x) -> tuple | None:
    """(shape, dtype, weak type) of an array leaf, or None when the call must bypass."""
    if isinstance(x, jax.core.Tracer):
        return None
    if isinstance(x, jax.Array):
        if len(x.sharding.device_set) > 1 or jax.dtypes.issubdtype(x.dtype, jax.dtypes.extended):
            return None
        return (x.shape, str(x.dtype), bool(x.weak_type))
    return (np.shape(x), str(np.asarray(x).dtype), False)


def _skeleton(tree):
    """The tree with its leaves numbered: a Python object that pickles (a tree structure
    of equinox modules does not unpickle), from which `jax.tree.structure` gives the
    structure back in another process."""
    return jax.tree.unflatten(tree, list(range(tree.num_leaves)))


class TraceCached:
    """`jax.jit(fn)` (or `eqx.filter_jit(fn)` with `filter=True`) whose traced programs
    are kept on disk (module doc). Made by `trace_cached`."""

    def __init__(self, fn, name, static_argnames, compiler_options, filter):
        self._fn, self._name, self._filter = fn, name, filter
        self._static_argnames = tuple(static_argnames)
        self._options = compiler_options
        if filter:
            self._jitted = eqx.filter_jit(fn)
        else:
            self._jitted = jax.jit(fn, static_argnames=static_argnames,
                                   compiler_options=compiler_options)  # fmt: skip
        self._programs: dict = {}
        self._known: dict = {}  # quick key -> (program, dynamic leaves' positions) or _BYPASS
        functools.update_wrapper(self, fn)

    def _cache_size(self) -> int:
        """Programs held: traced by jax here, or exported (read back or written)."""
        return self._jitted._cache_size() + sum(v is not _BYPASS for v in self._programs.values())

    def _split(self, args, kwargs):
        """(in-memory key, dynamic leaves, rebuild) or None when the call must bypass."""
        static = {k: v for k, v in kwargs.items() if k in self._static_argnames}
        if len(static) != len(kwargs):
            return None
        skeys = tuple(sorted((k, _static_key(v)) for k, v in static.items()))
        if any(k is None for _, k in skeys):
            return None
        leaves, tree = jax.tree.flatten(args)
        parts, dynamic, positions = [], [], []
        for i, x in enumerate(leaves):
            if isinstance(x, _SCALARS) and not self._filter:
                x = jnp.asarray(x)  # jax.jit's rule: a Python scalar is a weak-typed array
            if eqx.is_array(x):
                aval = _aval(x)
                if aval is None:
                    return None
                parts.append(aval)
                dynamic.append(x)
                positions.append(i)
            elif self._filter and (k := _static_key(x)) is not None:
                parts.append(k)
            else:
                return None

        def rebuild(dyn):
            out = list(leaves)
            for i, x in zip(positions, dyn, strict=True):
                out[i] = x
            return jax.tree.unflatten(tree, out), static

        return (tree, tuple(parts), skeys), dynamic, rebuild, positions

    def __call__(self, *args, **kwargs):
        folder = _folder()
        if folder is None:
            return self._jitted(*args, **kwargs)
        leaves, tree = jax.tree.flatten(args)
        quick = self._quick_key(tree, leaves, kwargs)
        known = self._known.get(quick) if quick is not None else None
        if known is None:
            known = self._resolve(folder, args, kwargs)
            if quick is not None:
                self._known[quick] = known
        if known is _BYPASS:
            return self._jitted(*args, **kwargs)
        (call, out_tree), positions = known
        return jax.tree.unflatten(out_tree, call(*[leaves[i] for i in positions]))

    def _quick_key(self, tree, leaves, kwargs):
        """What the signature depends on, read off the flattened call cheaply, or None
        (an unhashable static value): a call with the same quick key has the same
        signature (or bypasses the cache as well), so its program is looked up without
        `_split`'s checks and conversions."""
        try:
            skeys = tuple(sorted((k, _static_key(v)) for k, v in kwargs.items()))
            key = (tree, tuple(map(self._leaf_key, leaves)), skeys)
            hash(key)
        except TypeError:
            return None
        return key

    def _leaf_key(self, x):
        """A leaf's part of the quick key: an array's type, shape, dtype, weak type and
        placement; a Python scalar's type (and its value where it is static); any other
        leaf's static key (None: it bypasses)."""
        if isinstance(x, jax.core.Tracer):
            return (type(x),)
        if isinstance(x, jax.Array):
            return (type(x), x.shape, x.dtype, x.weak_type, x.sharding)
        if isinstance(x, np.ndarray | np.generic):
            return (type(x), x.shape, x.dtype)
        if isinstance(x, _SCALARS):
            return (type(x), x) if self._filter else (type(x),)
        return (type(x), _static_key(x))

    def _resolve(self, folder, args, kwargs):
        """(program, positions of the dynamic leaves) of a call, or _BYPASS."""
        split = self._split(args, kwargs)
        if split is None:
            return _BYPASS
        key, dynamic, rebuild, positions = split
        entry = self._programs.get(key)
        if entry is None:
            entry = self._load_or_export(folder, key, dynamic, rebuild)
            self._programs[key] = entry
        return _BYPASS if entry is _BYPASS else (entry, positions)

    def _file(self, folder, key) -> Path:
        tree, parts, skeys = key
        h = hashlib.sha256(_environment())
        config = (jax.config.jax_enable_x64, jax.config.jax_default_matmul_precision,
                  jax.config.jax_numpy_dtype_promotion, jax.default_backend())  # fmt: skip
        for part in (self._name, config, pickle.dumps(_skeleton(tree)), parts, skeys):
            h.update(part if isinstance(part, bytes) else repr(part).encode())
        return folder / f"{self._name}-{h.hexdigest()[:32]}.jaxtrace"

    def _load_or_export(self, folder, key, dynamic, rebuild):
        try:
            path = self._file(folder, key)
        except Exception:  # a tree that does not pickle: no signature
            return _BYPASS
        if path.exists():
            try:
                saved = pickle.loads(path.read_bytes())
                exported = jax.export.deserialize(bytearray(saved["exported"]))
                out_tree = jax.tree.structure(saved["outputs"])
                if out_tree.num_leaves == len(exported.out_avals):
                    return self._callable(exported), out_tree
            except Exception:  # torn, or written by another format: export again
                pass
        box = {}

        def flat(*dyn):
            args, static = rebuild(dyn)
            out, box["tree"] = jax.tree.flatten(self._fn(*args, **static))
            return out

        try:
            exported = jax.export.export(jax.jit(flat))(*dynamic)
        except Exception:  # the plain jit raises the same error, or runs what export cannot
            return _BYPASS
        try:
            data = {"exported": bytes(exported.serialize()), "outputs": _skeleton(box["tree"])}
            atomic_write(path, pickle.dumps(data))
        except Exception:  # a folder we cannot write to: this process keeps its program
            pass
        return self._callable(exported), box["tree"]

    def _callable(self, exported):
        return jax.jit(exported.call, compiler_options=self._options)


def trace_cached(fn=None, *, name: str, static_argnames=(), compiler_options=None,
                 filter: bool = False):  # fmt: skip
    """`jax.jit(fn, static_argnames=..., compiler_options=...)`, or with `filter=True`
    `eqx.filter_jit(fn)` (every non-array argument static), whose traced programs are
    kept on disk beside the compilation cache (module doc). `name` names the files and
    is part of every signature: one name per function. Usable as a decorator."""
    if fn is None:
        return lambda f: trace_cached(f, name=name, static_argnames=static_argnames,
                                      compiler_options=compiler_options, filter=filter)  # fmt: skip
    return TraceCached(fn, name, static_argnames, compiler_options, filter)
