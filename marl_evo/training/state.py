"""Resume state as plain data: what a checkpoint may hold so that reading it can run no code.

A checkpoint is read with ``torch.load(..., weights_only=True)``, which accepts tensors, numbers,
strings, None, lists, tuples and dicts and refuses anything else before it is built. `to_plain` turns
the state of a run's parts (nested dicts of numpy arrays, numpy scalars, Python numbers and strings,
numpy Generators and bit-generator states) into that form, and `from_plain` turns it back, exactly
(same dtypes, same bits):

* a numpy array becomes ``{"__plain__": "ndarray", "dtype": "float64", "data": tensor}`` (unsigned
  integers wider than 8 bits are stored as the signed integers of the same bits, a dtype torch keeps
  everywhere; byte order becomes native), a numpy scalar the same with kind ``"scalar"``;
* an int outside int64 (a PCG64 state is 128 bits) becomes ``{"__plain__": "int", "value": "<decimal>"}``;
* a numpy Generator becomes ``{"__plain__": "generator", "bit_generator": "PCG64", "state": ...}``;
* torch tensors, bool, float, str, None, lists, tuples and dicts with string keys stay as they are.

Anything else is refused with a `StateError` (a ValueError) that names the key where it was found, in
both directions: a state that cannot be stored fails when saved, and a checkpoint holding data of an
unexpected form fails when resumed.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch

__all__ = ["TAG", "StateError", "Stateful", "from_plain", "to_plain"]

TAG = "__plain__"
"""The key that marks an encoded value (a dict of the state itself may not use it)."""
_INT64 = (-(2**63), 2**63 - 1)
_DTYPES = (
    "bool", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64",
    "float16", "float32", "float64", "complex64", "complex128",
)
_STORED_AS = {"uint16": "int16", "uint32": "int32", "uint64": "int64"}
_BIT_GENERATORS = ("PCG64", "PCG64DXSM", "Philox", "SFC64", "MT19937")
_ALLOWED = (
    "numpy arrays and scalars of dtype bool, int, uint, float or complex; int, float, bool, str, None; "
    "torch tensors; numpy Generators; lists, tuples and dicts with string keys"
)


class StateError(ValueError):
    """A state (or a checkpoint's stored state) holds something other than plain data."""


@runtime_checkable
class Stateful(Protocol):
    """A part of a run whose state goes into checkpoints (an environment, a curriculum, ...)."""

    def state_dict(self) -> Any:
        """The state, in the forms `to_plain` accepts."""

    def load_state_dict(self, state: Any) -> None:
        """Continue from a state that `state_dict` returned (after a round trip through a checkpoint)."""


def to_plain(value: Any, key: str = "state") -> Any:
    """``value`` in checkpoint-safe form (see the module docstring); ``key`` names it in errors."""
    if value is None or type(value) in (bool, float, str):
        return value
    if type(value) is int:
        return value if _INT64[0] <= value <= _INT64[1] else {TAG: "int", "value": str(value)}
    if isinstance(value, np.generic):
        return _array(np.asarray(value), "scalar", key)
    if isinstance(value, np.ndarray):
        return _array(value, "ndarray", key)
    if type(value) is torch.Tensor:
        return value.detach().to("cpu").clone()
    if isinstance(value, np.random.Generator):
        name = type(value.bit_generator).__name__
        if name not in _BIT_GENERATORS:
            raise StateError(f"{key}: a Generator over {name}; storable bit generators: {list(_BIT_GENERATORS)}")
        return {TAG: "generator", "bit_generator": name, "state": to_plain(value.bit_generator.state, f"{key}.state")}
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise StateError(f"{key}: dict key {k!r} is of type {type(k).__name__}; keys must be strings")
            if k == TAG:
                raise StateError(f"{key}: dict key {TAG!r} is reserved")
            out[k] = to_plain(v, f"{key}.{k}")
        return out
    if type(value) in (list, tuple):
        items = [to_plain(v, f"{key}[{i}]") for i, v in enumerate(value)]
        return items if type(value) is list else tuple(items)
    raise StateError(f"{key}: cannot store a {type(value).__module__}.{type(value).__qualname__}; allowed: {_ALLOWED}")


def from_plain(value: Any, key: str = "state") -> Any:
    """The state that `to_plain` encoded as ``value``; a StateError naming ``key`` on any other form."""
    if value is None or type(value) in (bool, int, float, str):
        return value
    if type(value) is torch.Tensor:
        return value
    if isinstance(value, dict) and all(type(k) is str for k in value):
        if TAG in value:
            return _decode_tagged(value, key)
        return {k: from_plain(v, f"{key}.{k}") for k, v in value.items()}
    if type(value) in (list, tuple):
        items = [from_plain(v, f"{key}[{i}]") for i, v in enumerate(value)]
        return items if type(value) is list else tuple(items)
    if isinstance(value, dict):
        bad = next(k for k in value if type(k) is not str)
        raise StateError(f"{key}: dict key {bad!r} is of type {type(bad).__name__}; keys must be strings")
    raise StateError(f"{key}: unexpected {type(value).__module__}.{type(value).__qualname__} in a stored state; allowed: {_ALLOWED}")


def _array(value: np.ndarray, kind: str, key: str) -> dict[str, Any]:
    name = value.dtype.name
    if name not in _DTYPES:
        raise StateError(f"{key}: cannot store an array of dtype {value.dtype}; allowed dtypes: {list(_DTYPES)}")
    arr = np.array(value, dtype=value.dtype.newbyteorder("="), order="C", copy=True)
    data = torch.from_numpy(arr.view(_STORED_AS.get(name, name)))
    return {TAG: kind, "dtype": name, "data": data}


def _decode_tagged(value: dict[str, Any], key: str) -> Any:
    kind = value[TAG]
    fields = {"ndarray": {"dtype", "data"}, "scalar": {"dtype", "data"}, "int": {"value"},
              "generator": {"bit_generator", "state"}}
    if kind not in fields:
        raise StateError(f"{key}: unknown stored kind {kind!r}; known: {sorted(fields)}")
    if set(value) - {TAG} != fields[kind]:
        raise StateError(f"{key}: a stored {kind} has fields {sorted(set(value) - {TAG})}; expected {sorted(fields[kind])}")
    if kind == "int":
        text = value["value"]
        if type(text) is not str or not text.lstrip("-").isdigit():
            raise StateError(f"{key}: stored int {text!r} is not a decimal string")
        return int(text)
    if kind == "generator":
        name = value["bit_generator"]
        if name not in _BIT_GENERATORS:
            raise StateError(f"{key}: bit generator {name!r}; known: {list(_BIT_GENERATORS)}")
        gen = np.random.Generator(getattr(np.random, name)())
        try:
            gen.bit_generator.state = from_plain(value["state"], f"{key}.state")
        except (TypeError, ValueError, KeyError) as exc:
            raise StateError(f"{key}: not a {name} state: {exc}") from exc
        return gen
    name, data = value["dtype"], value["data"]
    if name not in _DTYPES:
        raise StateError(f"{key}: stored dtype {name!r}; allowed dtypes: {list(_DTYPES)}")
    stored = _STORED_AS.get(name, name)
    if type(data) is not torch.Tensor or data.dtype != getattr(torch, stored):
        what = f"a {data.dtype} tensor" if isinstance(data, torch.Tensor) else f"a {type(data).__name__}"
        raise StateError(f"{key}: a stored {name} array must hold a torch.{stored} tensor, got {what}")
    if kind == "scalar" and data.dim() != 0:
        raise StateError(f"{key}: a stored scalar has shape {tuple(data.shape)}")
    arr = data.detach().cpu().contiguous().numpy().view(name)
    return arr[()] if kind == "scalar" else arr
