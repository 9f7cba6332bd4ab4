"""The LMPC policy network and its safe file format.

Network
-------
:class:`PolicyNetwork` is the actor of an SB3-style actor-critic: ``policy_net`` (Linear +
activation per hidden layer, 2 x 64 tanh like the authors) followed by a linear
``action_net`` giving the Gaussian's mean. Inference is deterministic (the mean), through a
:class:`PolicyHandle`:

    a = action_scale * action_net(policy_net(clip((obs - obs_mean) / obs_std, +-obs_clip)))

(normalisation and the clip only if the metadata sets them; they reproduce SB3's
``VecNormalize``). The handle evaluates in float64 numpy by default (``backend="numpy"``,
several times faster than torch for a network this small: docs/tuning.md) or in torch
under ``no_grad``.

File format
-----------
``torch.save`` of a plain dict, read back with ``torch.load(..., weights_only=True)`` (which
refuses arbitrary pickled objects):

    {"format": "dart_drake.policy", "version": 1,
     "metadata": <JSON string>, "state_dict": {name: float32 CPU tensor}}

Metadata (a JSON object): ``obs_dim``, ``act_dim``, ``hidden_sizes`` (list of int),
``activation`` ("tanh" | "relu"), ``parameter_names`` (the psi names the actions adapt, one
per action), ``obs_mean`` / ``obs_std`` (lists of obs_dim, or null), ``obs_clip`` (float or
null), ``action_scale`` (float or list of act_dim), and optionally ``observation`` (the
layout the policy was trained with, checked by the adapter), ``info`` (anything JSON) and
``provenance`` (a JSON object: how the policy was made, the recipe `dart-drake train`
records, `dart_drake.rl.provenance`; files written before it existed have none, which reads
as None).
"""

import json
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch
from torch import nn

FORMAT = "dart_drake.policy"
VERSION = 1
ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}
BACKENDS = ("numpy", "torch")


class PolicyError(ValueError):
    """A policy file or network that cannot be used (the message names the file)."""


def default_policy_path() -> Path:
    """The shipped policy, ``assets/policies/lmpc_policy.pt`` (`DEFAULT_POLICY_URL`, the
    default of ``PpoAdapterConfig.policy``)."""
    from dart_drake.parser import DEFAULT_POLICY_URL, resolve_package_url
    return resolve_package_url(DEFAULT_POLICY_URL)


