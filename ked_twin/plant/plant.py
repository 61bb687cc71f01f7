"""The plant: recordings of "the real machine", an implementation of the spec of its own.

It reads MODEL.md, machine.yaml and EFFECTS.md afresh and shares no code with the twin
(ked_twin.model, ked_twin.analysis, ked_twin.close_loop): its own cam law and element laws
(kernel.py), friction regularized as tanh(v / v_s), a fixed-step RK4 on the full 10-state ODE
with a step set by the stiffest friction slope, the steady state reached by a transient from
the rigid kinematic state (accelerated by minimal polynomial extrapolation of cycle-end
states, accepted only once plain cycles repeat), and a sensor: white noise, a DAQ clock, a
tachometer with an optional mounting offset and trigger jitter, a random start in a cycle.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import kernel as K  # noqa: N812
from .effects import Applied, apply, normalize, sensor
from .spec import PlantMachine, load

EPOCH = 1_765_000_000.0  # s: stamps look like wall-clock times
ACCEL_TOPIC = "/rocker/accel"
TACHO_TOPIC = "/camshaft/tacho"
ACCEL_TYPE = "sensor_msgs/msg/Imu"
TACHO_TYPE = "sensor_msgs/msg/TimeReference"
TWO_PI = 2.0 * math.pi
RK4_REAL_LIMIT = 2.785  # h*lambda on the negative real axis where classical RK4 is stable
MESHING_ANGLES = ("upstream", "pulley")


@dataclass(frozen=True)
class PlantConfig:
    """How a recording is made.

    rpm, cycles: one speed (rpm) and the number of whole cycles recorded; or `segments`, a
    sequence of (rpm, cycles), each warmed up to its own steady state, with pause_s seconds
    between them during which no sample is recorded. fs: DAQ rate (Hz). Sensor noise: white,
    noise_std m/s^2 if given, else noise_rel times the signal's rms. Tachometer: fires when
    alpha2 rises through 2*pi*k + tacho_offset_deg, plus Gaussian jitter (tacho_jitter_s, s).
    v_s: friction regularization (rad/s). tol: the steady state is accepted when plain
    cycles' rocker accelerations repeat within tol (rms, relative; two consecutive pairs),
    within max_warmup_cycles cycles (else the recording says converged=False). step_factor scales
    the integration step (1: the stability-limited step; 0.5 halves it).
    meshing_angle: belt_meshing's "angle of its driving pulley" on element 4: "pulley" is the
    follower pulley's own angle beta3, "upstream" that angle reduced to the rocker axis
    (tau_b*beta3); elements 1 and 2 use alpha0 and alpha1 either way. meshing_rate: ddelta
    gains the error's rate as well (delta(t) gains it, so its rate does too).
    """

    rpm: float = 160.0
    cycles: int = 10
    fs: float = 5000.0
    noise_rel: float = 0.01
    noise_std: float | None = None
    tacho_jitter_s: float = 5e-6
    v_s: float = 1e-3
    seed: int | None = 0
    tacho_offset_deg: float = 0.0
    segments: tuple[tuple[float, int], ...] | None = None
    pause_s: float = 1.0
    tol: float = 5e-4
    max_warmup_cycles: int = 240
    step_factor: float = 1.0
    meshing_angle: str = "pulley"
    meshing_rate: bool = True
    epoch: float | None = None   # s, stamp of the first sample; None: EPOCH + a random offset

    def parts(self) -> tuple[tuple[float, int], ...]:
        """The (rpm, cycles) of each part of the recording."""
        if self.segments:
            return tuple((float(r), int(c)) for r, c in self.segments)
        return ((float(self.rpm), int(self.cycles)),)


@dataclass
class PlantRecording:
    """A recording as the sensors see it (seconds, m/s^2), plus the truth behind it."""

    t: np.ndarray       # s, sample instants (stamps)
    a_t: np.ndarray     # m/s^2, tangential acceleration at radius R_a, with noise
    tacho: np.ndarray   # s, tachometer pulse instants
    source: str = ""
    notes: list[str] = field(default_factory=list)
    # truth, never written to a bag
    rpm: tuple[float, ...] = ()
    effects: tuple[dict, ...] = ()
    converged: bool = True
    cycle_to_cycle: float = 0.0            # worst part's plain cycle-to-cycle change
    warmup_cycles: tuple[int, ...] = ()
    phase_frac: tuple[float, ...] = ()     # where in its cycle each part starts (0..1)
    noise_std: float = 0.0                 # m/s^2, as applied
    clean: np.ndarray | None = None        # m/s^2, a_t without noise
    part_of_sample: np.ndarray | None = None

    @property
    def fs(self) -> float:
        """Sample rate (Hz) from the stamps: the median interval."""
        return float(1.0 / np.median(np.diff(self.t)))

    def cycle_speeds_rpm(self) -> np.ndarray:
        """Camshaft speed of each whole cycle between consecutive pulses (rpm)."""
        return 60.0 / np.diff(self.tacho)


def _pack(m: PlantMachine, rpm: float, v_s: float, meshing_angle: str = "pulley",
          meshing_rate: bool = True) -> np.ndarray:
    if not (math.isfinite(rpm) and rpm > 0):
        raise ValueError(f"rpm must be > 0, got {rpm!r}")
    if not v_s > 0:
        raise ValueError(f"v_s must be > 0, got {v_s!r}")
    if meshing_angle not in MESHING_ANGLES:
        raise ValueError(f"meshing_angle must be one of {MESHING_ANGLES}")
    P = np.zeros(K.N_P)
    P[[K.P_J1, K.P_J2, K.P_J3, K.P_J4, K.P_J5]] = m.J1, m.J2, m.J3, m.J4, m.J5
    P[[K.P_K1, K.P_K2, K.P_K3L, K.P_K3H, K.P_K4, K.P_K5]] = (m.k1, m.k2, m.k3_low, m.k3_high,
                                                           m.k4, m.k5)
    P[K.P_Q], P[K.P_TAUB] = m.q, m.tau_b
    P[[K.P_G1, K.P_G2, K.P_G3, K.P_G4]] = m.g1, m.g2, m.g3, m.g4
    P[[K.P_MFB1, K.P_MFB2, K.P_MFB4]] = m.Mfb1, m.Mfb2, m.Mfb4
    P[[K.P_MF1, K.P_MF2, K.P_MF3, K.P_MF4]] = m.Mf1, m.Mf2, m.Mf3, m.Mf4
    P[K.P_OMEGA] = TWO_PI * rpm / 60.0
    P[K.P_VS] = v_s
    P[K.P_MESH_ANGLE] = 1.0 if meshing_angle == "pulley" else 0.0
    P[K.P_MESH_RATE] = 1.0 if meshing_rate else 0.0
    return P


def cam_table(m: PlantMachine) -> np.ndarray:
    """The cam law of m as the kernel's segment table (rad)."""
    kinds = {"dwell": K.SEG_DWELL, "modified_trapezoid": K.SEG_MODTRAP}
    return np.array([[math.radians(s.from_deg), math.radians(s.to_deg), kinds[s.type],
                      s.lift_from, s.lift_to] for s in m.cam_law])


