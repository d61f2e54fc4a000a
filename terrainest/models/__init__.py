"""Measurement models: scikit-learn estimators on window panels (n_windows, n_channels, length).

Seed A (hexapod leg, haptic feedback): `EchoStateClassifier` (reservoir network trained online
by RLS), `ForwardModelDetector` (the forward-model reading), `StdDevClassifier` and
`MetrologyClassifier` (the seed's baselines). Seed B (tapered whisker): `eigen_features`,
`EigenFeatureClassifier`, `NoveltyDetector`, `SemiSupervisedTerrainClassifier`,
`estimate_properties`. Generic sensors: `ConvolutionFeatureClassifier` (random convolution features, the default),
`SpectralFeatureClassifier` (band powers). The contract
they keep as measurement models: `MeasurementModel`, `check_measurement_model`.
"""

from terrainest.models.baselines import MetrologyClassifier, StdDevClassifier
from terrainest.models.convolution import ConvolutionFeatureClassifier, convolution_features
from terrainest.models.contract import MeasurementModel, check_measurement_model
from terrainest.models.eigen import EigenFeatureClassifier, eigen_features
from terrainest.models.esn import EchoStateClassifier
from terrainest.models.forward import ForwardModelDetector
from terrainest.models.novelty import NoveltyDetector
from terrainest.models.properties import estimate_physical_properties, estimate_properties
from terrainest.models.semisupervised import SemiSupervisedTerrainClassifier
from terrainest.models.spectral import SpectralFeatureClassifier, spectral_features

__all__ = [
    "EchoStateClassifier", "ForwardModelDetector", "StdDevClassifier", "MetrologyClassifier",
    "eigen_features", "EigenFeatureClassifier", "NoveltyDetector",
    "SemiSupervisedTerrainClassifier", "estimate_properties", "estimate_physical_properties",
    "SpectralFeatureClassifier", "spectral_features", "ConvolutionFeatureClassifier",
    "convolution_features", "MeasurementModel", "check_measurement_model",
]
