"""Short policy names in tables keep the navigator's prefix, so wrapped rows differ from plain ones."""

from marl_evo.evaluation.matrix import label
from marl_evo.evaluation.sensitivity import _short
from marl_evo.policies.registry import split_navigator


def test_split_navigator():
    assert split_navigator("mpc") == ("", "mpc")
    assert split_navigator("wp+mpc") == ("wp+", "mpc")
    assert split_navigator("wp+walls+ga3c-cadrl:/x/n") == ("wp+walls+", "ga3c-cadrl:/x/n")


def test_matrix_label_keeps_navigator_prefix():
    assert label("policies/x.pt") == "x"
    assert label("wp+policies/x.pt") == "wp+x"
    assert label("ga3c-cadrl:/x/network_01900000") == "ga3c-cadrl"
    assert label("wp+ga3c-cadrl:/x/network_01900000") == "wp+ga3c-cadrl"
    assert label("wp+walls+ga3c-cadrl:/x/network_01900000") == "wp+walls+ga3c-cadrl"
    assert label("wp+mpc") == "wp+mpc" and label("wp+runs/ppo/policy.pt") == "wp+ppo"


def test_sensitivity_short_keeps_navigator_prefix():
    assert _short("wp+policies/x.pt") == "wp+x.pt"
    assert _short("policies/x.pt") == "x.pt"
    assert _short("wp+ga3c-cadrl:/x/network_01900000") == "wp+GA3C-CADRL (network_01900000)"
    assert _short("wp+walls+mpc") == "wp+walls+mpc"
