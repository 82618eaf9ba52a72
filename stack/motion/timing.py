"""Time-parameterised joint paths: toppra under per-joint velocity and acceleration limits.

``time_path`` turns K >= 2 joint-space waypoints into a rest-to-rest ``JointTrajectory``:
a geometric path through every waypoint (a straight line for K = 2, a cubic spline over the
joint-space chord length for K > 2), timed by TOPP-RA (``toppra``) to be as fast as the
limits allow, then sampled densely. The trajectory *is* the cubic Hermite interpolation of
those samples (positions and velocities), so ``JointTrajectory.value`` and the Drake
``PiecewisePolynomial`` from ``systems.trajectory_timer.to_piecewise_polynomial`` are the same
function; the limits are checked on that function exactly (its acceleration is linear on each
sample interval) and the timing is redone with tightened limits if sampling pushed it over.

Units: rad, rad/s, rad/s^2, seconds. Joint order as in ``stack.motion.ur5.JOINT_NAMES``.
"""
from __future__ import annotations

import dataclasses
import logging

import numpy as np
import toppra
import toppra.algorithm
import toppra.constraint
import toppra.interpolator

from stack.io.shared import SharedValue

#: Consecutive waypoints closer than this (rad, max-norm) are merged.
DUPLICATE_TOLERANCE = 1e-9
#: Default maximum spacing of the stored samples (s).
DEFAULT_SAMPLE_DT = 0.01
#: Relative slack allowed on the limits of the sampled (Hermite) trajectory.
LIMIT_SLACK = 1e-6