def cam_law(m: PlantMachine, alpha2: np.ndarray, effects: Any = ()) -> tuple[np.ndarray, ...]:
    """B (rad), tau_c (-) and dtau_c (1/rad) at camshaft angles alpha2 (rad)."""
    ap = apply(m, effects)
    seg = cam_table(ap.machine)
    a = np.atleast_1d(np.asarray(alpha2, dtype=float))
    out = np.array([K.cam(x, seg, ap.fx) for x in a]).reshape(-1, 3)
    return out[:, 0], out[:, 1], out[:, 2]


def accelerations(machine: PlantMachine | None, rpm: float, effects: Any, t: float,
                  state: np.ndarray, v_s: float = 1e-3, meshing_angle: str = "pulley",
                  meshing_rate: bool = True) -> np.ndarray:
    """The plant's right-hand side at one point: ddq (5,), rad/s^2, at time t (s) and
    state [alpha1, alpha2, beta3, gamma4, gamma5, rates] (rad, rad/s)."""
    ap = apply(machine if machine is not None else load(), effects)
    P = _pack(ap.machine, rpm, v_s, meshing_angle, meshing_rate)
    return K.accelerations(float(t), np.asarray(state, dtype=float), P,
                           cam_table(ap.machine), ap.fx)


def linear_frequencies(machine: PlantMachine | None = None, k3: str | float = "high",
                       tau_c: float | None = None) -> np.ndarray:
    """Natural frequencies (Hz, ascending) of MODEL.md's simplified linear model.

    No damping, backlash or friction; ground-k1-J1-k2-J2-k3-J3-k4-J4-k5-J5 reduced to the
    rocker axis with a constant coupling ratio tau_c (default: the mean |tau_c| over the
    rises and returns); k3: "low", "high" or N m/rad.
    """
    m = machine if machine is not None else load()
    if tau_c is None:
        _, tc, _ = cam_law(m, np.linspace(0.0, TWO_PI, 36000, endpoint=False))
        tau_c = float(np.abs(tc[tc != 0]).mean())
    k3v = {"low": m.k3_low, "high": m.k3_high}[k3] if isinstance(k3, str) else float(k3)
    rc, rf = (tau_c * m.tau_b) ** 2, m.tau_b ** 2
    J = np.array([m.J1 / rc, m.J2 / rc, m.J3 / rf, m.J4, m.J5])
    k = np.array([m.k1 / rc, m.k2 / rc, k3v / rf, m.k4, m.k5])
    Kmat = np.diag(k + np.append(k[1:], 0.0)) - np.diag(k[1:], 1) - np.diag(k[1:], -1)
    Minv = 1.0 / np.sqrt(J)
    w2 = np.linalg.eigvalsh(Kmat * np.outer(Minv, Minv))
    return np.sqrt(np.maximum(w2, 0.0)) / TWO_PI


