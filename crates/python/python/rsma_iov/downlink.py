"""The RS-assisted NOUM downlink (paper eqs 4-30): one slot, rate evaluation, multi-slot latency.

Units everywhere: Hz, dBm, dBm/Hz, bit/s; channels are complex amplitudes ``h_k`` (one row per
follower, one column per LV antenna), precoders are in sqrt(W). The solver is the Rust crate
``rsma-downlink`` (SCA on Clarabel, eqs 22-30): results are bit-identical to
``rsma-iov downlink solve`` on the same case.
"""

from __future__ import annotations

import enum
import functools
import json
from dataclasses import dataclass, field
from typing import Any, List, Mapping, Optional, Sequence

import numpy as np

from . import _native

__all__ = [
    "Status",
    "Precoders",
    "SlotSolution",
    "RateReport",
    "LatencySlot",
    "LatencyResult",
    "solve_slot",
    "evaluate",
    "latency",
    "channels",
    "SCHEMES",
]

#: Scheme names: RS-NOUM, NOUM MU-LP (no common stream splits), unicast NOMA (SIC).
SCHEMES = ("rsma", "mulp", "noma")


class Status(str, enum.Enum):
    """Termination status of a slot solve, as the engine reports it in ``"status"`` (a ``str``
    enum: ``Status.CONVERGED == "converged"``).

    ``CONVERGED``: the SCA met its stopping rule with every unicast demand (19b) met within the
    power budget (19f); ``ITERATION_LIMIT``: stopped at the SCA iteration limit (the result is
    feasible when ``feasible`` is true); ``NUMERICAL_TROUBLE``: the conic solver failed at some
    stage (``raw["status_detail"]`` says where); ``INFEASIBLE``: no start met the demands
    (``multicast_bps`` is ``None``, no precoders); ``NOT_SOLVED``: nothing was solved. Values a
    newer engine adds become members when they appear.
    """

    CONVERGED = "converged"
    ITERATION_LIMIT = "iteration_limit"
    NUMERICAL_TROUBLE = "numerical_trouble"
    INFEASIBLE = "infeasible"
    NOT_SOLVED = "not_solved"

    @classmethod
    def _missing_(cls, value: object):  # an engine status this version does not list
        if isinstance(value, str):
            member = str.__new__(cls, value)
            member._name_ = value.upper().replace("-", "_")
            member._value_ = value
            cls._value2member_map_[value] = member
            return member
        return None


def _bad(field_name: str, reason: str) -> Exception:
    """An :class:`rsma_iov.InputError` naming ``field_name`` (its ``.field``)."""
    e = _native.InputError(f"invalid `{field_name}`: {reason}")
    e.field = field_name
    return e


def _status_of(doc: Mapping[str, Any]) -> Status:
    s = doc.get("status")
    if isinstance(s, dict):  # {"numerical_trouble": {...}} style
        s = next(iter(s), None)
    if isinstance(s, str):
        return Status(s)
    return Status.CONVERGED if doc.get("feasible") else Status.INFEASIBLE


@dataclass(frozen=True)
class Precoders:
    """Precoders in sqrt(W): ``common`` (M,) complex, the precoder p_c of the common stream
    (RS and MU-LP carry the multicast on it; ``None`` for NOMA, which has none), ``private``
    (K, M) complex, row k is the private precoder p_k of follower k."""

    common: Optional[np.ndarray]
    private: np.ndarray

    @property
    def power_w(self) -> float:
        """Total transmit power sum of squared magnitudes (W), compare with 10^(P/10) mW."""
        p = float(np.sum(np.abs(self.private) ** 2))
        if self.common is not None:
            p += float(np.sum(np.abs(self.common) ** 2))
        return p


