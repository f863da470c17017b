"""Short policy names in tables keep the navigator's prefix, so wrapped rows differ from plain ones."""

from marl_evo.evaluation.matrix import MIX, label
from marl_evo.policies.registry import spec_label, split_navigator


def test_split_navigator():
    assert split_navigator("mpc") == ("", "mpc")
    assert split_navigator("wp+mpc") == ("wp+", "mpc")
    assert split_navigator("wp+walls+ga3c-cadrl:/x/n") == ("wp+walls+", "ga3c-cadrl:/x/n")


def test_spec_label_keeps_navigator_prefix():
    assert spec_label("policies/x.pt") == "x"
    assert spec_label("wp+policies/x.pt") == "wp+x"
    assert spec_label("wp+../policies/evolutionary_ga3c.pt") == "wp+evolutionary_ga3c"
    assert spec_label("ga3c-cadrl:/x/network_01900000") == "GA3C-CADRL"
    assert spec_label("wp+ga3c-cadrl:/x/network_01900000") == "wp+GA3C-CADRL"
    assert spec_label("wp+walls+ga3c-cadrl:/x/network_01900000") == "wp+walls+GA3C-CADRL"
    assert spec_label("wp+ga3c-cadrl:../../shared/ga3c_cadrl/network_01900000", checkpoint=True) == (
        "wp+GA3C-CADRL (network_01900000)")
    assert spec_label("wp+mpc") == "wp+mpc" and spec_label("wp+walls+mpc") == "wp+walls+mpc"
    assert spec_label("wp+runs/ppo/policy.pt") == "wp+ppo" and spec_label("runs/ppo") == "ppo"
    assert spec_label("straight") == "straight"


def test_matrix_label_names_the_mixed_crowd():
    assert label(None) == MIX and label("wp+policies/x.pt") == "wp+x"
