"""cvae-reloc: epistemic uncertainty in absolute pose regression (Zangeneh et al., 2025).

    from reloc import CVAE, load_checkpoint
    model = load_checkpoint("model.pt")
    samples = model.sample_poses(images, n=100, generator=g)      # (B, n, 4, 4) world_from_cam
    score = model.epistemic_score(images, n=100, m=100, generator=g)  # (B,), higher = more certain

    from reloc import make_method
    method = make_method("bpn")                                   # any registered method, reloc.methods

Importing ``reloc`` registers the built-in methods; it does not import ``envs`` (the Gymnasium
environment registers itself on ``import envs``, or through :func:`reloc.envs_registration.register_envs`).
"""

from reloc.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from reloc.config import PRESETS, ModelConfig, TrainConfig, get_preset
from reloc.methods import METHODS, Prediction, UncertaintyMethod, get_method, load_method, make_method, register_method
from reloc.model import CVAE
from reloc.version import __version__

__all__ = [
    "CVAE",
    "load_checkpoint",
    "save_checkpoint",
    "CheckpointError",
    "ModelConfig",
    "TrainConfig",
    "PRESETS",
    "get_preset",
    "METHODS",
    "Prediction",
    "UncertaintyMethod",
    "get_method",
    "make_method",
    "load_method",
    "register_method",
    "__version__",
]