@dataclass(frozen=True)
class SlotSolution:
    """Result of :func:`solve_slot`.

    Attributes:
        scheme: "rsma", "mulp" or "noma".
        status: :class:`Status`; check it before using the rates.
        multicast_bps: C0 in bit/s, ``None`` when infeasible.
        common_rate_bps: min_k R^c_k (bit/s); ``None`` for NOMA or when infeasible.
        common_split_bps: (K,) C_k (bit/s), ``None`` for NOMA or when infeasible.
        private_bps: (K,) R^p_k (bit/s), ``None`` when infeasible.
        common_precoder: (M,) complex, sqrt(W); ``None`` for NOMA and when infeasible.
        private_precoders: (K, M) complex, sqrt(W); ``None`` when infeasible.
        sca_log: per SCA iteration of the winning start: dicts ``{"phase", "value_bps_per_hz"}``
            (phase 1 = feasibility, 2 = C0), plus whatever per-start records the engine reports.
        iterations, total_iterations, starts_tried, starts_feasible: SCA counters.
        solve_seconds: wall-clock time of the solve inside Rust.
        raw: the full result document, exactly the JSON of ``rsma-iov downlink solve``.
        json_text: that document as text (``raw`` and ``sca_log`` are parsed from it on first
            access, which keeps the call overhead of a millisecond solve low).
        feasible_flag: the document's ``feasible``; use :attr:`feasible`.
    """

    scheme: str
    status: Status
    multicast_bps: Optional[float]
    common_rate_bps: Optional[float]
    common_split_bps: Optional[np.ndarray]
    private_bps: Optional[np.ndarray]
    common_precoder: Optional[np.ndarray]
    private_precoders: Optional[np.ndarray]
    iterations: int
    total_iterations: int
    starts_tried: int
    starts_feasible: int
    solve_seconds: float
    feasible_flag: bool = field(repr=False)
    json_text: str = field(repr=False)

    @functools.cached_property
    def raw(self) -> dict:
        """The full result document, exactly the JSON of ``rsma-iov downlink solve`` (parsed
        from ``json_text`` on first access)."""
        return json.loads(self.json_text)

    @functools.cached_property
    def sca_log(self) -> List[dict]:
        """Per SCA iteration of the winning start, then one record per start (see the class
        docs); parsed on first access."""
        doc = self.raw
        log = list(doc.get("sca_log", []))
        if "starts" in doc and isinstance(doc["starts"], list):
            log = log + [dict(s, record="start") for s in doc["starts"]]
        return log

    @property
    def feasible(self) -> bool:
        """True when every demand is met: the rates and precoders are a solution."""
        return self.feasible_flag and self.private_precoders is not None

    @property
    def precoders(self) -> Optional[Precoders]:
        """The precoders as a :class:`Precoders` (for :func:`evaluate`), ``None`` when infeasible."""
        if self.private_precoders is None:
            return None
        return Precoders(self.common_precoder, self.private_precoders)


def _solution(d: Mapping[str, Any]) -> SlotSolution:
    # the scalar fields come from the native call (taken there from the same JSON document);
    # the document itself is parsed only when `raw` or `sca_log` is read
    f = d["fields"]
    arr = lambda v: None if v is None else np.asarray(v, dtype=float)  # noqa: E731
    return SlotSolution(
        scheme=f["scheme"],
        status=_status_of(f),
        multicast_bps=f.get("multicast_bps"),
        common_rate_bps=f.get("common_rate_bps"),
        common_split_bps=arr(f.get("common_split_bps")),
        private_bps=arr(f.get("private_bps")),
        common_precoder=d["common_precoder"],
        private_precoders=d["private_precoders"],
        iterations=int(f.get("iterations") or 0),
        total_iterations=int(f.get("total_iterations") or 0),
        starts_tried=int(f.get("starts_tried") or 0),
        starts_feasible=int(f.get("starts_feasible") or 0),
        solve_seconds=float(f.get("solve_seconds") or 0.0),
        feasible_flag=bool(f.get("feasible")),
        json_text=d["json"],
    )


def _channels(H: Any, name: str = "channels") -> np.ndarray:
    a = np.asarray(H)
    if a.ndim != 2:
        raise _bad(f"{name}", f"needs a 2-D (K, M) complex array, got shape {a.shape}")
    return np.ascontiguousarray(a, dtype=np.complex128)


