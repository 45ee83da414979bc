"""Uncertainty methods: the paper's CVAE, its three baselines and their combinations, one file each.

| name                 | file        | point estimate             | uncertainty                                   |
|----------------------|-------------|----------------------------|-----------------------------------------------|
| "cvae"               | cvae.py     | medoid of decoder samples  | -epistemic score (N, M importance samples)    |
| "bpn"                | bpn.py      | mean of MLP-dropout passes | NLL of the mean under the passes (or variance) |
| "rvl"                | rvl.py      | mean of pixel-dropout passes | same as BPN                                 |
| "hrapr"              | hrapr.py    | the regressor's prediction | -max cosine to training frames near the pose  |
| "cvae+hrapr"         | combined.py | the CVAE's                 | standardised sum of the two                   |
| "cvae+hrapr-learned" | combined.py | the CVAE's                 | leave-one-axis-out logistic combination       |
| "cvae-ensemble"      | ensemble.py | medoid of the members' samples | epistemic part of total = aleatoric + epistemic |

Every class registers itself in :data:`reloc.registry.METHODS` when its module is imported; this
package imports the built-in ones. See :mod:`reloc.methods.base` for the interface.
"""

# registration order = the default order of methods in stages and tables
# isort: off
from reloc.methods.cvae import CVAEMethod
from reloc.methods.bpn import BayesianPoseNet, BPNMethod
from reloc.methods.rvl import RVLMethod, RVLRegressor
from reloc.methods.hrapr import HRAPRMethod, HRAPRRegressor
from reloc.methods.combined import LearnedCombination, StandardizedSum
from reloc.methods.ensemble import CVAEEnsemble, CVAEEnsembleModel

# isort: on
from reloc.methods.base import CombinedMethod, EvalContext, Prediction, UncertaintyMethod, load_method, make_method
from reloc.registry import METHODS, get_method, register_method

__all__ = [
    "METHODS",
    "Prediction",
    "EvalContext",
    "UncertaintyMethod",
    "CombinedMethod",
    "CVAEMethod",
    "BPNMethod",
    "RVLMethod",
    "HRAPRMethod",
    "StandardizedSum",
    "LearnedCombination",
    "CVAEEnsemble",
    "CVAEEnsembleModel",
    "BayesianPoseNet",
    "RVLRegressor",
    "HRAPRRegressor",
    "get_method",
    "make_method",
    "load_method",
    "register_method",
]
