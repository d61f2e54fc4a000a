"""Measurement models: scikit-learn estimators on window panels (n_windows, n_channels, length)."""

__all__: list[str] = []
