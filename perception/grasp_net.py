"""GR-ConvNetv2 (GenerativeResnet) grasp network: architecture, safe checkpoint loading and fast CPU inference.

The module layout and parameter names match the original robotic-grasping code
(``inference/models/grconvnet3.py``) so that its checkpoints load as they are:
``../shared/models/README.md`` has the layer table. Two checkpoint formats are
read:

- a plain ``state_dict`` (``torch.load(weights_only=True)``), optionally wrapped
  in a dict under ``"state_dict"`` or ``"model_state_dict"``;
- the original whole pickled module (``torch.save(net)``), through a restricted
  unpickler: every class it names becomes an inert stub, only tensor
  rebuilders and plain containers are real, and any attempt to *call* a
  non-allowlisted global (how a malicious pickle executes code) is refused.

The network's angle channels use the original code's convention (angle
counter-clockwise in the image, y up); :mod:`perception.postprocess` converts
to the project's convention (from +u towards +v). Train with
:func:`perception.postprocess.net_targets` to stay compatible with the
reference checkpoint.
"""
from __future__ import annotations

import _compat_pickle
import json
import os
import pickle
import types
import zipfile
from collections import OrderedDict
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from hardware.types import RGBDFrame
from perception.errors import PerceptionError, PerceptionReason
from perception.folding import fold_batchnorm
from perception.postprocess import PostprocessParams, maps_to_camera, postprocess_net_output
from perception.preprocess import NET_INPUT_SIZE, CropTransform, preprocess, table_pixels_per_metre
from perception.training.devices import on_cpu
from perception.types import GraspMaps

DEFAULT_WEIGHTS = Path(__file__).resolve().parent / "weights" / "grasp_net.pt"
INPUT_CHANNELS = 4  # depth, R, G, B
MAX_DEFAULT_THREADS = 4  # beyond 4 threads a 224x224 ch16 forward pass gains nothing on CPU
MIN_CROP_PX = 56  # a camera far above the table: upsampling a smaller crop by more than 4x shows only blur


class ResidualBlock(nn.Module):
    """Two 3x3 conv + BN layers with an identity skip; no ReLU after the sum (as the original)."""

    def __init__(self, channels: int):
        super().__init__()
        self.conv1 = nn.Conv2d(channels, channels, kernel_size=3, padding=1)
        self.bn1 = nn.BatchNorm2d(channels)
        self.conv2 = nn.Conv2d(channels, channels, kernel_size=3, padding=1)
        self.bn2 = nn.BatchNorm2d(channels)

    def forward(self, x_in: torch.Tensor) -> torch.Tensor:
        x = F.relu(self.bn1(self.conv1(x_in)))
        x = self.bn2(self.conv2(x))
        return x + x_in


