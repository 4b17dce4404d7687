"""Horizontal ocean current: constant, linearly sheared, or a bounded first-order Gauss-Markov speed.

Frames and signs
----------------
The current is a velocity V_c = (V_cx, V_cy) [m/s] in the inertial frame of
:mod:`auvsync_core.vehicle_model`, flowing *towards* the angle ``direction``
beta_c [rad] measured from the x axis:

    V_cx = V cos beta_c,  V_cy = V sin beta_c.

Its body-frame components at yaw psi are (Fossen, Handbook of Marine Craft
Hydrodynamics and Motion Control, 2011, Sec. 8.3):

    u_c = V cos(beta_c - psi),  v_c = V sin(beta_c - psi).

Speed models
------------
* ``constant``: V = ``speed``.
* ``gauss_markov``: Fossen (2011), Sec. 8.3.1, V' + mu V = w with white noise
  w, bounded to [``speed_min``, ``speed_max``].  Discretised *about its mean*
  V_0 = ``speed`` on a fixed grid t_k = k dt (the exact discretisation of an
  Ornstein-Uhlenbeck process; discretising V' = -mu V + w as written would
  decay towards 0, a known pitfall):

      V_{k+1} = V_0 + exp(-mu dt) (V_k - V_0) + sigma sqrt((1 - exp(-2 mu dt)) / (2 mu)) n_k,

  clipped to the bounds, with n_k ~ N(0, 1).  The stationary standard
  deviation (before clipping) is sigma / sqrt(2 mu).  V(t) is linear between
  grid points, so it is continuous and bounded on every sample.
  The noise n_k is a function of (seed, k) alone, so the speed at any time
  is a function of the seed and the time alone: a co-simulation, the
  reference simulator, a restored FMU state and the C twin of this module
  agree to the last bit.  It is written down here so that any language can
  reproduce it:

      state = (seed * 2**32 + k) mod 2**64   (k < 2**32 keeps seeds apart)
      u1, u2 = two SplitMix64 draws from state (Steele, Lea, Flood 2014;
               the generator of :mod:`auvsync_core.network`), each in [0, 1)
      n_k = sqrt(-2 log(1 - u1)) cos(2 pi u2)   (Box-Muller, G. E. P. Box,
               M. E. Muller, Ann. Math. Stat. 29 (1958); 1 - u1 is in
               (0, 1], so the log is finite and |n_k| <= 8.58)
* Optional linear shear: V(t, x, y) = V(t) + shear (x cos gamma + y sin gamma),
  gamma = ``shear_direction`` (the speed grows by ``shear`` m/s per metre along
  gamma; the direction beta_c stays the same).

This module imports nothing outside the standard library.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from . import SEED_MAX
from .splitmix import MASK, splitmix

MODELS = ("constant", "gauss_markov")


@dataclass(frozen=True)
class CurrentModel:
    """Parameters of the current (SI units, radians)."""

    #: mean speed V_0 [m/s] (the constant speed for ``constant``)
    speed: float = 0.0
    #: direction beta_c the current flows towards, from the x axis [rad]
    direction: float = 0.0
    #: "constant" or "gauss_markov"
    model: str = "constant"
    #: Gauss-Markov time constant inverse mu [1/s] (Fossen: about 0.01-0.05)
    mu: float = 0.02
    #: Gauss-Markov noise intensity sigma [m/s^1.5] (stationary std sigma / sqrt(2 mu))
    sigma: float = 0.0
    #: Gauss-Markov bounds on the speed [m/s]
    speed_min: float = 0.0
    speed_max: float = 1.0
    #: Gauss-Markov random stream
    seed: int = 0
    #: Gauss-Markov grid interval [s]
    dt: float = 1.0
    #: linear shear: speed gradient [1/s] along ``shear_direction`` [rad]
    shear: float = 0.0
    shear_direction: float = 0.0

    def __post_init__(self) -> None:
        for name in ("speed", "direction", "mu", "sigma", "speed_min", "speed_max", "dt", "shear", "shear_direction"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"current {name} must be a finite number, got {value!r}")
        if self.model not in MODELS:
            raise ValueError(f"current model must be one of {list(MODELS)}, got {self.model!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed <= SEED_MAX:
            raise ValueError(f"current seed must be an integer in 0..{SEED_MAX} (the vehicle FMU holds it in a 32-bit FMI Integer), got {self.seed!r}")
        if self.model == "gauss_markov":
            if not self.mu > 0.0:
                raise ValueError(f"current mu must be > 0, got {self.mu!r}")
            if self.sigma < 0.0:
                raise ValueError(f"current sigma must be >= 0, got {self.sigma!r}")
            if not self.dt > 0.0:
                raise ValueError(f"current dt must be > 0, got {self.dt!r}")
            if not 0.0 <= self.speed_min <= self.speed <= self.speed_max:
                raise ValueError(
                    f"current needs 0 <= speed_min <= speed <= speed_max, got {self.speed_min!r}, {self.speed!r}, {self.speed_max!r}"
                )

    @property
    def still(self) -> bool:
        """True when the current is zero everywhere at all times."""
        return self.speed == 0.0 and self.shear == 0.0 and (self.model == "constant" or self.speed_max == 0.0)


def normal_draw(seed: int, k: int) -> float:
    """n_k ~ N(0, 1) of grid interval k of the stream ``seed`` (the recipe of the module docstring)."""
    state = ((seed << 32) + k) & MASK
    state, u1 = splitmix(state)
    state, u2 = splitmix(state)
    return math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(2.0 * math.pi * u2)


class CurrentField:
    """Evaluates a :class:`CurrentModel` at (t, x, y).

    Keeps the Gauss-Markov grid values computed so far (a memo); the values
    do not depend on it, only the cost of reaching a time does.
    ``state()`` / ``set_state()`` give the latest grid value as plain numbers,
    so a saved FMU state need not replay the process from t = 0.
    """

    def __init__(self, model: CurrentModel):
        self.model = model
        self._grid = {0: model.speed}
        self._top = 0
        if model.model == "gauss_markov":
            a = math.exp(-model.mu * model.dt)
            self._a = a
            self._b = model.sigma * math.sqrt((1.0 - a * a) / (2.0 * model.mu))
        self._cos = math.cos(model.direction)
        self._sin = math.sin(model.direction)
        self._cg = math.cos(model.shear_direction)
        self._sg = math.sin(model.shear_direction)

    def _step(self, k: int, v_k: float) -> float:
        """V_{k+1} from V_k (the grid recursion of the module docstring)."""
        m = self.model
        n_k = normal_draw(m.seed, k)
        v = m.speed + self._a * (v_k - m.speed) + self._b * n_k
        return min(max(v, m.speed_min), m.speed_max)

    def grid_value(self, k: int) -> float:
        """V_k, the speed at t = k dt."""
        if k not in self._grid:
            if k < self._top:  # below a restored state: replay from t = 0
                self._grid = {0: self.model.speed}
                self._top = 0
            v = self._grid[self._top]
            while self._top < k:
                v = self._step(self._top, v)
                self._top += 1
                self._grid[self._top] = v
        return self._grid[k]

    def speed_at(self, t: float) -> float:
        """V(t) [m/s] without shear."""
        m = self.model
        if m.model == "constant":
            return m.speed
        s = t / m.dt
        j = max(0, int(math.floor(s)))
        w = min(max(s - j, 0.0), 1.0)
        v_j = self.grid_value(j)
        return v_j + w * (self.grid_value(j + 1) - v_j)

    def velocity(self, t: float, x=0.0, y=0.0):
        """(V_cx, V_cy) [m/s] at time t and position (x, y) (floats or arrays)."""
        v = self.speed_at(t)
        if self.model.shear != 0.0:
            v = v + self.model.shear * (x * self._cg + y * self._sg)
        return v * self._cos, v * self._sin

    def state(self) -> list:
        """The latest grid index and value (JSON-serialisable)."""
        return [self._top, self._grid[self._top]]

    def set_state(self, state) -> None:
        k, v_k = state
        self._top = int(k)
        self._grid = {self._top: float(v_k)}


def body_components(V_cx, V_cy, psi, ops=None):
    """(u_c, v_c): the current in the body frame at yaw psi (floats, or arrays with ``ops``)."""
    c = math.cos(psi) if ops is None else ops.cos(psi)
    s = math.sin(psi) if ops is None else ops.sin(psi)
    return V_cx * c + V_cy * s, -V_cx * s + V_cy * c
