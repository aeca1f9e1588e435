"""planar_sim: planar terramechanic simulator and closed-loop host for qprover.

The plant (:class:`Simulator`, :class:`OneWheelSimulator`), its terrain
(:class:`Terrain` with :class:`SoilPatch` es of :class:`Rectangle` or :class:`Polygon`
shape) and its sensors (:class:`SensorModel`, :class:`Noise`). See
``docs/simulator.md``.
"""

from qprover.extras import require_all as _require_all

_require_all("sim", "planar_sim (the simulator)",
             ("pymunk", "pandas", "pyarrow", "matplotlib", "rich", "pydantic"))

from .errors import SimulationError
from .one_wheel import OneWheelSimulator, OneWheelState
from .sensors import Noise, SensorModel
from .simulator import LOAD_QUANTUM, SanityLimits, SimState, Simulator
from .terrain import Polygon, Rectangle, Shape, SoilPatch, Terrain

__all__ = [
    "LOAD_QUANTUM",
    "Noise",
    "OneWheelSimulator",
    "OneWheelState",
    "Polygon",
    "Rectangle",
    "SanityLimits",
    "SensorModel",
    "Shape",
    "SimState",
    "SimulationError",
    "Simulator",
    "SoilPatch",
    "Terrain",
]
