"""Behaviour cloning: an MLP fitted by regression from (observation, desired goal) to the expert's actions.

The baseline that copies actions instead of recovering a reward. It is trained with torch and acts in
numpy (its weights are a few arrays), so rollout workers need nothing but the weights file.
"""

import copy
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from common.errors import UserError
from experts.episodes import Episodes

#: What the cloned policy reads, in this order: the robot's own state, then the goal.
INPUT_KEYS = ("observation", "desired_goal")


@dataclass(frozen=True)
class BCSettings:
    """Mirrors the [bc] config section."""

    net_arch: tuple[int, ...]
    learning_rate: float
    batch_size: int
    epochs: int
    patience: int
    validation_fraction: float
    seed: int


def policy_inputs(obs: dict[str, np.ndarray]) -> np.ndarray:
    """The cloned policy's input, (..., obs_dim + goal_dim), from an observation dict."""
    return np.concatenate([np.asarray(obs[key], dtype=np.float32) for key in INPUT_KEYS], axis=-1)


def _split(episodes: int, fraction: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Episode indices for training and validation: whole episodes, so the held-out steps are unseen.

    ``round(episodes * fraction)`` episodes are held out; where that is none (1 or 2 episodes at the
    default 0.2), none is: the fit then trains on every episode for a fixed number of epochs
    (:func:`fit_bc`). Steps of one episode are too alike to validate each other.
    """
    if episodes < 1:
        raise UserError("behaviour cloning needs at least 1 demonstration episode; raise [demos] episodes")
    held_out = min(round(episodes * fraction), episodes - 1)
    order = rng.permutation(episodes)
    return np.sort(order[held_out:]), np.sort(order[:held_out])


def _network(inputs: int, net_arch: tuple[int, ...], outputs: int) -> torch.nn.Sequential:
    layers: list[torch.nn.Module] = []
    for width in net_arch:
        layers += [torch.nn.Linear(inputs, width), torch.nn.ReLU()]
        inputs = width
    return torch.nn.Sequential(*layers, torch.nn.Linear(inputs, outputs), torch.nn.Tanh())


def _policy_arrays(net: torch.nn.Sequential, mean: np.ndarray, scale: np.ndarray) -> dict[str, np.ndarray]:
    """The fitted policy as arrays: the inputs' mean and scale, then each layer's weight and bias."""
    arrays = {"input_mean": mean, "input_scale": scale}
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    for i, layer in enumerate(linears):
        arrays[f"weight_{i}"] = layer.weight.detach().numpy().copy()
        arrays[f"bias_{i}"] = layer.bias.detach().numpy().copy()
    return arrays


Batch = tuple[torch.Tensor, torch.Tensor]


def _fit(
    net: torch.nn.Sequential, train: Batch, val: Batch | None, settings: BCSettings
) -> tuple[int, int, float]:
    """Adam on the mean squared error of ``train``; with ``val``, stop ``patience`` epochs after the best
    validation loss and keep that epoch's weights, else run every epoch and keep the last. Returns the
    epochs run, the kept epoch and its validation loss (NaN without ``val``)."""
    (xt, yt), optimiser = train, torch.optim.Adam(net.parameters(), lr=settings.learning_rate)
    best_loss, best_epoch, best_state = float("inf"), 0, copy.deepcopy(net.state_dict())
    epoch = 0
    for epoch in range(1, settings.epochs + 1):
        net.train()
        for batch in torch.randperm(len(xt)).split(settings.batch_size):
            optimiser.zero_grad()
            loss = torch.nn.functional.mse_loss(net(xt[batch]), yt[batch])
            loss.backward()
            optimiser.step()
        net.eval()
        if val is None:
            best_loss, best_epoch = float("nan"), epoch
            continue
        with torch.no_grad():
            val_loss = float(torch.nn.functional.mse_loss(net(val[0]), val[1]))
        if val_loss < best_loss:
            best_loss, best_epoch, best_state = val_loss, epoch, copy.deepcopy(net.state_dict())
        elif epoch - best_epoch >= settings.patience:
            break
    if val is not None:
        net.load_state_dict(best_state)
    return epoch, best_epoch, best_loss


def fit_bc(demos: Episodes, settings: BCSettings) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Fit the MLP on the demonstrations' (input, action) pairs; stop once the validation loss has not
    improved for ``patience`` epochs, keeping the best epoch's weights. With too few episodes to hold one
    out (:func:`_split`), train for ``epochs`` epochs and keep the last weights.

    Returns the policy's arrays (inputs' mean and scale, then each layer's weight and bias) and the
    training record: epochs run, the best epoch, its losses, transitions used and wall seconds.
    """
    start = time.perf_counter()
    rng = np.random.default_rng(settings.seed)
    torch.manual_seed(settings.seed)
    train_eps, val_eps = _split(len(demos), settings.validation_fraction, rng)
    validate = len(val_eps) > 0  # else the epoch budget is the rule and the last weights are kept
    observations = {key: getattr(demos, key)[:, :-1] for key in INPUT_KEYS}  # s_0 .. s_{T-1}
    inputs, actions = policy_inputs(observations), demos.action.astype(np.float32)
    x_train, y_train = inputs[train_eps].reshape(-1, inputs.shape[-1]), actions[train_eps].reshape(-1, 3)
    x_val, y_val = inputs[val_eps].reshape(-1, inputs.shape[-1]), actions[val_eps].reshape(-1, 3)
    mean = x_train.mean(axis=0)
    scale = np.maximum(x_train.std(axis=0), 1e-6)  # the goal's z is constant on some tasks
    xt, yt = torch.as_tensor((x_train - mean) / scale), torch.as_tensor(np.clip(y_train, -1, 1))
    xv, yv = torch.as_tensor((x_val - mean) / scale), torch.as_tensor(np.clip(y_val, -1, 1))
    net = _network(xt.shape[1], settings.net_arch, yt.shape[1])
    epoch, best_epoch, best_loss = _fit(net, (xt, yt), (xv, yv) if validate else None, settings)
    with torch.no_grad():
        train_loss = float(torch.nn.functional.mse_loss(net(xt), yt))
    if not np.isfinite(best_loss if validate else train_loss):
        raise UserError("behaviour cloning diverged (non-finite loss); lower [bc] learning_rate")
    arrays = _policy_arrays(net, mean, scale)
    record = {
        "epochs": epoch,
        "best_epoch": best_epoch,
        "train_loss": train_loss,
        "val_loss": best_loss if validate else None,  # None: nothing held out, fixed epochs
        "train_transitions": len(xt),
        "val_transitions": len(xv),
        "train_episodes": len(train_eps),
        "val_episodes": len(val_eps),
        "wall_s": round(time.perf_counter() - start, 3),
    }
    return arrays, record


class ClonedPolicy:
    """The fitted MLP acting in numpy: ReLU hidden layers, tanh actions in [-1, 1]."""

    def __init__(self, arrays: dict[str, np.ndarray]) -> None:
        self.mean, self.scale = arrays["input_mean"], arrays["input_scale"]
        layers = sum(1 for key in arrays if key.startswith("weight_"))
        self.layers = [(arrays[f"weight_{i}"], arrays[f"bias_{i}"]) for i in range(layers)]

    @classmethod
    def load(cls, path: Path) -> "ClonedPolicy":
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {key: data[key] for key in data.files}
            return cls(arrays)
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise UserError(f"cloned policy {path} cannot be read ({exc}); rerun `irl bc --force`") from None

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        h = (policy_inputs(obs) - self.mean) / self.scale
        for i, (weight, bias) in enumerate(self.layers):
            h = h @ weight.T + bias
            h = np.maximum(h, 0.0) if i < len(self.layers) - 1 else np.tanh(h)
        return h.astype(np.float32)