class PolicyNetwork(nn.Module):
    """Deterministic actor MLP: obs (obs_dim) -> mean action (act_dim).

    Layer names follow SB3's ``ActorCriticPolicy`` (``mlp_extractor.policy_net`` and
    ``action_net``) so its weights copy over one to one.

    Args:
        obs_dim: Observation size.
        act_dim: Action size.
        hidden_sizes: Width of each hidden layer.
        activation: "tanh" or "relu".
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes=(64, 64),
                 activation: str = "tanh"):
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {tuple(ACTIVATIONS)}, got {activation!r}")
        sizes = [int(obs_dim), *[int(h) for h in hidden_sizes]]
        if int(act_dim) < 1 or any(s < 1 for s in sizes):
            raise ValueError(f"dimensions must be >= 1, got obs_dim {obs_dim}, act_dim {act_dim}, "
                             f"hidden_sizes {list(hidden_sizes)}")
        layers = []
        for n_in, n_out in zip(sizes[:-1], sizes[1:]):
            layers += [nn.Linear(n_in, n_out), ACTIVATIONS[activation]()]
        self.policy_net = nn.Sequential(*layers)
        self.action_net = nn.Linear(sizes[-1], int(act_dim))
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.hidden_sizes = [int(h) for h in hidden_sizes]
        self.activation = activation

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.action_net(self.policy_net(obs))

    def architecture(self) -> dict:
        """The metadata entries that describe this network."""
        return {"obs_dim": self.obs_dim, "act_dim": self.act_dim,
                "hidden_sizes": list(self.hidden_sizes), "activation": self.activation}


def _fail(where, message):
    raise PolicyError(f"policy {where}: {message}")


def _int(meta, key, where) -> int:
    value = meta.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        _fail(where, f"metadata {key!r} must be an integer >= 1, got {value!r}")
    return value


def _float_list(value, size, key, where, positive=False):
    arr = np.asarray(value, dtype=float) if isinstance(value, (list, tuple)) else None
    if arr is None or arr.shape != (size,) or not np.all(np.isfinite(arr)):
        _fail(where, f"metadata {key!r} must be a list of {size} finite numbers, got {value!r}")
    if positive and not np.all(arr > 0):
        _fail(where, f"metadata {key!r} must be > 0, got {value!r}")
    return arr


def validate_metadata(metadata: Mapping, where="metadata") -> dict:
    """Checks ``metadata`` and returns a normalised, JSON-able copy (defaults filled in).

    Raises:
        PolicyError: naming ``where`` and the offending entry.
    """
    if not isinstance(metadata, Mapping):
        _fail(where, f"metadata must be a JSON object, got {type(metadata).__name__}")
    meta = dict(metadata)
    obs_dim, act_dim = _int(meta, "obs_dim", where), _int(meta, "act_dim", where)
    hidden = meta.setdefault("hidden_sizes", [64, 64])
    if (not isinstance(hidden, list) or
            not all(isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in hidden)):
        _fail(where, f"metadata 'hidden_sizes' must be a list of integers >= 1, got {hidden!r}")
    if meta.setdefault("activation", "tanh") not in ACTIVATIONS:
        _fail(where, f"metadata 'activation' must be one of {tuple(ACTIVATIONS)}, "
                     f"got {meta['activation']!r}")
    names = meta.get("parameter_names")
    if (not isinstance(names, list) or len(names) != act_dim or
            not all(isinstance(n, str) for n in names)):
        _fail(where, f"metadata 'parameter_names' must be a list of act_dim = {act_dim} "
                     f"strings, got {names!r}")
    mean, std = meta.setdefault("obs_mean", None), meta.setdefault("obs_std", None)
    if (mean is None) != (std is None):
        _fail(where, "metadata 'obs_mean' and 'obs_std' must both be set or both be null")
    if mean is not None:
        _float_list(mean, obs_dim, "obs_mean", where)
        _float_list(std, obs_dim, "obs_std", where, positive=True)
    clip = meta.setdefault("obs_clip", None)
    if clip is not None and (isinstance(clip, bool) or not isinstance(clip, (int, float)) or
                             not math.isfinite(clip) or clip <= 0):
        _fail(where, f"metadata 'obs_clip' must be a number > 0 or null, got {clip!r}")
    provenance = meta.get("provenance")
    if provenance is not None and not isinstance(provenance, Mapping):
        _fail(where, f"metadata 'provenance' must be a JSON object or absent, got "
                     f"{type(provenance).__name__}")
    scale = meta.setdefault("action_scale", 1.0)
    if isinstance(scale, list):
        _float_list(scale, act_dim, "action_scale", where, positive=True)
    elif (isinstance(scale, bool) or not isinstance(scale, (int, float)) or
          not math.isfinite(scale) or scale <= 0):
        _fail(where, f"metadata 'action_scale' must be a number > 0 or a list of {act_dim}, "
                     f"got {scale!r}")
    try:
        return json.loads(json.dumps(meta, allow_nan=False))
    except (TypeError, ValueError) as e:
        _fail(where, f"metadata is not JSON-serialisable: {e}")


class PolicyHandle:
    """A loaded policy: ``handle(obs) -> action``, deterministic (the Gaussian's mean).

    Args:
        network: The actor (its weights are copied; later changes to it are not seen).
        metadata: See the module docstring; ``obs_dim``, ``act_dim``, ``hidden_sizes`` and
            ``activation`` are taken from ``network`` when missing and must agree with it.
        path: The file it came from, if any (used in error messages).
        backend: "numpy" (float64 matmuls) or "torch" (float32, ``torch.no_grad``).

    Raises:
        PolicyError: for invalid metadata or non-finite weights.
    """

    def __init__(self, network: PolicyNetwork, metadata: Mapping, path=None,
                 backend: str = "numpy"):
        self.path = None if path is None else Path(path)
        where = f"file {self.path}" if self.path else "metadata"
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        meta = dict(metadata)
        for key, value in network.architecture().items():
            if meta.setdefault(key, value) != value:
                _fail(where, f"metadata {key!r} = {meta[key]!r} but the network has {value!r}")
        self._metadata = validate_metadata(meta, where)
        self._network = PolicyNetwork(**network.architecture())
        self._network.load_state_dict(network.state_dict())
        self._network.eval()
        self.backend = backend
        linears = [m for m in self._network.policy_net if isinstance(m, nn.Linear)]
        linears.append(self._network.action_net)
        self._layers = [(m.weight.detach().double().numpy().copy(),
                         m.bias.detach().double().numpy().copy()) for m in linears]
        if not all(np.all(np.isfinite(W)) and np.all(np.isfinite(b)) for W, b in self._layers):
            _fail(where, "the network has non-finite weights")
        self._hidden_fn = np.tanh if self._metadata["activation"] == "tanh" else (
            lambda z: np.maximum(z, 0.0))
        m = self._metadata
        self._mean = None if m["obs_mean"] is None else np.array(m["obs_mean"], dtype=float)
        self._std = None if m["obs_std"] is None else np.array(m["obs_std"], dtype=float)
        self._clip = m["obs_clip"]
        self._scale = np.broadcast_to(np.asarray(m["action_scale"], dtype=float),
                                      (m["act_dim"],)).copy()

    @property
    def obs_dim(self) -> int:
        return self._metadata["obs_dim"]

    @property
    def act_dim(self) -> int:
        return self._metadata["act_dim"]

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(self._metadata["parameter_names"])

    @property
    def metadata(self) -> dict:
        """A copy of the (validated) metadata."""
        return json.loads(json.dumps(self._metadata))

    @property
    def provenance(self) -> dict | None:
        """How the policy was made (the training recipe, a copy), or None for a file
        written before policies recorded it."""
        recipe = self._metadata.get("provenance")
        return None if recipe is None else json.loads(json.dumps(recipe))

    @property
    def network(self) -> PolicyNetwork:
        """The handle's own copy of the actor network (do not modify)."""
        return self._network

    def describe(self) -> str:
        """``file <path>`` or ``<in-memory policy>``, for error messages."""
        return f"file {self.path}" if self.path else "<in-memory policy>"

    def _normalize(self, obs: np.ndarray) -> np.ndarray:
        if self._mean is not None:
            obs = (obs - self._mean) / self._std
        if self._clip is not None:
            obs = np.clip(obs, -self._clip, self._clip)
        return obs

    def __call__(self, obs) -> np.ndarray:
        """The deterministic action (act_dim,) for one observation (obs_dim,).

        Raises:
            ValueError: if ``obs`` does not hold obs_dim entries.
        """
        obs = np.asarray(obs, dtype=float).reshape(-1)
        if obs.size != self.obs_dim:
            raise ValueError(f"policy {self.describe()}: observation must have {self.obs_dim} "
                             f"entries, got {obs.size}")
        x = self._normalize(obs)
        if self.backend == "torch":
            with torch.no_grad():
                out = self._network(torch.as_tensor(x, dtype=torch.float32)).double().numpy()
            return self._scale * out
        for W, b in self._layers[:-1]:
            x = self._hidden_fn(W @ x + b)
        W, b = self._layers[-1]
        return self._scale * (W @ x + b)


# ---- files --------------------------------------------------------------------------------
def save_policy(path, network: "PolicyNetwork | PolicyHandle", metadata: Mapping | None = None
                ) -> Path:
    """Writes ``network`` and ``metadata`` in the safe format (see the module docstring).

    Args:
        path: Destination file (parent directories are created).
        network: A :class:`PolicyNetwork`, or a :class:`PolicyHandle` (its metadata is used
            when ``metadata`` is None).
        metadata: See the module docstring; architecture entries are filled in.

    Returns:
        The path written.

    Raises:
        PolicyError: for invalid metadata.
    """
    path = Path(path)
    if isinstance(network, PolicyHandle):
        metadata = network.metadata if metadata is None else metadata
        network = network.network
    handle = PolicyHandle(network, metadata or {}, path=path)  # validates
    state = {k: v.detach().to("cpu", torch.float32).contiguous().clone()
             for k, v in handle.network.state_dict().items()}
    payload = {"format": FORMAT, "version": VERSION,
               "metadata": json.dumps(handle.metadata, allow_nan=False), "state_dict": state}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)
    return path


