"""tfa from Python: task files, the interpreted controller, code generation
and the simulator's paper experiments.

>>> import tfa
>>> task = tfa.load_task("examples/tasks/contour_scenario2.tfa")
>>> task.params[0]["name"]
'sensor_offset'
>>> ctl = task.controller()
>>> out = ctl.step([0, -1.5708, 1.5708, -1.5708, -1.5708, 0], 0.005,
...                inputs={"f_s": [10.0, 0.0, 0.0]})
>>> out["u_q"].shape
(6,)

Everything is implemented in Rust (the extension module ``tfa._tfa``); see
``tfa/_tfa.pyi`` for the signatures and the README's "Python" section.
"""

from ._tfa import (
    Controller,
    ControllerError,
    Task,
    TaskError,
    exp1,
    exp2,
    exp3,
    load_task,
    parse_task,
    run,
    steady_sweep,
)

__all__ = [
    "Controller",
    "ControllerError",
    "Task",
    "TaskError",
    "exp1",
    "exp2",
    "exp3",
    "load_task",
    "parse_task",
    "run",
    "steady_sweep",
]
