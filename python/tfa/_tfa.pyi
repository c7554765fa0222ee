"""Type stubs of tfa's extension module (re-exported by ``tfa``)."""

from os import PathLike
from typing import Any, Mapping, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, PathLike]
_Floats = Union[Sequence[float], npt.NDArray[np.floating]]

class TaskError(ValueError):
    """A task file (or a file it includes, or its URDF) has errors.

    ``str(e)`` is the formatted diagnostic: ``file:line:col: error: ...``
    with the source line and a caret, for every error found."""

    path: Optional[str]
    """The file of the first error."""
    line: int
    """Its 1-based line; 0 when the error concerns the whole file."""
    column: int
    """Its 1-based column (characters); 0 for the whole file."""
    message: Optional[str]
    """What is wrong (without the position)."""
    diagnostics: list[tuple[str, int, int, str]]
    """Every error as ``(path, line, column, message)``, in source order."""

class ControllerError(RuntimeError):
    """The controller refused a tick or a setting (non-finite input or
    parameter, non-positive dt, infeasible solve). ``str(e)`` names the
    row, input or parameter."""

    kind: str
    """The runtime's error code, e.g. ``"NonFiniteInput { index: 9 }"``."""

class Task:
    """A loaded, checked task file."""

    @property
    def name(self) -> str: ...
    @property
    def sources(self) -> list[str]:
        """Every file read: the task file, its includes, the URDF."""
    @property
    def joints(self) -> list[dict[str, Any]]:
        """Controlled joints: ``name``, ``lower``, ``upper``, ``velocity``."""
    @property
    def held_joints(self) -> list[dict[str, Any]]: ...
    @property
    def virtuals(self) -> list[dict[str, Any]]:
        """Virtual states: ``name``, ``init``, ``weight``, ``file``, ``line``, ``column``."""
    @property
    def uncertainties(self) -> list[dict[str, Any]]:
        """Uncontrollable states: ``name``, ``init``, ``weight``, ``reject`` (switch or None), position."""
    @property
    def inputs(self) -> list[dict[str, Any]]:
        """Inputs: ``name``, ``kind`` (scalar/vector/switch), ``default`` (list), position."""
    @property
    def params(self) -> list[dict[str, Any]]:
        """Parameters: ``name``, ``default``, position."""
    @property
    def constraints(self) -> list[dict[str, Any]]:
        """Rows as declared: ``name``, ``kind`` (task/measurement), ``target``,
        ``priority`` (hard/soft), ``switched``, position."""
    @property
    def controller_rows(self) -> list[str]:
        """``TASK_ROW_NAMES`` of a generated module."""
    @property
    def measurement_rows(self) -> list[str]:
        """``MEASUREMENT_ROW_NAMES``."""
    @property
    def input_value_names(self) -> list[str]:
        """The value slots of ``Controller.step_slots``."""
    @property
    def switch_names(self) -> list[str]: ...
    @property
    def monitors(self) -> list[str]: ...
    @property
    def outputs(self) -> list[str]: ...
    @property
    def phases(self) -> list[dict[str, Any]]:
        """Phases: ``name``, ``settings`` (``name``, ``value``, ``after``),
        ``transitions`` (``when``, ``then``), position."""
    def emit(
        self,
        source: Optional[str] = None,
        regularization: float = 1e-5,
        max_iter: int = 32,
        regenerate: Optional[str] = None,
        precision: str = "f64",
    ) -> str:
        """The generated Rust module (the text codegen's emit makes);
        ``precision`` is ``"f64"`` or ``"f32"``."""
    def write_rust(
        self,
        path: _Path,
        source: Optional[str] = None,
        regularization: float = 1e-5,
        max_iter: int = 32,
        regenerate: Optional[str] = None,
        precision: str = "f64",
    ) -> None:
        """``emit()`` written to ``path``."""
    def controller(self, regularization: float = 1e-5) -> Controller:
        """The task's interpreted controller."""

def load_task(path: _Path, overrides: Optional[Mapping[str, float]] = None) -> Task:
    """Loads a task file; raises ``TaskError`` with file, line, column."""

