"""predictor: the Memory Neuron Network, its learning rule, baselines and evaluation (NumPy only).

Knows nothing of any simulator; everything needed to train and evaluate on trajectory data is here.
"""

from predictor.errors import PredictorError

__all__ = ["PredictorError"]
