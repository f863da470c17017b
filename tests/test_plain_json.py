"""One sanitiser for every JSON report and log: strict JSON out, infinities back in."""

from __future__ import annotations

import json
import math

import numpy as np

from marl_evo.plain_json import json_restore, json_safe


def test_json_safe_writes_strict_json_and_restores_infinities():
    value = {"a": math.inf, "b": -math.inf, "c": math.nan, 3: (1, np.float32(0.5), np.int64(7), np.bool_(True)),
             "d": np.array([[1.0, np.inf]]), "e": [None, "x", {"f": float("-inf")}]}
    text = json.dumps(json_safe(value), allow_nan=False)  # strict: raises on any infinity or NaN left
    back = json_restore(json.loads(text))
    assert back == {"a": math.inf, "b": -math.inf, "c": None, "3": [1, 0.5, 7, True], "d": [[1.0, math.inf]],
                    "e": [None, "x", {"f": -math.inf}]}
    assert type(back["3"][2]) is int and type(back["3"][3]) is bool


def test_json_safe_leaves_plain_data_as_it_is():
    rng = np.random.default_rng(0)
    for _ in range(50):
        plain = {"x": float(rng.normal()), "n": int(rng.integers(100)), "s": "inf-ish", "l": [float(v) for v in rng.normal(size=3)]}
        assert json_safe(plain) == plain and json_restore(json_safe(plain)) == plain