class GenerativeResnet(nn.Module):
    """GR-ConvNet v2 for 224x224 inputs; outputs (quality, cos 2a, sin 2a, width) maps of 1x224x224 each.

    ``channel_size`` c sets the widths c, 2c, 4c; ``dropout_prob`` is applied
    before each head in training only (the reference checkpoint used 0.1).
    """

    def __init__(self, input_channels: int = INPUT_CHANNELS, channel_size: int = 16, dropout_prob: float = 0.1):
        super().__init__()
        c = channel_size
        self.channel_size = c
        self.conv1 = nn.Conv2d(input_channels, c, kernel_size=9, stride=1, padding=4)
        self.bn1 = nn.BatchNorm2d(c)
        self.conv2 = nn.Conv2d(c, 2 * c, kernel_size=4, stride=2, padding=1)
        self.bn2 = nn.BatchNorm2d(2 * c)
        self.conv3 = nn.Conv2d(2 * c, 4 * c, kernel_size=4, stride=2, padding=1)
        self.bn3 = nn.BatchNorm2d(4 * c)
        self.res1 = ResidualBlock(4 * c)
        self.res2 = ResidualBlock(4 * c)
        self.res3 = ResidualBlock(4 * c)
        self.res4 = ResidualBlock(4 * c)
        self.res5 = ResidualBlock(4 * c)
        # 56 -> 113 -> 225 -> 225; the 2x2 unpadded heads bring it back to 224.
        self.conv4 = nn.ConvTranspose2d(4 * c, 2 * c, kernel_size=4, stride=2, padding=1, output_padding=1)
        self.bn4 = nn.BatchNorm2d(2 * c)
        self.conv5 = nn.ConvTranspose2d(2 * c, c, kernel_size=4, stride=2, padding=2, output_padding=1)
        self.bn5 = nn.BatchNorm2d(c)
        self.conv6 = nn.ConvTranspose2d(c, c, kernel_size=9, stride=1, padding=4)
        self.pos_output = nn.Conv2d(c, 1, kernel_size=2)
        self.cos_output = nn.Conv2d(c, 1, kernel_size=2)
        self.sin_output = nn.Conv2d(c, 1, kernel_size=2)
        self.width_output = nn.Conv2d(c, 1, kernel_size=2)
        self.dropout = nn.Dropout(p=dropout_prob)
        for m in self.modules():
            if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
                nn.init.xavier_uniform_(m.weight, gain=1)

    def forward(self, x_in: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        x = F.relu(self.bn1(self.conv1(x_in)))
        x = F.relu(self.bn2(self.conv2(x)))
        x = F.relu(self.bn3(self.conv3(x)))
        x = self.res5(self.res4(self.res3(self.res2(self.res1(x)))))
        x = F.relu(self.bn4(self.conv4(x)))
        x = F.relu(self.bn5(self.conv5(x)))
        x = self.dropout(self.conv6(x))
        return self.pos_output(x), self.cos_output(x), self.sin_output(x), self.width_output(x)


# ----------------------------------------------------------------------------------------------
# Checkpoint reading


class UnsafeCheckpoint(pickle.UnpicklingError):
    """The pickle tried to call something that is not a tensor rebuilder or a plain container."""


class _StubMeta(type):
    def __call__(cls, *args, **kwargs):
        # Calling a global (REDUCE / INST / OBJ opcodes) is how a pickle runs code; only the
        # allowlisted rebuilders may be called. Creating an instance with NEWOBJ does not come here.
        raise UnsafeCheckpoint(f"the pickle calls {cls.__module__}.{cls.__qualname__}, which is not allowed")


class _Stub(metaclass=_StubMeta):
    """Inert stand-in for a class named in a pickle: it records its state and runs nothing."""

    def __new__(cls, *args, **kwargs):
        return object.__new__(cls)

    def __setstate__(self, state):
        if isinstance(state, tuple) and len(state) == 2:  # (dict state, slot state)
            state = {**(state[0] or {}), **(state[1] or {})}
        if isinstance(state, dict):
            self.__dict__.update(state)
        else:
            self.__dict__["_state"] = state


def _allowed_globals() -> dict[tuple[str, str], object]:
    allowed: dict[tuple[str, str], object] = {
        ("collections", "OrderedDict"): OrderedDict,
        ("builtins", "set"): set,
        ("builtins", "frozenset"): frozenset,
        ("torch._utils", "_rebuild_tensor_v2"): torch._utils._rebuild_tensor_v2,
        ("torch._utils", "_rebuild_parameter"): torch._utils._rebuild_parameter,
    }
    if hasattr(torch._utils, "_rebuild_parameter_with_state"):
        allowed[("torch._utils", "_rebuild_parameter_with_state")] = torch._utils._rebuild_parameter_with_state
    if hasattr(torch._utils, "_rebuild_tensor"):
        allowed[("torch._utils", "_rebuild_tensor")] = torch._utils._rebuild_tensor
    return allowed


_ALLOWED = _allowed_globals()
_STUBS: dict[tuple[str, str], type] = {}


def _stub_class(module: str, name: str) -> type:
    key = (module, name)
    if key not in _STUBS:
        _STUBS[key] = _StubMeta(name, (_Stub,), {"__module__": module, "__qualname__": name})
    return _STUBS[key]


class _RestrictedUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        # Protocol 2 pickles use Python 2 names (__builtin__.set); the mapping only renames those.
        module, name = _compat_pickle.NAME_MAPPING.get((module, name), (module, name))
        module = _compat_pickle.IMPORT_MAPPING.get(module, module)
        if (module, name) in _ALLOWED:
            return _ALLOWED[(module, name)]
        return _stub_class(module, name)


def _restricted_load(file, **kwargs):
    return _RestrictedUnpickler(file, **kwargs).load()


# torch.load accepts a "pickle module": this one resolves every global through _RestrictedUnpickler.
_restricted_pickle = types.ModuleType("restricted_pickle")
_restricted_pickle.Unpickler = _RestrictedUnpickler
_restricted_pickle.load = _restricted_load
_restricted_pickle.__name__ = "restricted_pickle"


def _module_state(obj, prefix: str, out: dict[str, torch.Tensor]) -> None:
    """Collect the parameters and persistent buffers of a stubbed nn.Module tree, like state_dict()."""
    state = obj.__dict__
    skipped = state.get("_non_persistent_buffers_set") or set()
    for group in ("_parameters", "_buffers"):
        for name, value in (state.get(group) or {}).items():
            if isinstance(value, torch.Tensor) and name not in skipped:
                out[prefix + name] = value.detach()
    for name, child in (state.get("_modules") or {}).items():
        if child is not None:
            _module_state(child, f"{prefix}{name}.", out)


def _tensors_of(obj) -> dict[str, torch.Tensor] | None:
    """The state dict inside an unpickled checkpoint object, or None when it holds none."""
    if isinstance(obj, _Stub) and "_modules" in obj.__dict__:
        out: dict[str, torch.Tensor] = {}
        _module_state(obj, "", out)
        return out
    if isinstance(obj, dict):
        if obj and all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in obj.items()):
            return dict(obj)
        for key in ("state_dict", "model_state_dict", "model", "net"):
            if key in obj:
                found = _tensors_of(obj[key])
                if found:
                    return found
    return None