def stable_step(m: PlantMachine, fx: np.ndarray, v_s: float, seg: np.ndarray) -> float:
    """Largest RK4 step (s) kept stable by the stiffest friction slope (tanh at v = 0).

    The velocity Jacobian is bounded by every friction at its steepest (M/v_s) and every
    element at max(c, Mfb/v_s); its largest eigenvalue, mass-normalized, sets h.
    """
    tc = np.abs(np.array([K.cam(x, seg, fx)[1] for x in np.linspace(0, TWO_PI, 721)])).max()
    load = sum(r[1] for r in fx if r[0] == K.FX_LOAD)
    Mi = np.array([m.J1, m.J2, m.J3, m.J4, m.J5])
    worst = 0.0
    for sgn in (1.0, -1.0):
        D = np.diag([m.Mf1, m.Mf2, m.Mf3, m.Mf4, load]) / v_s
        els = [
            (np.array([-1.0, 0, 0, 0, 0]), max(m.q * m.k1, m.Mfb1 / v_s)),
            (np.array([1.0, -1, 0, 0, 0]), max(m.q * m.k2, m.Mfb2 / v_s)),
            (np.array([0, sgn * tc, -1.0, 0, 0]), m.q * max(m.k3_high, m.k3_low)),
            (np.array([0, 0, m.tau_b, -1.0, 0]), max(m.q * m.k4, m.Mfb4 / v_s)),
            (np.array([0, 0, 0, 1.0, -1.0]), m.q * m.k5),
        ]
        for a, c in els:
            D = D + c * np.outer(a, a)
        S = D / np.sqrt(np.outer(Mi, Mi))
        worst = max(worst, float(np.max(np.linalg.eigvalsh(S))))
    return 2.0 / worst  # margin 0.72 below RK4_REAL_LIMIT


