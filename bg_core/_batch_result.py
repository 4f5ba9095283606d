"""The result of a batch simulation: trajectories, status and message per scenario."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bg_core.fileio import readonly
from bg_core.simulate import SimulationResult

__all__ = ["BatchResult", "STATUS_SOLVER_ERROR", "status_message"]

#: Status of a scenario whose reference-path solver stopped with an error.
STATUS_SOLVER_ERROR = -6


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Trajectories of a batch of scenarios of one model.

    Parameters
    ----------
    name : str
        Model name.
    t : numpy.ndarray
        Sample times, shape ``(n_times,)``.
    states : tuple of str
        State names.
    x : numpy.ndarray
        States, shape ``(n_scenarios, n_times, n_states)``; NaN where a failed
        scenario did not get to.
    outputs : tuple of str
        Output names.
    y : numpy.ndarray
        Outputs, shape ``(n_scenarios, n_times, n_outputs)``.
    scenarios : tuple
        Scenario ids (the ``scenario`` or ``id`` column, else 0, 1, ...).
    param_names : tuple of str
        Parameter names, model order.
    params : numpy.ndarray
        Initial parameter values of each scenario, shape ``(n_scenarios, n_params)``.
    status : numpy.ndarray
        Per scenario: 0 success; -1 step budget exceeded, -2 non-finite state,
        -3 step size collapsed, -4 invalid input, -5 singular Rosenbrock matrix,
        -6 the solver of the reference path stopped with an error.
    message : tuple of str
        Per-scenario explanation.
    n_steps, n_rejected, nfev : numpy.ndarray
        Accepted steps, rejected steps and right-hand-side evaluations per scenario.
    method : str
        The method used (``"dopri5"``, ``"rodas4"``; ``"reference"`` on the fallback).
    backend : str
        ``"c"`` or ``"reference"``.
    wall_seconds : float
        Integration wall time.
    units : mapping of str to str
        Units of states and outputs where known.
    """

    name: str
    t: np.ndarray
    states: tuple[str, ...]
    x: np.ndarray
    outputs: tuple[str, ...]
    y: np.ndarray
    scenarios: tuple[Any, ...]
    param_names: tuple[str, ...]
    params: np.ndarray
    status: np.ndarray
    message: tuple[str, ...]
    n_steps: np.ndarray
    n_rejected: np.ndarray
    nfev: np.ndarray
    method: str
    backend: str
    wall_seconds: float
    units: Mapping[str, str] = field(default_factory=dict)

    def __len__(self) -> int:
        """Number of scenarios."""
        return int(self.status.size)

    @property
    def success(self) -> np.ndarray:
        """Per-scenario success flags (``status >= 0``)."""
        return np.asarray(self.status >= 0)

    def scenario(self, k: int) -> SimulationResult:
        """One scenario as a :class:`~bg_core.simulate.SimulationResult`.

        Parameters
        ----------
        k : int
            Position of the scenario (not its id).

        Returns
        -------
        SimulationResult
            Its trajectory, status and message.
        """
        ok = ~np.isnan(self.x[k]).any(axis=1) if self.x.shape[2] else np.ones(self.t.size, bool)
        return SimulationResult(self.name, readonly(self.t[ok], copy=False), self.states,
                                readonly(self.x[k][ok], copy=False), self.outputs,
                                readonly(self.y[k][ok], copy=False), dict(self.units),
                                int(self.status[k]), self.message[k], int(self.nfev[k]), 0.0)

    def to_frame(self) -> Any:
        """The results in long (tidy) form: one row per scenario and sample time.

        Columns: ``scenario``, ``t``, the states, the outputs (those not named like a
        state), ``status`` and ``message`` (repeated on each row of a scenario).  Units
        are in ``df.attrs["units"]``.

        Returns
        -------
        pandas.DataFrame
            ``n_scenarios * n_times`` rows.
        """
        import pandas as pd

        n, nt = self.x.shape[0], self.t.size
        data: dict[str, Any] = {
            "scenario": np.repeat(np.asarray(self.scenarios, dtype=object)
                                  if not _all_int(self.scenarios)
                                  else np.asarray(self.scenarios, dtype=np.int64), nt),
            "t": np.tile(self.t, n),
        }
        for i, s in enumerate(self.states):
            data[s] = self.x[:, :, i].reshape(-1)
        for i, s in enumerate(self.outputs):
            if s not in data:
                data[s] = self.y[:, :, i].reshape(-1)
        data["status"] = np.repeat(self.status.astype(np.int64), nt)
        data["message"] = np.repeat(np.asarray(self.message, dtype=object), nt)
        df = pd.DataFrame(data)
        df.attrs["units"] = {"t": "s", **dict(self.units)}
        df.attrs["model"] = self.name
        df.attrs["method"] = self.method
        return df


def _all_int(vals: Sequence[Any]) -> bool:
    return all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in vals)


def status_message(code: int, t: float, h: float, max_steps: int) -> str:
    """The explanation of a scenario's status code from the kernel.

    Parameters
    ----------
    code : int
        Status (0 success, negative on failure; see :class:`BatchResult`).
    t : float
        Time of the failure, s.
    h : float
        Last step size, s.
    max_steps : int
        The step budget.

    Returns
    -------
    str
        One line.
    """
    if code == 0:
        return "the integration reached the end time"
    if code == -1:
        return f"more than {max_steps} steps needed; stopped at t = {t:.6g} s"
    if code == -2:
        return f"the state became non-finite at t = {t:.6g} s"
    if code == -3:
        return f"the step size collapsed to {h:.3g} s at t = {t:.6g} s"
    if code == -5:
        return f"the Rosenbrock matrix is repeatedly singular at t = {t:.6g} s"
    return f"integration failed with status {code} at t = {t:.6g} s"


# ----------------------------------------------------------------------------------
# Stiffness
# ----------------------------------------------------------------------------------
