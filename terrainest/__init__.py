"""terrainest: probabilistic terrain estimation for walking and wheeled robots."""

# The data type first: it is a leaf, and importing it first keeps subpackages free of cycles.
from terrainest.recording import Recording, load_recording  # noqa: I001
from terrainest.csvlog import read_csv
from terrainest import physics, filters  # noqa: F401

__version__ = "0.1.0"

__all__ = ["Recording", "load_recording", "read_csv", "physics", "filters", "__version__"]
