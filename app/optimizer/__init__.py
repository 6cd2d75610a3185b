"""Merit's optimizer: the GP-UCB mode search of Kroemer & Peters (2011), numpy/scipy only.

from app.optimizer import Optimizer
opt = Optimizer(bounds=[(0.0, 1.0), (-2.0, 2.0)], seed=0)
x = opt.ask()
opt.tell(x, reward)
"""

from ._blas import BlasThreads
from ._fit import FitCache
from ._merit import Posterior
from ._optimizer import DIRECTIONS, ModelHyperparameters, Optimizer, Recommendation, Suggestion
from ._schedule import FitSchedule
from ._settings import PRESETS, SETTINGS_VERSION, Settings
from ._space import Parameter, ParameterSpace

__all__ = [
    "DIRECTIONS",
    "PRESETS",
    "SETTINGS_VERSION",
    "BlasThreads",
    "FitCache",
    "FitSchedule",
    "ModelHyperparameters",
    "Optimizer",
    "Parameter",
    "ParameterSpace",
    "Posterior",
    "Recommendation",
    "Settings",
    "Suggestion",
]