def parse_task(
    text: str,
    name: str = "inline.tfa",
    base_dir: _Path = ".",
    overrides: Optional[Mapping[str, float]] = None,
) -> Task:
    """Parses task-file text (includes and URDFs relative to ``base_dir``)."""

Outputs = dict[str, Any]
"""A tick's outputs: numpy arrays ``u_q``, ``u_v``, ``xhat_u_dot``,
``dhat``, ``xhat_u``, ``x_v``, ``task_errors``, ``prediction_errors``,
``named`` (float64), ``events``, ``relaxed_task_rows``,
``relaxed_measurement_rows``, ``saturated`` (bool), and ``time`` (float)."""

class Controller:
    """The interpreted controller and estimator of a task."""

    def __init__(self, task: Task, regularization: float = 1e-5) -> None: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def held_joint_names(self) -> list[str]: ...
    @property
    def virtual_names(self) -> list[str]: ...
    @property
    def uncertainty_names(self) -> list[str]: ...
    @property
    def task_row_names(self) -> list[str]: ...
    @property
    def measurement_row_names(self) -> list[str]: ...
    @property
    def monitor_names(self) -> list[str]: ...
    @property
    def input_value_names(self) -> list[str]: ...
    @property
    def switch_names(self) -> list[str]: ...
    @property
    def param_names(self) -> list[str]: ...
    @property
    def named_output_names(self) -> list[str]: ...
    @property
    def x_v(self) -> npt.NDArray[np.float64]: ...
    @property
    def xhat_u(self) -> npt.NDArray[np.float64]: ...
    @property
    def time(self) -> float: ...
    @property
    def params(self) -> dict[str, float]: ...
    def default_values(self) -> npt.NDArray[np.float64]: ...
    def default_switches(self) -> npt.NDArray[np.bool_]: ...
    def step(
        self,
        q: _Floats,
        dt: float,
        inputs: Optional[Mapping[str, Union[float, Sequence[float]]]] = None,
        switches: Optional[Mapping[str, bool]] = None,
        held: Optional[_Floats] = None,
    ) -> Outputs:
        """One tick; inputs and switches not given take the task's defaults."""
    def step_slots(self, values: _Floats, switches: Optional[Sequence[bool]] = None) -> Outputs:
        """One tick with the raw slots (``input_value_names``, ``switch_names``)."""
    def set_state(self, x_v: _Floats, xhat_u: _Floats, t: float) -> None: ...
    def set_param(self, name: str, value: float) -> None: ...
    def start(self, q: _Floats) -> None: ...
    def reset(self) -> None: ...

Run = dict[str, Any]
"""A simulated run: ``log`` (dict of numpy arrays, one entry per tick:
``t``, ``phase``, ``q``/``u`` (n x 6), ``f_sensor``/``f_tf`` (n x 3),
``force_error``, ``true_force``, ``true_force_error``, ``penetration``,
``x_v``/``xhat_u``/``xhat_u_dot``/``dhat``/``reject`` (n x 2),
``normal_angle``, ``s``, ``d1_truth``, ``d1_actual``), ``controller``,
``stop``, ``stop_time``, ``contact_time``, ``follow_time``,
``revolutions``, ``contour_length``."""

def exp1(backend: str = "generated", **overrides: Any) -> dict[str, Any]:
    """Experiment 1: ``s1``, ``s2`` (runs with ``before``/``after``
    statistics and windows) and ``paper_point``."""

def steady_sweep(backend: str = "generated", **overrides: Any) -> list[dict[str, Any]]:
    """The exact steady-state relation at five more parameter sets."""

def exp2(
    backend: str = "generated", seeds: Optional[Sequence[int]] = None, **overrides: Any
) -> dict[str, Any]:
    """Experiment 2 at each seed: ``seeds``, ``runs`` (with ``rejection``,
    ``seed``, ``error``)."""

def exp3(
    backend: str = "generated", seeds: Optional[Sequence[int]] = None, **overrides: Any
) -> dict[str, Any]:
    """Experiment 3: ``none``, ``both``, ``rms``, ``arcs``, ``top``."""

def run(backend: str = "generated", **overrides: Any) -> Run:
    """One run with tfa-contour's custom settings (``scenario``,
    ``contour``, ``rejection`` and every override)."""