def _is_torchscript(path: Path) -> bool:
    if not zipfile.is_zipfile(path):
        return False
    with zipfile.ZipFile(path) as archive:
        return any(n.endswith("constants.pkl") or "/code/" in n for n in archive.namelist())


def read_checkpoint(path: str | os.PathLike) -> dict[str, torch.Tensor]:
    """The tensors of a GR-ConvNet checkpoint file (state_dict or original pickled module), on the CPU.

    Raises PerceptionError: ``missing_weights`` (no file), ``unsafe_checkpoint``
    (the pickle tries to run code), ``bad_weights`` (not a checkpoint / no tensors).
    """
    path = Path(path)
    if not path.is_file():
        raise PerceptionError(PerceptionReason.MISSING_WEIGHTS, f"grasp network weights {path} do not exist: pass --weights FILE")
    if _is_torchscript(path):
        raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"{path} is a TorchScript archive, not a GR-ConvNet checkpoint: "
                                             "save the model's state_dict() instead")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # noqa: BLE001 - any failure here means "not a plain state dict"; try the pickled module
        obj = None
    if obj is None:
        try:
            obj = torch.load(path, map_location="cpu", weights_only=False, pickle_module=_restricted_pickle)
        except UnsafeCheckpoint as exc:
            raise PerceptionError(PerceptionReason.UNSAFE_CHECKPOINT, f"{path} refused: {exc}; only state dicts and "
                                                       "pickled GR-ConvNet modules are read") from None
        except Exception as exc:  # noqa: BLE001 - corrupt or foreign files fail in many ways
            raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"{path} is not a PyTorch checkpoint ({type(exc).__name__}: "
                                                 f"{str(exc).splitlines()[0][:120] if str(exc) else ''}); "
                                                 "pass a GR-ConvNet state_dict file") from None
    tensors = _tensors_of(obj)
    if not tensors:
        raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"{path} holds no model tensors ({type(obj).__name__}); "
                              "pass a GR-ConvNet state_dict or pickled module")
    return {k: v.float() if v.is_floating_point() else v for k, v in tensors.items()}


