"""The paper's baselines on the CVAE's backbone, MLP and training setup (METHOD.md §7).

* ``"regressor"`` :class:`PoseRegressor`: the shared deterministic regressor (no uncertainty);
* ``"bpn"`` :class:`BayesianPoseNet`: mean of MLP-dropout passes; uncertainty = NLL of the mean
  under the passes' se(3) Gaussian (:func:`pass_uncertainty`) or a variance;
* ``"rvl"`` :class:`RVLRegressor`: mean of pixel-dropout passes (each through the backbone); same uncertainty;
* ``"hrapr"`` :class:`HRAPRRegressor`: deterministic; uncertainty = -max cosine similarity to the
  training frames near the predicted position.

All are trained by :func:`train_regressor` (the Lie-algebra Gaussian NLL with a learned 6x6
Sigma), saved with ``model.save(path)`` and rebuilt with :func:`reloc.checkpoint.load_checkpoint`
(the kinds register themselves here). The uniform interface over these and the CVAE is
:mod:`reloc.methods`.
"""

from reloc.baselines.bpn import BayesianPoseNet
from reloc.baselines.hrapr import HRAPRRegressor
from reloc.baselines.passes import PASS_UNCERTAINTIES, mean_pose, pass_uncertainty, tangent_gaussian
from reloc.baselines.regressor import PoseRegressor
from reloc.baselines.rvl import RVLRegressor
from reloc.baselines.training import train_regressor
from reloc.checkpoint import register_model_kind

__all__ = [
    "PoseRegressor",
    "BayesianPoseNet",
    "RVLRegressor",
    "HRAPRRegressor",
    "train_regressor",
    "pass_uncertainty",
    "mean_pose",
    "tangent_gaussian",
    "PASS_UNCERTAINTIES",
]

for _cls in (PoseRegressor, BayesianPoseNet, RVLRegressor, HRAPRRegressor):
    register_model_kind(_cls.kind, _cls)
