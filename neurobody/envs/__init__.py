"""neurobody in TorchRL: :class:`CircuitEnv`, a circuit and its body as a batched environment."""

from .circuit_env import CircuitEnv

__all__ = ["CircuitEnv"]