def training_scale_of(weights: Path) -> float | None:
    """input.pixels_per_metre of the metadata next to ``weights`` (None when there is none or it says none)."""
    metadata = weights.with_suffix(".json")
    if not metadata.is_file():
        return None
    try:
        value = json.loads(metadata.read_text()).get("input", {}).get("pixels_per_metre")
    except (OSError, ValueError, AttributeError) as exc:
        raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"{metadata}: cannot read the weights' metadata ({exc}): "
                                                                "fix or delete it") from None
    return None if value is None else float(value)


def network_from_state_dict(state: dict[str, torch.Tensor], source: str = "state dict") -> GenerativeResnet:
    """A GenerativeResnet in eval mode with ``state`` loaded; its channel size is read from conv1.

    Raises PerceptionError(PerceptionReason.BAD_WEIGHTS) naming ``source`` for any other architecture or shape.
    """
    first = state.get("conv1.weight")
    if first is None or first.ndim != 4:
        keys = ", ".join(list(state)[:4])
        raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"{source} is not a GR-ConvNet (GenerativeResnet) checkpoint: "
                                             f"no conv1.weight (keys start {keys})")
    channel_size, in_channels = int(first.shape[0]), int(first.shape[1])
    if in_channels != INPUT_CHANNELS:
        raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"{source} takes {in_channels} input channels; the project feeds "
                                             f"{INPUT_CHANNELS} (depth, R, G, B): train an RGB-D network")
    model = GenerativeResnet(INPUT_CHANNELS, channel_size)
    expected = model.state_dict()
    missing = [k for k in expected if k not in state]
    unexpected = [k for k in state if k not in expected]
    wrong = [f"{k} {tuple(state[k].shape)} != {tuple(v.shape)}" for k, v in expected.items()
             if k in state and tuple(state[k].shape) != tuple(v.shape)]
    if missing or unexpected or wrong:
        details = "; ".join(filter(None, [
            f"missing {', '.join(missing[:3])}" if missing else "",
            f"unexpected {', '.join(unexpected[:3])}" if unexpected else "",
            f"shape {', '.join(wrong[:2])}" if wrong else "",
        ]))
        raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"{source} does not match GR-ConvNet channel size {channel_size}: {details}")
    model.load_state_dict(state, strict=True)
    return model.eval()


def _available_cpus() -> int:
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def configure_threads(num_threads: int | None = None) -> int:
    """Set torch's intra-op threads: exactly ``num_threads`` if given, else cap at min(4, CPUs).

    Without an explicit count the thread number is only ever lowered, so a
    caller (or test) that already chose fewer threads keeps its choice.
    """
    if num_threads is not None:
        torch.set_num_threads(max(1, int(num_threads)))
    else:
        cap = min(MAX_DEFAULT_THREADS, _available_cpus())
        if torch.get_num_threads() > cap:
            torch.set_num_threads(cap)
    return torch.get_num_threads()