class _Shaft:
    """One machine at one speed, integrated cycle by cycle (state reduced by 2*pi a cycle)."""

    def __init__(self, ap: Applied, rpm: float, v_s: float, step_factor: float,
                 tacho_offset_deg: float, meshing_angle: str, meshing_rate: bool):
        self.ap = ap
        self.P = _pack(ap.machine, rpm, v_s, meshing_angle, meshing_rate)
        self.seg = cam_table(ap.machine)
        self.fx = ap.fx
        for r in self.fx:
            if r[0] == K.FX_RIPPLE and r[2] != round(r[2]):
                raise ValueError("input_speed_ripple.order must be an integer")
        self.T = 60.0 / rpm
        h = stable_step(ap.machine, self.fx, v_s, self.seg) * step_factor
        self.n = max(math.ceil(self.T / h), 16)
        self.h = self.T / self.n
        self.off = math.radians(tacho_offset_deg)

    def rigid(self) -> np.ndarray:
        """The rigid kinematic state at t = 0."""
        a0, v0 = K.input_motion(0.0, self.P, self.fx)
        B, tc, _ = K.cam(a0, self.seg, self.fx)
        tb = self.ap.machine.tau_b
        return np.array([a0, a0, B, tb * B, tb * B, v0, v0, tc * v0, tb * tc * v0,
                         tb * tc * v0])

    def cycle(self, y: np.ndarray, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance y (in place) one cycle; samples at ts (s from the cycle start) and the
        tachometer instants; the end state is reduced by 2*pi on alpha1 and alpha2."""
        out = np.empty((ts.size, 15))
        cross = np.empty(4)
        nc = K.advance(y, 0.0, self.h, self.n, self.P, self.seg, self.fx, ts, out, self.off,
                       cross)
        y[0] -= TWO_PI
        y[1] -= TWO_PI
        return out, cross[:nc].copy()


@dataclass(frozen=True)
class Steady:
    """The result of a warm-up: state at a cycle start (t = 0 mod T), and how it went."""

    y: np.ndarray
    converged: bool
    cycle_to_cycle: float
    cycles: int
    tacho_phase: float   # s after the cycle start where the tachometer fires


def _mpe(X: np.ndarray) -> tuple[np.ndarray, float, float] | None:
    """Minimal polynomial extrapolation of the sequence of states X (n_states, k+2).

    Returns (limit estimate, relative residual of the fitted recurrence, length of the jump
    relative to the last difference), both in a norm scaled per state component.
    (With k close to the 10 states the residual is small whatever the sequence: only the
    jump tells a useful extrapolation from a wild one.)
    """
    U = np.diff(X, axis=1)
    scale = np.max(np.abs(U), axis=1)
    scale[scale == 0] = 1.0
    Us = U / scale[:, None]
    k = Us.shape[1] - 1
    c, *_ = np.linalg.lstsq(Us[:, :k], -Us[:, k], rcond=1e-10)
    c = np.append(c, 1.0)
    tot = c.sum()
    if not np.isfinite(tot) or abs(tot) < 1e-8:
        return None
    s = X[:, :k + 1] @ (c / tot)
    last = np.linalg.norm(Us[:, k])
    resid = float(np.linalg.norm(Us @ c) / max(last, 1e-300))
    jump = float(np.linalg.norm((s - X[:, -1]) / scale) / max(last, 1e-300))
    return s, resid, jump


def _warm_up(sh: _Shaft, tol: float, max_cycles: int, fine_tol: float = 5e-5,
             fine_cycles: int = 30, m_grid: int = 256, k_mpe: int = 8, plain_first: int = 3,
             confirm: int = 2, max_jump: float = 60.0) -> Steady:
    """Transient from the rigid kinematic state, accelerated by MPE of cycle-end states.

    The state is accepted (converged) once `confirm` consecutive pairs of plain cycles
    repeat within tol (rms of the rocker acceleration, relative); the warm-up then goes on
    for at most fine_cycles more, until they repeat within fine_tol (a cycle-to-cycle change
    c leaves the state about c / (1 - rho) from its limit, rho the slowest mode's decay a
    cycle). An extrapolation that jumps further than max_jump last differences is not used.
    """
    y = sh.rigid()
    grid = np.arange(m_grid) * (sh.T / m_grid)
    hist = [y.copy()]
    prev = None
    c2c = math.inf
    good = fine_good = 0
    phase = 0.0
    accepted: Steady | None = None
    for n in range(1, max_cycles + 1):
        out, cr = sh.cycle(y, grid)
        if cr.size:
            phase = float(cr[0])
        acc = out[:, 14]
        if not np.all(np.isfinite(y)):
            raise RuntimeError("plant integration diverged (non-finite state)")
        if prev is not None:
            c2c = float(np.sqrt(np.mean((acc - prev) ** 2) / max(np.mean(prev ** 2), 1e-30)))
            good = good + 1 if c2c < tol else 0
            fine_good = fine_good + 1 if c2c < fine_tol else 0
            if good >= confirm and (accepted is None or c2c <= accepted.cycle_to_cycle):
                accepted = Steady(y.copy(), True, c2c, n, phase)
            if accepted is not None and (fine_good >= confirm
                                         or n - accepted.cycles >= fine_cycles):
                break
        prev = acc
        hist.append(y.copy())
        if len(hist) >= k_mpe + 2 and n >= plain_first:
            r = _mpe(np.array(hist).T)
            if r is not None and np.all(np.isfinite(r[0])) and r[2] < max_jump:
                y[:] = r[0]
                prev = None
                good = fine_good = 0
                hist = [y.copy()]
            else:
                hist = hist[-(k_mpe // 2):]
    if accepted is None:
        return Steady(y.copy(), False, c2c, max_cycles, phase)
    return Steady(accepted.y, True, accepted.cycle_to_cycle, n, accepted.tacho_phase)


def _effects_key(effects: Any) -> tuple:
    return tuple((e.name, e.items) for e in normalize(effects))


@functools.lru_cache(maxsize=48)
def _steady_cached(m: PlantMachine, rpm: float, fkey: tuple, v_s: float, step_factor: float,
                   tol: float, max_cycles: int, off_deg: float, mesh_angle: str,
                   mesh_rate: bool) -> tuple[_Shaft, Steady]:
    effs = [{"name": n, "parameters": dict(items)} for n, items in fkey]
    sh = _Shaft(apply(m, effs), rpm, v_s, step_factor, off_deg, mesh_angle, mesh_rate)
    return sh, _warm_up(sh, tol, max_cycles)


def steady_state(rpm: float, effects: Any = (), machine: PlantMachine | None = None,
                 v_s: float = 1e-3, tol: float = 5e-4, max_warmup_cycles: int = 240,
                 step_factor: float = 1.0, tacho_offset_deg: float = 0.0,
                 meshing_angle: str = "pulley", meshing_rate: bool = True
                 ) -> tuple[_Shaft, Steady]:
    """Warm the machine up at rpm from the rigid kinematic state (cached per arguments)."""
    m = machine if machine is not None else load()
    return _steady_cached(m, float(rpm), _effects_key(effects), float(v_s), float(step_factor),
                          float(tol), int(max_warmup_cycles), float(tacho_offset_deg),
                          meshing_angle, bool(meshing_rate))


@dataclass(frozen=True)
class SteadyCycle:
    """One noise-free steady cycle from the tachometer instant (n points over the period)."""

    t: np.ndarray          # s from the tachometer pulse
    ddgamma5: np.ndarray   # rad/s^2, rocker angular acceleration
    a_t: np.ndarray        # m/s^2, what the accelerometer senses (gravity if an effect says)
    gamma5: np.ndarray     # rad
    alpha2: np.ndarray     # rad, camshaft angle (mod 2*pi)
    dalpha2: np.ndarray    # rad/s, camshaft speed
    period: float          # s
    converged: bool
    cycle_to_cycle: float
    warmup_cycles: int


def steady_cycle(rpm: float, effects: Any = (), machine: PlantMachine | None = None,
                 n: int = 720, t: np.ndarray | None = None, **options: Any) -> SteadyCycle:
    """The plant's steady cycle at rpm: rocker acceleration at t_k = k*T/n after the pulse.

    t: instead, these instants (s after the pulse, any order, folded into one period).
    options: v_s, tol, max_warmup_cycles, step_factor, tacho_offset_deg, meshing_angle,
    meshing_rate (as in PlantConfig).
    """
    sh, st = steady_state(rpm, effects, machine, **options)
    _, cr = sh.cycle(st.y.copy(), np.empty(0))  # this very cycle's pulse
    phase = float(cr[0]) if cr.size else st.tacho_phase
    rel = np.arange(n) * (sh.T / n) if t is None else np.mod(np.asarray(t, float), sh.T)
    order = np.argsort(rel, kind="stable")
    ts = phase + rel[order]
    out = np.empty((ts.size, 15))
    out[order] = _record(sh, st.y.copy(), ts)[0]
    return SteadyCycle(t=rel, ddgamma5=out[:, 14],
                       a_t=sensor(sh.ap, out[:, 4], out[:, 14]), gamma5=out[:, 4],
                       alpha2=np.mod(out[:, 1], TWO_PI), dalpha2=out[:, 6], period=sh.T,
                       converged=st.converged, cycle_to_cycle=st.cycle_to_cycle,
                       warmup_cycles=st.cycles)


def _record(sh: _Shaft, y: np.ndarray, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Run from y (a cycle start, t = 0) past max(ts): samples at ts and tachometer instants."""
    ncyc = math.floor(ts[-1] / sh.T) + 1 if ts.size else 1
    out = np.empty((ts.size, 15))
    pulses = []
    for c in range(ncyc):
        t0 = c * sh.T
        lo = np.searchsorted(ts, t0, side="left")
        hi = np.searchsorted(ts, t0 + sh.T, side="left") if c < ncyc - 1 else ts.size
        o, cr = sh.cycle(y, ts[lo:hi] - t0)
        out[lo:hi] = o
        pulses.extend(cr + t0)
    return out, np.array(pulses)


def simulate(cfg: PlantConfig, effects: Any = (), machine: PlantMachine | None = None
             ) -> PlantRecording:
    """One recording of machine (default: machine.yaml) with effects, made as cfg says."""
    m = machine if machine is not None else load()
    effs = normalize(effects)
    rng = np.random.default_rng(cfg.seed)
    if not cfg.fs > 0:
        raise ValueError(f"fs must be > 0, got {cfg.fs!r}")
    ts_all, a_all, g5_all, tacho_all, part_all = [], [], [], [], []
    t_next = 0.0
    conv, c2cs, wcyc, phases = True, [], [], []
    parts = cfg.parts()
    for ip, (rpm, cycles) in enumerate(parts):
        if cycles < 1:
            raise ValueError(f"cycles must be >= 1, got {cycles}")
        sh, st = steady_state(rpm, effs, m, v_s=cfg.v_s, tol=cfg.tol,
                              max_warmup_cycles=cfg.max_warmup_cycles,
                              step_factor=cfg.step_factor,
                              tacho_offset_deg=cfg.tacho_offset_deg,
                              meshing_angle=cfg.meshing_angle, meshing_rate=cfg.meshing_rate)
        conv = conv and st.converged
        c2cs.append(st.cycle_to_cycle)
        wcyc.append(st.cycles)
        T = sh.T
        f_start, f_end = rng.uniform(0.05, 0.95, 2)
        phases.append(1.0 - f_start)
        begin = st.tacho_phase + T - f_start * T      # f_start of a cycle before a pulse
        end = st.tacho_phase + (cycles + 1) * T + f_end * T
        ts = begin + np.arange(math.floor((end - begin) * cfg.fs) + 1) / cfg.fs
        out, pulses = _record(sh, st.y.copy(), ts)
        pulses = pulses + rng.normal(0.0, cfg.tacho_jitter_s, pulses.size) \
            if cfg.tacho_jitter_s > 0 else pulses
        pulses = pulses[(pulses >= ts[0]) & (pulses <= ts[-1])]
        shift = t_next - ts[0]
        ts_all.append(ts + shift)
        a_all.append(sensor(sh.ap, out[:, 4], out[:, 14]))
        g5_all.append(out[:, 4])
        tacho_all.append(pulses + shift)
        part_all.append(np.full(ts.size, ip))
        t_next = ts[-1] + shift + (cfg.pause_s if ip < len(parts) - 1 else 0.0)
    clean = np.concatenate(a_all)
    std = float(cfg.noise_std) if cfg.noise_std is not None else \
        float(cfg.noise_rel * np.sqrt(np.mean(clean ** 2)))
    noisy = clean + rng.normal(0.0, std, clean.size) if std > 0 else clean.copy()
    offset = cfg.epoch if cfg.epoch is not None else EPOCH + rng.uniform(0.0, 1e5)
    names = "+".join(e.name for e in effs) or "nominal"
    speeds = "/".join(f"{r:.3f}" for r, _ in parts)
    return PlantRecording(
        t=np.concatenate(ts_all) + offset, a_t=noisy, tacho=np.concatenate(tacho_all) + offset,
        source=f"plant rpm={speeds} seed={cfg.seed} {names}", notes=[],
        rpm=tuple(r for r, _ in parts),
        effects=tuple({"name": e.name, "parameters": e.parameters} for e in effs),
        converged=conv, cycle_to_cycle=max(c2cs), warmup_cycles=tuple(wcyc),
        phase_frac=tuple(phases), noise_std=std, clean=clean,
        part_of_sample=np.concatenate(part_all))