@dataclasses.dataclass
class JointTrajectory(SharedValue):
    """Joint trajectory stored as samples and read by cubic Hermite interpolation.

    Attributes:
      times: (M,) strictly increasing sample times from 0, s (M = 1 for a zero-length path).
      positions: (M, n) joint positions, rad.
      velocities: (M, n) joint velocities, rad/s (zero at both ends).
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray

    def __post_init__(self):
        self.times = np.asarray(self.times, dtype=float).reshape(-1)
        self.positions = np.asarray(self.positions, dtype=float).reshape(len(self.times), -1)
        self.velocities = np.asarray(self.velocities, dtype=float).reshape(self.positions.shape)
        if len(self.times) == 0:
            raise ValueError("JointTrajectory needs at least one sample")
        if np.any(np.diff(self.times) <= 0.0):
            raise ValueError("JointTrajectory.times must be strictly increasing")

    @property
    def duration(self) -> float:
        """Total time, s (0 for a zero-length path)."""
        return float(self.times[-1] - self.times[0])

    @property
    def start(self) -> np.ndarray:
        return self.positions[0].copy()

    @property
    def end(self) -> np.ndarray:
        return self.positions[-1].copy()

    def _segment(self, t):
        t = np.clip(np.asarray(t, dtype=float), self.times[0], self.times[-1])
        if len(self.times) == 1:
            return t, None
        i = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2)
        return t, i

    def value(self, t) -> np.ndarray:
        """Positions at time(s) t, rad: (n,) for scalar t, (len(t), n) for an array.
        Times outside [0, duration] are clamped (the arm holds its end points)."""
        t, i = self._segment(t)
        if i is None:
            return np.broadcast_to(self.positions[0], np.shape(t) + self.positions.shape[1:]).copy()
        h = (self.times[i + 1] - self.times[i])[..., None]
        s = ((t - self.times[i])[..., None]) / h
        p0, p1 = self.positions[i], self.positions[i + 1]
        v0, v1 = self.velocities[i], self.velocities[i + 1]
        h00 = 2 * s**3 - 3 * s**2 + 1
        h10 = s**3 - 2 * s**2 + s
        h01 = -2 * s**3 + 3 * s**2
        h11 = s**3 - s**2
        return h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1

    def velocity(self, t) -> np.ndarray:
        """Velocities at time(s) t, rad/s; zero outside [0, duration]."""
        t_raw = np.asarray(t, dtype=float)
        t, i = self._segment(t_raw)
        if i is None:
            return np.zeros(np.shape(t) + self.positions.shape[1:])
        h = (self.times[i + 1] - self.times[i])[..., None]
        s = ((t - self.times[i])[..., None]) / h
        p0, p1 = self.positions[i], self.positions[i + 1]
        v0, v1 = self.velocities[i], self.velocities[i + 1]
        d00 = (6 * s**2 - 6 * s) / h
        d10 = 3 * s**2 - 4 * s + 1
        d01 = (-6 * s**2 + 6 * s) / h
        d11 = 3 * s**2 - 2 * s
        v = d00 * p0 + d10 * v0 + d01 * p1 + d11 * v1
        outside = (t_raw < self.times[0]) | (t_raw > self.times[-1])
        return np.where(np.asarray(outside)[..., None], 0.0, v)

    def state_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(value(t), velocity(t))`` for one time t: the same numbers, bit for bit, without
        the array machinery (the task planner asks for them at every simulation step)."""
        t_raw = float(t)
        times = self.times
        if len(times) == 1 or t_raw <= times[0] or t_raw >= times[-1]:
            return self.value(t_raw), self.velocity(t_raw)
        i = int(np.searchsorted(times, t_raw, side="right")) - 1
        h = times[i + 1] - times[i]
        s = (t_raw - times[i]) / h
        # numpy's array power (as value() uses) can differ from Python's in the last bit for s**3
        s2, s3 = s * s, float(np.power(np.array([s]), 3)[0])
        p0, p1 = self.positions[i], self.positions[i + 1]
        v0, v1 = self.velocities[i], self.velocities[i + 1]
        q = ((2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * h * v0 + (-2 * s3 + 3 * s2) * p1
             + (s3 - s2) * h * v1)
        v = ((6 * s2 - 6 * s) / h * p0 + (3 * s2 - 4 * s + 1) * v0 + (-6 * s2 + 6 * s) / h * p1
             + (3 * s2 - 2 * s) * v1)
        return q, v

    def max_abs_velocity_acceleration(self):
        """Exact per-joint maxima of |velocity| and |acceleration| of the interpolant, (n,) each."""
        if len(self.times) == 1:
            z = np.zeros(self.positions.shape[1])
            return z, z.copy()
        return _hermite_maxima(self.times, self.positions, self.velocities)


def _hermite_maxima(times, positions, velocities):
    h = np.diff(times)[:, None]
    dp = np.diff(positions, axis=0)
    v0, v1 = velocities[:-1], velocities[1:]
    a0 = (6 * dp - h * (4 * v0 + 2 * v1)) / h**2           # acceleration at interval start
    a1 = (-6 * dp + h * (2 * v0 + 4 * v1)) / h**2          # and end (linear in between)
    a_max = np.maximum(np.abs(a0), np.abs(a1)).max(axis=0)
    v_max = np.abs(velocities).max(axis=0)
    # Velocity is quadratic on an interval: an interior extremum where the acceleration is 0.
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = -a0 * h / (a1 - a0)
        inside = (a0 * a1 < 0) & (tau > 0) & (tau < h)
        v_ext = v0 + a0 * tau + 0.5 * (a1 - a0) / h * tau**2
    if np.any(inside):
        v_max = np.maximum(v_max, np.where(inside, np.abs(v_ext), 0.0).max(axis=0))
    return v_max, a_max


def _as_limit(x, n: int, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},) (one limit per joint), got {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise ValueError(f"{name} must be finite and positive for every joint, got {arr}")
    return arr


def _rest_trajectory(q: np.ndarray) -> JointTrajectory:
    return JointTrajectory(np.zeros(1), q[None].copy(), np.zeros((1, q.size)))


def time_path(waypoints, v_max, a_max, *, gridpoints=None,
              sample_dt: float = DEFAULT_SAMPLE_DT) -> JointTrajectory:
    """Fastest rest-to-rest trajectory along a joint path through ``waypoints``.

    Args:
      waypoints: (K, n) joint positions, rad, K >= 2 (n = 6 for the UR5). K = 2 gives a
        straight line in joint space; K > 2 a not-a-knot cubic spline through every waypoint
        over the cumulative joint-space chord length (it may bulge a little between
        waypoints). Consecutive duplicates are merged; if all coincide the result has
        duration 0.
      v_max: (n,) velocity limits, rad/s, positive (a scalar is broadcast).
      a_max: (n,) acceleration limits, rad/s^2, positive (a scalar is broadcast).
      gridpoints: number of evenly spaced toppra grid points along the path (>= 2), or None
        for toppra's own proposal (at least 100, denser where the path curves); the
        waypoints are always added to the grid.
      sample_dt: maximum spacing of the stored samples, s.
    Returns:
      A ``JointTrajectory`` starting and ending at rest at the first and last waypoints,
      whose velocity and acceleration stay within the limits.
    Raises:
      ValueError: bad shapes, non-finite waypoints, or non-positive limits.
      RuntimeError: toppra found no parameterisation (try more ``gridpoints``, check that the
        waypoints are not wildly far apart, or relax the limits).
    """
    Q = np.asarray(waypoints, dtype=float)
    if Q.ndim != 2 or Q.shape[0] < 2 or Q.shape[1] < 1:
        raise ValueError(f"waypoints must have shape (K, n) with K >= 2, got {Q.shape}")
    if not np.all(np.isfinite(Q)):
        raise ValueError("waypoints must be finite (no NaN or inf)")
    n = Q.shape[1]
    v_lim = _as_limit(v_max, n, "v_max")
    a_lim = _as_limit(a_max, n, "a_max")
    if gridpoints is not None and (int(gridpoints) != gridpoints or gridpoints < 2):
        raise ValueError(f"gridpoints must be an integer >= 2 or None, got {gridpoints!r}")
    if not sample_dt > 0:
        raise ValueError(f"sample_dt must be positive, got {sample_dt!r}")

    keep = np.concatenate([[True], np.abs(np.diff(Q, axis=0)).max(axis=1) > DUPLICATE_TOLERANCE])
    Q = Q[keep]
    if len(Q) == 1:
        return _rest_trajectory(Q[0])

    scale = 1.0
    for _ in range(5):
        traj = _toppra(Q, v_lim * scale, a_lim * scale, gridpoints, sample_dt)
        v_peak, a_peak = traj.max_abs_velocity_acceleration()
        ratio = max(np.max(v_peak / v_lim), np.max(a_peak / a_lim))
        if ratio <= 1.0 + LIMIT_SLACK:
            return traj
        scale *= 0.999 / ratio
    raise RuntimeError(
        f"time_path: the sampled trajectory still exceeds the limits by {ratio - 1:.2%} after "
        "retiming; pass more gridpoints or a smaller sample_dt")


def _toppra(Q, v_lim, a_lim, gridpoints, sample_dt) -> JointTrajectory:
    chord = np.linalg.norm(np.diff(Q, axis=0), axis=1)
    ss = np.concatenate([[0.0], np.cumsum(chord)])
    path = toppra.SplineInterpolator(ss, Q)        # 2 points: a straight line
    constraints = [
        toppra.constraint.JointVelocityConstraint(v_lim),
        toppra.constraint.JointAccelerationConstraint(
            a_lim, discretization_scheme=toppra.constraint.DiscretizationType.Interpolation),
    ]
    if gridpoints is None:
        grid = toppra.interpolator.propose_gridpoints(path)
    else:
        grid = np.linspace(ss[0], ss[-1], int(gridpoints))
    # Waypoints on the grid, so that they are samples of the result (passed exactly).
    grid = np.unique(np.concatenate([grid, ss]))
    grid = grid[np.concatenate([[True], np.diff(grid) > 1e-9 * max(1.0, ss[-1])])]
    grid[-1] = ss[-1]
    # toppra logs a warning on failure; we raise instead, so keep its logger quiet.
    logger = logging.getLogger("toppra")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        instance = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid,
                                           parametrizer="ParametrizeConstAccel")
        timed = instance.compute_trajectory(0.0, 0.0)
    finally:
        logger.setLevel(level)
    if timed is None:
        raise RuntimeError(
            "time_path: toppra could not parameterise the path (infeasible or numerically "
            "ill-posed); try more gridpoints, remove near-duplicate waypoints, or relax the "
            "limits")
    t_grid = np.asarray(timed._ts, dtype=float)     # times of toppra's grid points
    pieces = [t_grid[:1]]
    for t0, t1 in zip(t_grid[:-1], t_grid[1:]):
        m = max(1, int(np.ceil((t1 - t0) / sample_dt)))
        pieces.append(np.linspace(t0, t1, m + 1)[1:])
    times = np.concatenate(pieces)
    times = times[np.concatenate([[True], np.diff(times) > 1e-12])]
    positions = np.asarray(timed(times, 0), dtype=float)
    velocities = np.asarray(timed(times, 1), dtype=float)
    positions[0], positions[-1] = Q[0], Q[-1]
    velocities[0] = velocities[-1] = 0.0
    return JointTrajectory(times - times[0], positions, velocities)
