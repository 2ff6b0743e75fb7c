"""The platoon NMPC (paper section on platoon control, eqs 31-36): closed-loop simulation.

The controller is the Rust crate ``rsma-platoon`` (OpEn by default, IPOPT optional); the result
is what ``rsma-iov platoon simulate`` writes to ``trajectory.csv`` and ``summary.json``.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from typing import Dict, Optional

import numpy as np

from . import _native

__all__ = ["Trajectory", "simulate"]


@dataclass(frozen=True)
class Trajectory:
    """A closed-loop run.

    Attributes:
        columns: dict of 1-D arrays, one entry per row of ``trajectory.csv`` (step-major: the
            rows of step j for vehicle 0..K-1): ``t`` (s), ``vehicle`` (0 = LV), ``x``, ``y`` (m),
            ``heading`` (rad), ``velocity`` (m/s), ``acceleration`` (m/s^2), ``steering`` (rad);
            the inputs of the last step are NaN (none is applied after it).
        summary: the ``summary.json`` dict (solve times, failed steps, minimum distance,
            closed-loop cost, Table III/IV statistics, task completion, ``complete``).
        scenario: the ``scenario.json`` dict (road, obstacles, vehicle, bounds).
    """

    columns: Dict[str, np.ndarray]
    summary: dict
    scenario: dict = field(repr=False)

    def vehicle(self, k: int) -> Dict[str, np.ndarray]:
        """The columns restricted to vehicle ``k`` (one entry per step)."""
        sel = self.columns["vehicle"] == k
        return {name: col[sel] for name, col in self.columns.items()}


def simulate(
    scenario: str = "s1",
    *,
    vehicles: int = 4,
    weather: Optional[str] = None,
    steps: Optional[int] = None,
    solver: str = "open",
    horizon: Optional[int] = None,
    reproducible: bool = True,
) -> Trajectory:
    """Closed-loop NMPC simulation of scenario S1 (obstacle) or S2 (crossroad zone).

    Args:
        scenario: "s1" or "s2".
        vehicles: platoon size K_total including the LV (2..=10).
        weather: "dry" or "rain" (eqs 33-34); default: the scenario's.
        steps: closed-loop steps T (dt = 0.05 s); default: the scenario's (100).
        solver: NLP backend "open" (default) or "ipopt".
        horizon: NMPC horizon (steps); default 20.
        reproducible: drop the 40 ms real-time limit per solve (as ``--no-time-limit``), so the
            result depends only on the inputs (bit-identical to the CLI with that flag).

    Returns:
        A :class:`Trajectory`; check ``summary["complete"]`` (no failed step, no collision).

    Raises:
        InputError: unknown scenario or weather, out-of-range sizes (``.field`` names it).
        SolverError: the simulation failed.
        KeyboardInterrupt: on Ctrl-C: the simulation stops before its next NMPC step (a stop
            flag), then this raises; no worker is left.
    """
    csv, summary, scen = _native.platoon_simulate(
        scenario, int(vehicles), weather, steps, solver, horizon, bool(reproducible)
    )
    data = np.genfromtxt(io.StringIO(csv), delimiter=",", names=True, dtype=float)
    columns = {name: np.asarray(data[name], dtype=float) for name in data.dtype.names}
    columns["vehicle"] = columns["vehicle"].astype(np.int64)
    return Trajectory(columns=columns, summary=json.loads(summary), scenario=json.loads(scen))
