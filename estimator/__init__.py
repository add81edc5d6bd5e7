"""Hand pose from depth: synthetic data, preprocessing and the Augmented Autoencoder."""

from estimator.errors import EstimatorError

__all__ = ["EstimatorError"]
