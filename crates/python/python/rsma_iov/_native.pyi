# Type stub of the compiled module rsma_iov._native (crates/python/src/lib.rs). The public API
# is in rsma_iov.downlink / platoon / feel and rsma_iov.run, which call these.
from typing import Any, Callable, List, Optional, Tuple

import numpy as np
import numpy.typing as npt

class InputError(ValueError):
    """Bad input; ``field`` names the field as the CLI / JSON / TOML inputs name it."""

    field: str

class SolverError(Exception):
    """A solver or engine failure that is not the caller's input."""

def version() -> str: ...
def active_workers() -> int:
    """Worker threads of long calls still running (0 after an interrupted run / train)."""
    ...
def solve_slot(
    channels: npt.NDArray[np.complex128],
    scheme: str,
    power_dbm: float,
    bandwidth_hz: float,
    noise_psd_dbm_hz: float,
    unicast_min_bps: npt.NDArray[np.float64],
    csit_error: Optional[npt.NDArray[np.float64]] = None,
    starts: Optional[int] = None,
) -> dict: ...
def evaluate(
    channels: npt.NDArray[np.complex128],
    common_precoder: Optional[npt.NDArray[np.complex128]],
    private_precoders: npt.NDArray[np.complex128],
    scheme: str,
    power_dbm: float,
    bandwidth_hz: float,
    noise_psd_dbm_hz: float,
    unicast_min_bps: npt.NDArray[np.float64],
    csit_error: Optional[npt.NDArray[np.float64]] = None,
) -> str: ...
def latency(
    channels: List[npt.NDArray[np.complex128]],
    scheme: str,
    power_dbm: List[float],
    bandwidth_hz: List[float],
    noise_psd_dbm_hz: List[float],
    unicast_min_bps: List[npt.NDArray[np.float64]],
    csit_error: List[Optional[npt.NDArray[np.float64]]],
    model_bits: float,
    dt: float,
    starts: Optional[int] = None,
) -> dict: ...
def channels(
    positions: npt.NDArray[np.float64],
    antennas: int,
    model: str,
    mu: float,
    k_factor: float,
    seed: int,
    lv: Tuple[float, float, float],
) -> npt.NDArray[np.complex128]: ...
def platoon_simulate(
    scenario: str,
    vehicles: int,
    weather: Optional[str] = None,
    steps: Optional[int] = None,
    solver: str = "open",
    horizon: Optional[int] = None,
    reproducible: bool = True,
) -> Tuple[str, str, str]: ...
def run(
    toml_text: Optional[str] = None,
    json_text: Optional[str] = None,
    out: Optional[str] = None,
    progress: Optional[Callable[[str], Any]] = None,
    config_dir: Optional[str] = None,
) -> str: ...
def feel_train(
    json_text: str,
    out: str,
    eval_every: int,
    progress: Optional[Callable[[str], Any]] = None,
) -> str: ...
