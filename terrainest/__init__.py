"""terrainest: probabilistic terrain estimation for walking and wheeled robots.

The terrain under a robot is a latent state. `terrainest.physics` simulates the sensors of two
published systems (an AMOS II hexapod leg's ground contact force, a tapered whisker with three
Hall sensors); the measurement models in `terrainest.models` (reservoir network, eigen-feature
logistic regression, novelty detection) turn windows of sensor data into likelihoods; and
`terrainest.filters` fuses them over time. `TerrainEstimator` wires the pieces together.
"""

# The data type first: it is a leaf, and importing it first keeps subpackages free of cycles.
from terrainest.recording import Recording, load_recording  # noqa: I001
from terrainest.csvlog import read_csv
from terrainest import physics, filters  # noqa: F401
from terrainest.models import (
    ConvolutionFeatureClassifier,
    EchoStateClassifier,
    EigenFeatureClassifier,
    ForwardModelDetector,
    MetrologyClassifier,
    NoveltyDetector,
    SemiSupervisedTerrainClassifier,
    SpectralFeatureClassifier,
    StdDevClassifier,
    eigen_features,
    estimate_physical_properties,
    estimate_properties,
)
from terrainest.estimator import BeliefTrace, TerrainEstimator
from terrainest.training import TrainingDataWarning
from terrainest.logfolder import LogFolder, load_log_folder
from terrainest.resample import common_rate, resample
from terrainest.models.contract import MeasurementModel, check_measurement_model
from terrainest.persistence import load_model, save_model

__version__ = "0.1.0"

__all__ = [
    "Recording", "load_recording", "read_csv", "physics", "filters",
    "EchoStateClassifier", "ForwardModelDetector", "StdDevClassifier", "MetrologyClassifier",
    "eigen_features", "EigenFeatureClassifier", "NoveltyDetector",
    "SemiSupervisedTerrainClassifier", "estimate_properties", "estimate_physical_properties",
    "SpectralFeatureClassifier", "ConvolutionFeatureClassifier", "TerrainEstimator", "BeliefTrace", "save_model", "load_model",
    "load_log_folder", "LogFolder", "resample", "common_rate", "MeasurementModel",
    "check_measurement_model", "TrainingDataWarning", "__version__",
]
