"""GA3C-CADRL (Everett et al., IROS 2018) as a torch module that loads the published checkpoint.

The network reads one 138-float vector per agent (see :mod:`marl_evo.sensors.ga3c`): the number of
other agents ``n``, four own-state features, and 19 slots of 7 features per other agent. An LSTM with
64 units runs over the first ``n`` slots (farthest first, so the closest agent is the last step); its
final hidden state joins the normalised own state and passes through three 256-unit ReLU layers to an
11-way policy head and a value head. The cell is TensorFlow's ``LSTMCell`` (gate order i, j, f, o;
forget bias +1.0; no peepholes), and the weights keep TensorFlow's [in, out] kernel layout for the
LSTM, so :meth:`GA3CCADRL.from_tf_checkpoint` reproduces the original graph's outputs to float32
rounding. The whole batch steps together; each row's hidden state is read at its own ``n``-th step,
so slots past ``n`` never affect the output.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

from marl_evo.controllers.action_codes import GA3C_ACTIONS
from marl_evo.policies.tf_checkpoint import CheckpointError, read_tf_checkpoint

__all__ = ["GA3CCADRL", "GA3C_ACTIONS", "GA3C_MAX_OTHERS", "GA3C_OBS_SIZE", "GA3C_OTHER_SIZE"]

GA3C_MAX_OTHERS = 19
GA3C_OTHER_SIZE = 7
GA3C_HOST_SIZE = 4
GA3C_OBS_SIZE = 1 + GA3C_HOST_SIZE + GA3C_MAX_OTHERS * GA3C_OTHER_SIZE  # 138
GA3C_HIDDEN = 64


# Normalisation used inside the original graph: x_norm = (x - mean) / std.
_HOST_MEAN = [0.0, 0.0, 1.0, 0.5]  # dist to goal, heading to goal, preferred speed, radius
_HOST_STD = [5.0, 3.14, 1.0, 1.0]
_OTHER_MEAN = [0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 1.0]
_OTHER_STD = [5.0, 5.0, 1.0, 1.0, 1.0, 5.0, 1.0]

# Module parameter -> (checkpoint tensor, transpose to torch's [out, in] layout?)
_TF_NAMES: dict[str, tuple[str, bool]] = {
    "lstm.kernel": ("rnn/lstm_cell/kernel:0", False),
    "lstm.bias": ("rnn/lstm_cell/bias:0", False),
    "layer1.weight": ("layer1/kernel:0", True),
    "layer1.bias": ("layer1/bias:0", False),
    "layer2.weight": ("layer2/kernel:0", True),
    "layer2.bias": ("layer2/bias:0", False),
    "fullyconnected1.weight": ("fullyconnected1/kernel:0", True),
    "fullyconnected1.bias": ("fullyconnected1/bias:0", False),
    "logits_p.weight": ("logits_p/kernel:0", True),
    "logits_p.bias": ("logits_p/bias:0", False),
    "logits_v.weight": ("logits_v/kernel:0", True),
    "logits_v.bias": ("logits_v/bias:0", False),
}


class TFLSTMCell(nn.Module):
    """TensorFlow ``LSTMCell`` parameters: ``kernel`` [in + hidden, 4 hidden], ``bias`` [4 hidden].

    Gates are ordered i (input), j (candidate), f (forget), o (output); ``forget_bias`` is added to f.
    """

    def __init__(self, input_size: int, hidden_size: int, forget_bias: float = 1.0) -> None:
        super().__init__()
        self.input_size, self.hidden_size, self.forget_bias = input_size, hidden_size, forget_bias
        self.kernel = nn.Parameter(torch.empty(input_size + hidden_size, 4 * hidden_size))
        self.bias = nn.Parameter(torch.empty(4 * hidden_size))

    def final_hidden(self, seq: Tensor, lengths: Tensor) -> Tensor:
        """Hidden state [B, hidden] after the first ``lengths[b]`` steps of ``seq`` [B, T, input].

        Every row runs the same steps (up to the longest length); each row's result is read at its own
        last valid step, so the padding after it never reaches the output (zero state when length 0).
        """
        batch, width = seq.shape[0], self.hidden_size
        out = seq.new_zeros(batch, width)
        steps = int(lengths.max()) if batch else 0
        if steps == 0:
            return out
        x_proj = seq[:, :steps] @ self.kernel[: self.input_size] + self.bias  # [B, T, 4 hidden]
        x_proj[..., 2 * width : 3 * width] += self.forget_bias
        k_h = self.kernel[self.input_size :]
        h, c = out, out
        hs = []
        for t in range(steps):
            z = torch.addmm(x_proj[:, t], h, k_h)
            gates = torch.sigmoid(z)  # i, (j unused), f, o
            c = torch.addcmul(
                gates[:, 2 * width : 3 * width] * c, gates[:, :width], torch.tanh(z[:, width : 2 * width])
            )
            h = gates[:, 3 * width :] * torch.tanh(c)
            hs.append(h)
        last = torch.stack(hs, 1)[torch.arange(batch, device=seq.device), (lengths - 1).clamp(min=0)]
        return torch.where((lengths > 0)[:, None], last, out)


class GA3CCADRL(nn.Module):
    """The GA3C-CADRL policy/value network; ``forward(x [B,138]) -> (logits [B,11], value [B])``.

    A plain constructor gives TensorFlow's default initialisation (Glorot-uniform kernels, zero
    biases) drawn from ``generator`` (the global torch RNG if None); use :meth:`from_tf_checkpoint`
    for the published weights or :meth:`random_init` for a seeded fresh network.
    """

    def __init__(self, generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.lstm = TFLSTMCell(GA3C_OTHER_SIZE, GA3C_HIDDEN)
        self.layer1 = nn.utils.skip_init(nn.Linear, GA3C_HOST_SIZE + GA3C_HIDDEN, 256)
        self.layer2 = nn.utils.skip_init(nn.Linear, 256, 256)
        self.fullyconnected1 = nn.utils.skip_init(nn.Linear, 256, 256)
        self.logits_p = nn.utils.skip_init(nn.Linear, 256, len(GA3C_ACTIONS))
        self.logits_v = nn.utils.skip_init(nn.Linear, 256, 1)
        mean = [0.0] + _HOST_MEAN + _OTHER_MEAN * GA3C_MAX_OTHERS
        std = [1.0] + _HOST_STD + _OTHER_STD * GA3C_MAX_OTHERS
        self.register_buffer("input_mean", torch.tensor(mean, dtype=torch.float32))
        self.register_buffer("input_std", torch.tensor(std, dtype=torch.float32))
        self.reset_parameters(generator)

    @torch.no_grad()
    def reset_parameters(self, generator: torch.Generator | None = None) -> None:
        """Glorot-uniform kernels and zero biases, as TensorFlow initialises these layers."""
        nn.init.xavier_uniform_(self.lstm.kernel, generator=generator)
        self.lstm.bias.zero_()
        for layer in (self.layer1, self.layer2, self.fullyconnected1, self.logits_p, self.logits_v):
            nn.init.xavier_uniform_(layer.weight, generator=generator)
            layer.bias.zero_()

    @classmethod
    def random_init(cls, seed: int | None = None, generator: torch.Generator | None = None) -> GA3CCADRL:
        """A freshly initialised network for training from scratch, reproducible from ``seed``."""
        if generator is None and seed is not None:
            generator = torch.Generator().manual_seed(seed)
        return cls(generator)

    @classmethod
    def from_tf_checkpoint(cls, prefix: str | Path, verify_crc: bool = True) -> GA3CCADRL:
        """Load the trainable weights of a GA3C-CADRL TensorFlow checkpoint (e.g. ``.../network_01900000``)."""
        tensors = read_tf_checkpoint(
            prefix, names=[tf for tf, _ in _TF_NAMES.values()], verify_crc=verify_crc
        )
        net = cls(torch.Generator().manual_seed(0))
        params = dict(net.named_parameters())
        with torch.no_grad():
            for name, (tf_name, transpose) in _TF_NAMES.items():
                value = torch.from_numpy(
                    np.ascontiguousarray(tensors[tf_name].T if transpose else tensors[tf_name])
                )
                if value.shape != params[name].shape:
                    raise CheckpointError(
                        f"{prefix}: tensor {tf_name!r} has shape {list(tensors[tf_name].shape)}, "
                        f"which does not fit GA3C-CADRL's {name} {list(params[name].shape)}"
                    )
                params[name].copy_(value)
        return net

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """Policy logits [B, 11] and value [B] for observation vectors ``x`` [B, 138]."""
        if x.shape[-1] != GA3C_OBS_SIZE:
            raise ValueError(f"expected observations of size {GA3C_OBS_SIZE}, got shape {tuple(x.shape)}")
        x = x.to(self.input_mean.dtype)
        batch = x.shape[0]
        # Sequence length as the original graph casts it (float -> int32 truncates toward zero).
        n = x[:, 0].to(torch.int64).clamp(0, GA3C_MAX_OTHERS)
        xn = (x - self.input_mean) / self.input_std
        host = xn[:, 1 : 1 + GA3C_HOST_SIZE]
        others = xn[:, 1 + GA3C_HOST_SIZE :].reshape(batch, GA3C_MAX_OTHERS, GA3C_OTHER_SIZE)
        h = self.lstm.final_hidden(others, n)
        z = torch.relu(self.layer1(torch.cat([host, h], dim=1)))
        z = torch.relu(self.layer2(z))
        z = torch.relu(self.fullyconnected1(z))
        return self.logits_p(z), self.logits_v(z).squeeze(-1)

    @torch.no_grad()
    def act(self, x: Tensor) -> Tensor:
        """Index [B] of the most probable action (how the published policy acts)."""
        return self.forward(x)[0].argmax(dim=-1)