class GraspNetwork:
    """Frame in, grasp maps out: pre-processing, a folded channels-last GR-ConvNet, post-processing."""

    def __init__(self, model: GenerativeResnet, source: str, *, fold: bool = True, channels_last: bool = True,
                 postprocess: PostprocessParams = PostprocessParams(), pixels_per_metre: float | None = None):
        """``pixels_per_metre``: the table's pixel scale in the images the network was trained on; a frame of
        another scale is seen through a crop resized to it. None (weights that do not say, such as the Cornell
        reference): a fixed 224 px crop."""
        model = model.eval()
        self.channel_size = model.channel_size
        self.source = source
        self.folded = fold
        self.channels_last = channels_last
        self.postprocess_params = postprocess
        self.pixels_per_metre = pixels_per_metre
        self.model = fold_batchnorm(model) if fold else model
        if channels_last:
            self.model = self.model.to(memory_format=torch.channels_last)
        for p in self.model.parameters():
            p.requires_grad_(False)

    @classmethod
    def load(cls, path: str | os.PathLike | None = None, *, num_threads: int | None = None, fold: bool = True,
             channels_last: bool = True, postprocess: PostprocessParams = PostprocessParams()) -> "GraspNetwork":
        """Load a checkpoint (None = the shipped perception/weights/grasp_net.pt).

        The training scale comes from the metadata beside it (``grasp_net.json``: input.pixels_per_metre).
        """
        if path is None:
            if not DEFAULT_WEIGHTS.is_file():
                raise PerceptionError(PerceptionReason.MISSING_WEIGHTS, f"no shipped grasp network weights at {DEFAULT_WEIGHTS}: "
                                                         "pass --weights FILE or train them with `executive train-grasp-net`")
            path = DEFAULT_WEIGHTS
        path = Path(path)
        model = network_from_state_dict(read_checkpoint(path), source=str(path))
        configure_threads(num_threads)
        return cls(model, str(path), fold=fold, channels_last=channels_last, postprocess=postprocess,
                   pixels_per_metre=training_scale_of(path))

    @classmethod
    def untrained(cls, channel_size: int = 16, seed: int = 0, **kwargs) -> "GraspNetwork":
        """A randomly initialised network of the same architecture: for latency measurements only."""
        torch.manual_seed(seed)
        configure_threads(kwargs.pop("num_threads", None))
        return cls(GenerativeResnet(INPUT_CHANNELS, channel_size).eval(), f"untrained (random init, seed {seed})",
                   **kwargs)

    def crop_size(self, depth: np.ndarray, K: np.ndarray, T_base_camera: np.ndarray | None = None) -> int:
        """Camera pixels of the square that shows the table at the network's training scale (224 when the
        weights name none), at most the image's short side."""
        h, w = depth.shape
        size = NET_INPUT_SIZE
        if self.pixels_per_metre is not None:
            size = round(NET_INPUT_SIZE * table_pixels_per_metre(depth, K, T_base_camera) / self.pixels_per_metre)
        return int(np.clip(size, MIN_CROP_PX, min(h, w)))

    def default_crop(self, frame: RGBDFrame) -> CropTransform:
        """The centred crop the network sees, resized to 224 px."""
        size = self.crop_size(frame.depth, frame.K, frame.T_base_camera)
        return CropTransform.centered((frame.height, frame.width), size, NET_INPUT_SIZE)

    def infer(self, x: np.ndarray | torch.Tensor) -> np.ndarray:
        """Raw network output for one 4x224x224 input: 4x224x224 float32 (quality, cos, sin, width)."""
        t = torch.as_tensor(x, dtype=torch.float32)
        if t.ndim == 3:
            t = t.unsqueeze(0)
        if self.channels_last:
            t = t.contiguous(memory_format=torch.channels_last)
        with torch.inference_mode():
            outputs = self.model(t)
        return torch.cat(outputs, dim=1)[0].contiguous().numpy()

    def predict(self, frame: RGBDFrame, crop: CropTransform | None = None) -> GraspMaps:
        """Grasp maps over the camera image of ``frame`` (zero quality outside the crop)."""
        return self.predict_arrays(frame.rgb, frame.depth, crop or self.default_crop(frame))

    def predict_arrays(self, rgb: np.ndarray, depth: np.ndarray, crop: CropTransform) -> GraspMaps:
        """As predict() for bare images (datasets without calibration)."""
        x = preprocess(rgb, depth, crop)
        net_maps = postprocess_net_output(self.infer(x), self.postprocess_params)
        return maps_to_camera(net_maps, crop)


def save_state_dict(model: nn.Module, path: str | os.PathLike) -> None:
    """Write ``model``'s weights as a plain state_dict, the format GraspNetwork.load reads first."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    torch.save(on_cpu(model.state_dict()), Path(path))  # a model trained on a GPU is read by the CPU-only executive
