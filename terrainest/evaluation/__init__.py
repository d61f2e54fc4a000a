"""Evaluation protocols: one module per protocol, each rerunnable with one command and a seed."""

__all__: list[str] = []