def _vector(x: Any, k: int, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        a = np.full(k, float(a))
    if a.ndim != 1:
        raise _bad(f"{name}", f"needs shape ({k},), got {a.shape}")
    return np.ascontiguousarray(a)


def solve_slot(
    H: Any,
    *,
    scheme: str = "rsma",
    power_dbm: float,
    bandwidth_hz: float,
    noise_psd_dbm_hz: float,
    unicast_min_bps: Any,
    csit_error: Any = None,
    starts: Optional[int] = None,
) -> SlotSolution:
    """Maximise the multicast rate C0 of one slot under unicast demands (eqs 19-30, one slot).

    Args:
        H: (K, M) complex array, the estimated channels h_k (rows: followers, columns: antennas),
            amplitudes (the path loss included).
        scheme: "rsma" (RS-NOUM), "mulp" (NOUM MU-LP) or "noma" (unicast NOMA with SIC).
        power_dbm: transmit power budget P (dBm).
        bandwidth_hz: bandwidth W (Hz).
        noise_psd_dbm_hz: noise power spectral density N0 (dBm/Hz), e.g. -174.
        unicast_min_bps: (K,) unicast demands R_k^th (bit/s), or a scalar for all followers.
        csit_error: (K,) CSIT error variances (eq 12), or ``None`` for perfect CSIT.
        starts: number of cold starts of the multi-start SCA (default: 8, as
            ``rsma-iov downlink solve``; the start-count study's smallest count with at least
            98% of its cases within 0.1% of the best C0, docs/design/downlink.md).

    Returns:
        A :class:`SlotSolution`; ``status`` says whether the demands could be met.

    Raises:
        InputError: bad input (a ``ValueError``; ``.field`` is the JSON field name of
            ``rsma-iov downlink solve``, e.g. ``unicast_min_bps`` or ``channels[2][1]``).
        SolverError: the conic solver failed.
        KeyboardInterrupt: Ctrl-C during the solve.
    """
    Hc = _channels(H)
    k = Hc.shape[0]
    out = _native.solve_slot(
        Hc,
        scheme,
        float(power_dbm),
        float(bandwidth_hz),
        float(noise_psd_dbm_hz),
        _vector(unicast_min_bps, k, "unicast_min_bps"),
        None if csit_error is None else _vector(csit_error, k, "csit_error"),
        starts,
    )
    return _solution(out)


@dataclass(frozen=True)
class RateReport:
    """Rates achieved by given precoders (from scratch, eqs 5-11).

    Attributes:
        multicast_bps: C0 (bit/s) these precoders achieve with the demands met by the private
            (and, RS, common) parts: RS min_k R^c_k - sum_k C_k (19d), MU-LP min_k R^c_k, NOMA
            min_k (R_k - R^th_k). Not a valid rate unless ``feasible``: negative (RS, NOMA) when
            the demands cannot be met, and MU-LP's ignores them.
        feasible: every unicast demand met (and C0 >= 0).
        common_rate_bps: min_k R^c_k (RS / MU-LP), else ``None``.
        common_per_user_bps: (K,) R^c_k, else ``None``.
        common_split_bps: (K,) C_k, else ``None``.
        private_bps: (K,) R^p_k (bit/s).
        decoding_order: NOMA's SIC order, else ``None``.
    """

    multicast_bps: float
    feasible: bool
    common_rate_bps: Optional[float]
    common_per_user_bps: Optional[np.ndarray]
    common_split_bps: Optional[np.ndarray]
    private_bps: np.ndarray
    decoding_order: Optional[List[int]]


def evaluate(
    H: Any,
    precoders: Precoders,
    *,
    scheme: str = "rsma",
    power_dbm: float,
    bandwidth_hz: float,
    noise_psd_dbm_hz: float,
    unicast_min_bps: Any,
    csit_error: Any = None,
) -> RateReport:
    """The independent from-scratch rate evaluator (``rates::evaluate``) for any precoders.

    Args:
        H: (K, M) complex channels, as for :func:`solve_slot`.
        precoders: a :class:`Precoders` (``sol.precoders``, or your own: ``common`` (M,),
            needed by "rsma" and "mulp", ``None`` for "noma"; ``private`` (K, M); sqrt(W)).
        scheme, power_dbm, bandwidth_hz, noise_psd_dbm_hz, unicast_min_bps, csit_error: as for
            :func:`solve_slot`. ``power_dbm`` is validated but the precoders' power is not
            checked against it: compare ``precoders.power_w`` with 10^(P/10) mW yourself.

    Returns:
        A :class:`RateReport`.

    Raises:
        InputError: bad shapes or values (``.field`` names the field as the CLI's JSON does:
            ``precoders.common``, ``precoders.private[1]``...).
    """
    Hc = _channels(H)
    k = Hc.shape[0]
    common = None if precoders.common is None else np.ascontiguousarray(precoders.common, dtype=np.complex128)
    private = _channels(precoders.private, "private_precoders")
    doc = json.loads(
        _native.evaluate(
            Hc,
            common,
            private,
            scheme,
            float(power_dbm),
            float(bandwidth_hz),
            float(noise_psd_dbm_hz),
            _vector(unicast_min_bps, k, "unicast_min_bps"),
            None if csit_error is None else _vector(csit_error, k, "csit_error"),
        )
    )
    arr = lambda v: None if v is None else np.asarray(v, dtype=float)  # noqa: E731
    return RateReport(
        multicast_bps=doc["multicast_bps"],
        feasible=doc["feasible"],
        common_rate_bps=doc["common_rate_bps"],
        common_per_user_bps=arr(doc["common_per_user_bps"]),
        common_split_bps=arr(doc["common_split_bps"]),
        private_bps=np.asarray(doc["private_bps"], dtype=float),
        decoding_order=doc["decoding_order"],
    )


@dataclass(frozen=True)
class LatencySlot:
    """One slot of a latency plan: ``multicast_bps`` (``None`` when infeasible), ``status``,
    ``solution`` (a :class:`SlotSolution` when the slot carried model bits, else ``None``) and
    ``post_delivery_power_dbm`` (minimum power of the unicast-only slots after delivery)."""

    index: int
    status: Status
    multicast_bps: Optional[float]
    solution: Optional[SlotSolution]
    post_delivery_power_dbm: Optional[float]


@dataclass(frozen=True)
class LatencyResult:
    """Result of :func:`latency` (eqs 19-22): ``latency_slots`` / ``latency_s`` until the model
    of ``model_bits`` is delivered (``None`` when not within the given slots), the bits
    delivered, and one :class:`LatencySlot` per slot. ``raw`` is the JSON of
    ``rsma-iov downlink latency``."""

    latency_slots: Optional[int]
    latency_s: Optional[float]
    delivered_bits: float
    slots: List[LatencySlot]
    solve_seconds: float
    raw: dict = field(repr=False)


def latency(
    slots: Sequence[Mapping[str, Any]],
    *,
    model_bits: float,
    dt: float,
    scheme: str = "rsma",
    power_dbm: Optional[float] = None,
    bandwidth_hz: Optional[float] = None,
    noise_psd_dbm_hz: Optional[float] = None,
    unicast_min_bps: Any = None,
    starts: Optional[int] = None,
) -> LatencyResult:
    """Multi-slot FEEL latency (eqs 19-22): the fewest slots of length ``dt`` that deliver
    ``model_bits`` by multicast while every slot meets its unicast demands.

    Args:
        slots: one dict per slot with ``"channels"`` ((K, M) complex) and optionally any of
            ``"power_dbm"``, ``"bandwidth_hz"``, ``"noise_psd_dbm_hz"``, ``"unicast_min_bps"``,
            ``"csit_error"`` (the keys of a slot in ``rsma-iov downlink latency``'s JSON).
        model_bits: model size B0 (bits).
        dt: slot length Delta t (s).
        scheme: the scheme of every slot.
        power_dbm, bandwidth_hz, noise_psd_dbm_hz, unicast_min_bps: defaults for slots that
            do not give their own.
        starts: cold starts of the first slot and of a warm slot's fallback (default 2, as
            ``rsma-iov downlink latency``; the other slots start from their neighbour).

    Returns:
        A :class:`LatencyResult`.

    Raises:
        InputError: bad input; ``.field`` is ``slots[i].<name>`` as in the CLI's JSON.
        KeyboardInterrupt: Ctrl-C during the solve: the planner stops before its next slot
            solve (a stop flag), then this raises; nothing is written and no worker is left.
    """
    if len(slots) == 0:
        raise _bad("slots", "needs at least one slot")
    defaults = {
        "power_dbm": power_dbm,
        "bandwidth_hz": bandwidth_hz,
        "noise_psd_dbm_hz": noise_psd_dbm_hz,
        "unicast_min_bps": unicast_min_bps,
    }
    cols: dict = {k: [] for k in ("channels", "power_dbm", "bandwidth_hz", "noise_psd_dbm_hz", "unicast_min_bps", "csit_error")}
    for i, s in enumerate(slots):
        if "channels" not in s:
            raise _bad(f"slots[{i}].channels", "is missing")
        H = _channels(s["channels"], f"slots[{i}].channels")
        k = H.shape[0]
        cols["channels"].append(H)
        for name in ("power_dbm", "bandwidth_hz", "noise_psd_dbm_hz"):
            v = s.get(name, defaults[name])
            if v is None:
                raise _bad(f"slots[{i}].{name}", f"is missing (give it per slot or as {name}=)")
            cols[name].append(float(v))
        u = s.get("unicast_min_bps", defaults["unicast_min_bps"])
        if u is None:
            raise _bad(f"slots[{i}].unicast_min_bps", "is missing")
        cols["unicast_min_bps"].append(_vector(u, k, f"slots[{i}].unicast_min_bps"))
        c = s.get("csit_error")
        cols["csit_error"].append(None if c is None else _vector(c, k, f"slots[{i}].csit_error"))
    out = _native.latency(
        cols["channels"],
        scheme,
        cols["power_dbm"],
        cols["bandwidth_hz"],
        cols["noise_psd_dbm_hz"],
        cols["unicast_min_bps"],
        cols["csit_error"],
        float(model_bits),
        float(dt),
        starts,
    )
    doc = json.loads(out["json"])
    per = []
    for i, sol in enumerate(out["slots"]):
        solution = None if sol is None else _solution(sol)
        feasible = doc["feasible"][i]
        per.append(
            LatencySlot(
                index=i,
                status=solution.status if solution is not None else (Status.CONVERGED if feasible else Status.INFEASIBLE),
                multicast_bps=doc["per_slot_multicast_bps"][i] if feasible else None,
                solution=solution,
                post_delivery_power_dbm=doc["post_delivery_power_dbm"][i],
            )
        )
    return LatencyResult(
        latency_slots=doc["latency_slots"],
        latency_s=doc["latency_s"],
        delivered_bits=doc["delivered_bits"],
        slots=per,
        solve_seconds=doc["solve_seconds"],
        raw=doc,
    )


def channels(
    positions: Any,
    *,
    model: str = "paper",
    antennas: int,
    mu: float = 2.0,
    k_factor: float = 1.0,
    seed: int = 0,
    lv: Sequence[float] = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """Channels h_k from follower positions (eq 13 and richer models).

    The LV at ``lv`` = (x m, y m, heading rad) carries an M-element half-wavelength ULA across
    its heading; follower k at ``positions[k]`` = (x, y) in m. Distances below 1 m are clamped.

    Args:
        positions: (K, 2) array of follower positions (m).
        model: "paper" (eq 13 as printed: d^-mu on every antenna), "ula-los" (d^-mu times the
            ULA response at the geometric bearing), "rayleigh" (d^-mu times CN(0, 1) per
            antenna, seeded) or "rician" (LoS ULA plus CN(0, I), K-factor ``k_factor``, linear).
        antennas: M.
        mu: path-loss exponent (amplitude d^-mu; the paper's value is 2).
        k_factor: Rician K-factor (linear), used by "rician".
        seed: seed of the random models (results are reproducible from it).
        lv: LV pose (x, y, heading).

    Returns:
        (K, M) complex array.
    """
    pos = np.ascontiguousarray(np.asarray(positions, dtype=float))
    if pos.ndim != 2:
        raise _bad("positions", f"needs shape (K, 2), got {pos.shape}")
    x, y, h = (float(v) for v in lv)
    return _native.channels(pos, int(antennas), model, float(mu), float(k_factor), int(seed), (x, y, h))