def load_policy(path=None, backend: str = "numpy") -> PolicyHandle:
    """Reads a policy file written by :func:`save_policy`.

    Args:
        path: The file; None for the shipped ``assets/policies/lmpc_policy.pt``. A
            :class:`PolicyHandle` is returned as is.
        backend: See :class:`PolicyHandle`.

    Raises:
        PolicyError: if the file is missing, unreadable, not a policy file (including any
            pickled object other than plain tensors and containers), or its weights do not
            match its metadata. The message names the file.
    """
    if isinstance(path, PolicyHandle):
        return path
    shipped = path is None
    path = default_policy_path() if shipped else Path(path)
    where = f"file {path}"
    if not path.is_file():
        hint = (" (no policy is shipped yet: train one and save it there, or pass a policy "
                "file)") if shipped else ""
        _fail(where, f"not found{hint}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any unpickling failure means "not usable".
        _fail(where, f"cannot be read as a safe (weights-only) torch file: "
                     f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}")
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        _fail(where, f"not a {FORMAT} file (expected a dict with format {FORMAT!r})")
    if payload.get("version") != VERSION:
        _fail(where, f"unsupported version {payload.get('version')!r} (expected {VERSION})")
    try:
        metadata = json.loads(payload["metadata"])
    except (KeyError, TypeError, ValueError) as e:
        _fail(where, f"missing or invalid JSON metadata ({e})")
    metadata = validate_metadata(metadata, where)
    state = payload.get("state_dict")
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        _fail(where, "missing 'state_dict' of tensors")
    network = PolicyNetwork(metadata["obs_dim"], metadata["act_dim"],
                            metadata["hidden_sizes"], metadata["activation"])
    expected = {k: tuple(v.shape) for k, v in network.state_dict().items()}
    found = {k: tuple(v.shape) for k, v in state.items()}
    if set(expected) != set(found):
        _fail(where, f"weights {sorted(found)} do not match the architecture in its metadata "
                     f"(expected {sorted(expected)})")
    for key, shape in expected.items():
        if found[key] != shape:
            arch = {k: metadata[k] for k in ("obs_dim", "act_dim", "hidden_sizes")}
            _fail(where, f"weight {key!r} has shape {found[key]} but the metadata {arch} "
                         f"needs {shape}")
    network.load_state_dict({k: v.to(torch.float32) for k, v in state.items()})
    return PolicyHandle(network, metadata, path=path, backend=backend)


# ---- comparison ---------------------------------------------------------------------------
def compare_policies(a, b, samples: int = 200, seed: int = 0, bound: float = 3.0) -> dict:
    """How far two policies' actions lie apart: is a retrained policy the shipped one?

    Both actors act on the same ``samples`` observations drawn uniformly from
    [-bound, bound]^obs_dim (raw observations: each policy normalises its own way). Returns
    ``weights_identical`` (every tensor and the metadata's normalisation equal, bit for bit),
    ``max_action_difference`` and ``median_action_difference`` (over the samples, of the
    largest absolute difference between the two action vectors).

    Args:
        a, b: policy files or :class:`PolicyHandle` s (numpy backend is used).

    Raises:
        PolicyError: a file that cannot be read, or policies whose observation or action
            sizes or adapted parameters differ (their actions are not comparable).
        ValueError: samples < 1 or bound not positive and finite.
    """
    if int(samples) < 1:
        raise ValueError(f"samples must be >= 1, got {samples}")
    if not (math.isfinite(bound) and bound > 0):
        raise ValueError(f"bound must be positive and finite, got {bound}")
    a, b = load_policy(a), load_policy(b)
    for key in ("obs_dim", "act_dim", "parameter_names"):
        if a.metadata[key] != b.metadata[key]:
            raise PolicyError(f"policies {a.describe()} and {b.describe()} differ in {key}: "
                              f"{a.metadata[key]!r} against {b.metadata[key]!r}")
    sa, sb = a.network.state_dict(), b.network.state_dict()
    identical = sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa) and all(
        a.metadata[k] == b.metadata[k] for k in ("obs_mean", "obs_std", "obs_clip",
                                                 "action_scale", "activation"))
    obs = np.random.default_rng(seed).uniform(-bound, bound, size=(int(samples), a.obs_dim))
    gaps = np.array([np.max(np.abs(a(o) - b(o))) for o in obs])
    return {"weights_identical": bool(identical),
            "max_action_difference": float(gaps.max()),
            "median_action_difference": float(np.median(gaps)),
            "samples": int(samples), "seed": int(seed), "bound": float(bound)}
