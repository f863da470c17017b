"""Plain-data resume state: exact round trips through a weights-only checkpoint, and clear refusals."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from marl_evo.training.state import TAG, StateError, from_plain, to_plain


def through_checkpoint(value):
    """``value`` encoded, saved with torch.save, read back with weights_only=True and decoded."""
    buf = io.BytesIO()
    torch.save({"state": to_plain(value)}, buf)
    buf.seek(0)
    return from_plain(torch.load(buf, weights_only=True)["state"])


def test_every_kind_round_trips_exactly():
    gen = np.random.default_rng(3)
    gen.random(5)
    big = np.array([0, 2**63, 2**64 - 1], np.uint64)
    state = {
        "arrays": {d: np.arange(6).reshape(2, 3).astype(d) for d in ("bool", "int8", "int32", "int64", "uint8",
                                                                     "uint16", "uint32", "float16", "float32")},
        "big_uint64": big,
        "float64_bits": np.array([0.1, -0.0, np.nan, np.inf, 5e-324]),
        "complex": np.array([1 + 2j], np.complex128),
        "empty": np.zeros((0, 3), bool),
        "strided": np.arange(10.0)[::-3],
        "scalars": [np.float32(1.5), np.float64(0.1), np.int64(-7), np.uint64(2**64 - 1), np.bool_(True)],
        "numbers": (1, -2**100, 2**127 + 1, 0.25, True, None, "text"),
        "pcg64_state": np.random.default_rng(9).bit_generator.state,  # 128-bit ints
        "philox_state": np.random.Philox(4).state,  # uint64 arrays
        "generator": gen,
        "tensor": torch.arange(4, dtype=torch.int16),
    }
    back = through_checkpoint(state)
    for name, a in state["arrays"].items():
        b = back["arrays"][name]
        assert type(b) is np.ndarray and b.dtype == a.dtype and b.shape == a.shape and np.array_equal(a, b), name
    assert back["big_uint64"].dtype == np.uint64 and back["big_uint64"].tolist() == big.tolist()
    assert back["float64_bits"].tobytes() == state["float64_bits"].tobytes()
    assert back["complex"].dtype == np.complex128 and back["complex"][0] == 1 + 2j
    assert back["empty"].shape == (0, 3) and back["empty"].dtype == bool
    assert back["strided"].tolist() == [9.0, 6.0, 3.0, 0.0]
    for a, b in zip(state["scalars"], back["scalars"]):
        assert type(b) is type(a) and a == b
    assert back["numbers"] == state["numbers"] and type(back["numbers"]) is tuple
    assert back["pcg64_state"] == state["pcg64_state"]
    replay = np.random.Philox()
    replay.state = back["philox_state"]
    assert replay.random_raw() == np.random.Philox(4).random_raw()
    assert isinstance(back["generator"], np.random.Generator)
    assert back["generator"].random(3).tolist() == gen.random(3).tolist()  # continues the same stream
    assert torch.equal(back["tensor"], state["tensor"])


def test_encoded_form_is_only_tensors_and_builtins():
    plain = to_plain({"a": np.ones(3), "rng": np.random.default_rng(1), "n": 2**100})

    def leaves(x):
        if isinstance(x, dict):
            for v in x.values():
                yield from leaves(v)
        elif isinstance(x, (list, tuple)):
            for v in x:
                yield from leaves(v)
        else:
            yield x

    kinds = {type(v) for v in leaves(plain)}
    assert kinds <= {torch.Tensor, int, float, str, bool, type(None)}
    assert all(abs(v) < 2**63 for v in leaves(plain) if type(v) is int)  # 128-bit ints stored as text


@pytest.mark.parametrize(
    "value, pattern",
    [
        ({"x": object()}, r"curriculum\.x: cannot store a builtins\.object"),
        ({"x": {1: 2}}, r"curriculum\.x: dict key 1 is of type int"),
        ({"x": [np.array(["a"])]}, r"curriculum\.x\[0\]: cannot store an array of dtype <U1"),
        ({"x": np.array([None])}, r"curriculum\.x: cannot store an array of dtype object"),
        ({"x": {TAG: "ndarray"}}, r"curriculum\.x: dict key '__plain__' is reserved"),
        ({"x": np.random.Generator(np.random.MT19937(1)).bit_generator}, r"curriculum\.x: cannot store a numpy"),
    ],
)
def test_unstorable_state_names_the_key(value, pattern):
    with pytest.raises(StateError, match=pattern):
        to_plain(value, "curriculum")


@pytest.mark.parametrize(
    "stored, pattern",
    [
        ({"x": np.int64(3)}, r"env\.x: unexpected numpy\.int64"),
        ({"x": torch.Size([2])}, r"env\.x: unexpected torch\.Size"),
        ({"x": {TAG: "pickle", "data": torch.zeros(1, dtype=torch.uint8)}}, r"env\.x: unknown stored kind 'pickle'"),
        ({"x": {TAG: "ndarray", "dtype": "float64", "data": torch.zeros(2)}},
         r"env\.x: a stored float64 array must hold a torch\.float64 tensor, got a torch\.float32 tensor"),
        ({"x": {TAG: "ndarray", "dtype": "object", "data": torch.zeros(2)}}, r"env\.x: stored dtype 'object'"),
        ({"x": {TAG: "ndarray", "dtype": "int64"}}, r"env\.x: a stored ndarray has fields \['dtype'\]"),
        ({"x": {TAG: "int", "value": "1e9"}}, r"env\.x: stored int '1e9' is not a decimal string"),
        ({"x": {TAG: "generator", "bit_generator": "Evil", "state": {}}}, r"env\.x: bit generator 'Evil'"),
        ({"x": {TAG: "generator", "bit_generator": "PCG64", "state": {"bit_generator": "SFC64"}}},
         r"env\.x: not a PCG64 state"),
        ({"x": [{2: 1}]}, r"env\.x\[0\]: dict key 2 is of type int"),
    ],
)
def test_unexpected_stored_state_names_the_key(stored, pattern):
    with pytest.raises(StateError, match=pattern):
        from_plain(stored, "env")
