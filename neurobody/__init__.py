"""neurobody: composable neural blocks, circuits and integrators for embodied motor learning."""

from .block import Block, Event, Port, Transition, as_parameter, heaviside
from .body import BODY_INPUT, BODY_OUTPUTS, ExternalBody, NativeBody
from .circuit import Circuit, PortRef, WiringError
from .fused import FusionError
from .integrators import INTEGRATORS, euler_step, get_integrator, rk4_step
from .live import LiveRun
from .recording import EventLog, Run, RunFolderError
from .simulator import SimulationError, Simulator
from .stepping import Mode
from .versioning import RunMismatchError

#: the package version (pyproject.toml reads it; saved in every run's meta)
__version__ = "0.1.0"

__all__ = [
    "__version__",
    "Block",
    "Event",
    "Port",
    "Transition",
    "as_parameter",
    "heaviside",
    "BODY_INPUT",
    "BODY_OUTPUTS",
    "ExternalBody",
    "NativeBody",
    "Circuit",
    "PortRef",
    "WiringError",
    "INTEGRATORS",
    "euler_step",
    "get_integrator",
    "rk4_step",
    "Simulator",
    "LiveRun",
    "Mode",
    "SimulationError",
    "FusionError",
    "Run",
    "EventLog",
    "RunFolderError",
    "RunMismatchError",
]
