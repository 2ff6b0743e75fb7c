"""rsma_iov: Python bindings of the rsma-iov engines (Rust).

RSMA non-orthogonal unicast-and-multicast downlink for vehicular platoons (SCA on Clarabel),
the platoon NMPC, federated edge learning and the coupled system of Zhang et al. Every
computation runs in the Rust crates; this package converts NumPy arrays and Python values.

Sub-modules:

* :mod:`rsma_iov.downlink` -- ``solve_slot``, ``evaluate``, ``latency``, ``channels``;
* :mod:`rsma_iov.platoon` -- ``simulate`` (closed-loop NMPC);
* :mod:`rsma_iov.feel` -- ``train`` (federated learning on IDX data);
* :func:`rsma_iov.run` -- the coupled system (``rsma-iov run``), summary as a dict.

Errors: :class:`InputError` (a ``ValueError``; ``.field`` names the field as the CLI does) for bad
input, :class:`SolverError` for engine failures. Long calls release the GIL and raise
``KeyboardInterrupt`` on Ctrl-C. Progress goes to the ``logging`` logger ``"rsma_iov"`` or to a
``progress`` callable.
"""

from __future__ import annotations

import json as _json
import logging as _logging
import os as _os
from typing import Any, Callable, Mapping, Optional, Union

from . import _native
from ._native import InputError, SolverError
from . import downlink, feel, platoon

__all__ = ["downlink", "platoon", "feel", "run", "InputError", "SolverError", "__version__"]

__version__: str = _native.version()

_log = _logging.getLogger("rsma_iov")


def _progress_sink(progress: Optional[Callable[[str], Any]]) -> Callable[[str], Any]:
    """The user's callback, or a function logging each message at INFO on ``rsma_iov``."""
    if progress is not None:
        return progress
    return lambda text: _log.info("%s", text)


def run(
    config: Optional[Mapping[str, Any]] = None,
    *,
    path: Union[str, "_os.PathLike[str]", None] = None,
    out: Union[str, "_os.PathLike[str]", None] = None,
    progress: Optional[Callable[[str], Any]] = None,
) -> dict:
    """Run the coupled system (``rsma-iov run``): BCD over the platoon NMPC and the downlink.

    Args:
        config: configuration keys laid over the embedded default, as nested dicts with the keys
            of ``examples/default.toml`` (for example ``{"scenario": {"vehicles": 4},
            "feel": {"enabled": False}}``). ``None`` values are not allowed (TOML has no null).
        path: a TOML configuration file instead of ``config`` (the file of ``--config``).
        out: output directory for the CSVs, figures and ``summary.json`` (as ``--out``); nothing
            is written when ``None``. Needed when ``feel.enabled`` is true (training checkpoints).
            As with ``rsma-iov run``, before any solve: a FEEL checkpoint of other settings or
            data in ``out/feel_training`` is removed with a ``UserWarning`` (the training
            starts afresh; one of the same settings is resumed); after the run, files of an
            earlier run that this one does not write are removed, and ``summary.json`` carries
            a ``provenance`` record (version, command line, configuration digest, times).
        progress: callable receiving one progress line (``str``) at a time; default: the
            ``logging`` logger ``"rsma_iov"`` at INFO.

    Returns:
        The summary (the content of ``summary.json``) as a dict: per scheme the FEEL latency,
        BCD iterations, infeasible slots, failed NMPC steps, motion statistics.

    Raises:
        InputError: an unknown key, a wrong type or an out-of-range value; ``.field`` is the
            dotted key (``scenario.vehicles``).
        SolverError: the run failed.
        KeyboardInterrupt: on Ctrl-C. The run stops cooperatively first (after the BCD block
            solve or FEEL round in progress, so within seconds) and the call returns only then:
            no worker keeps running (``rsma_iov._native.active_workers()`` is 0) and no result
            file is written to ``out``; FEEL training leaves its last complete checkpoint in
            ``out/feel_training`` (written atomically), from which a rerun resumes. A second
            Ctrl-C while it stops raises at once.
    """
    if config is not None and path is not None:
        raise InputError("pass either config= or path=, not both")
    toml_text = None
    json_text = None
    config_dir = None
    if path is not None:
        with open(path, encoding="utf-8") as f:
            toml_text = f.read()
        # a relative feel.data is taken from the file's directory, as by ``--config``
        config_dir = _os.path.dirname(_os.path.abspath(_os.fspath(path)))
    elif config is not None:
        json_text = _json.dumps(config)
    text = _native.run(
        toml_text=toml_text,
        json_text=json_text,
        out=None if out is None else _os.fspath(out),
        progress=_progress_sink(progress),
        config_dir=config_dir,
    )
    return _json.loads(text)
