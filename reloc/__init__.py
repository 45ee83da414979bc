"""cvae-reloc: epistemic uncertainty in absolute pose regression (Zangeneh et al., 2025).

from reloc import CVAE, load_checkpoint
model = load_checkpoint("model.pt")
samples = model.sample_poses(images, n=100, generator=g)      # (B, n, 4, 4) world_from_cam
score = model.epistemic_score(images, n=100, m=100, generator=g)  # (B,), higher = more certain
"""

from reloc.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from reloc.config import PRESETS, ModelConfig, TrainConfig, get_preset
from reloc.model import CVAE

__version__ = "0.1.0"

__all__ = [
    "CVAE",
    "load_checkpoint",
    "save_checkpoint",
    "CheckpointError",
    "ModelConfig",
    "TrainConfig",
    "PRESETS",
    "get_preset",
    "__version__",
]

# Importing reloc registers the Gymnasium environment "CVAEReloc-v0" (string entry point, no heavy import).
try:
    import envs as _envs  # noqa: F401
except ImportError:  # pragma: no cover - envs is part of this distribution
    pass
