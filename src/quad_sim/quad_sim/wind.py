"""Wind: a constant vector plus seeded gusts, in the ``map`` frame (ENU), ROS-free.

Each gust component is a first-order Gauss-Markov (Ornstein-Uhlenbeck) process with standard
deviation ``sigma`` and correlation time ``tau``: ``dg = -g / tau dt + sigma sqrt(2 / tau) dW``.
It is advanced with its exact discretization, so any sequence of query times gives a sample of
the same process: ``g(t + h) = g(t) e^(-h/tau) + sigma sqrt(1 - e^(-2h/tau)) n``, n ~ N(0, 1).
The first query draws the gusts from the stationary distribution N(0, sigma^2).

Determinism: the same seed and the same sequence of query times give the same velocities. Time
only goes forward: a query earlier than the previous one raises ValueError; a repeated time
returns the same value.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from quad_common.config_field import config_field, validate

#: Normal deviates drawn from the generator at a time (amortizes the generator's call cost).
_BLOCK = 1024


@dataclass(frozen=True)
class WindConfig:
    """Wind of one vehicle: constant part, gust statistics and seed."""

    mean_W: tuple[float, float, float] = config_field(
        (0.0, 0.0, 0.0), 'm/s; map ENU', 'constant wind velocity (the direction the air moves to)')
    gust_std_mps: tuple[float, float, float] = config_field(
        (0.0, 0.0, 0.0), 'm/s',
        'stationary standard deviation of the gusts per axis E, N, U; 0 turns an axis off',
        ge=0.0)
    gust_tau_s: float = config_field(2.0, 's', 'correlation time of the gusts', gt=0.0)
    seed: int = config_field(0, '1', 'seed of the gust generator (numpy default_rng)',
                             integer=True, ge=0)

    def __post_init__(self) -> None:
        validate(self)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> WindConfig:
        """Config from a mapping of field names; ValueError naming an unknown key."""
        known = {f.name for f in fields(cls)}
        for key in values:
            if key not in known:
                raise ValueError(f'{key}: unknown wind parameter (known: '
                                 f'{", ".join(sorted(known))})')
        return cls(**dict(values))

    def to_mapping(self) -> dict[str, Any]:
        """Field names to plain numbers and lists."""
        return {key: list(value) if isinstance(value, tuple) else value
                for key, value in asdict(self).items()}


class WindModel:
    """Wind velocity at the vehicle [m/s; map ENU] as a function of simulated time."""

    def __init__(self, config: WindConfig | None = None,
                 rng: np.random.Generator | None = None) -> None:
        """Wind of ``config``; ``rng``, if given, draws the gusts instead of a generator seeded
        with ``config.seed`` (for a simulator that spawns one stream per model from one seed).
        """
        self.config = config if config is not None else WindConfig()
        self._rng = rng if rng is not None else np.random.default_rng(self.config.seed)
        self._mean = self.config.mean_W
        self._std = self.config.gust_std_mps
        self._gusty = any(s > 0.0 for s in self._std)
        self._t_s: float | None = None
        self._gust = [0.0, 0.0, 0.0]
        self._normals: list[float] = []
        self._cached_h = -1.0
        self._decay = 1.0
        self._spread = 0.0

    @property
    def time_s(self) -> float | None:
        """Time of the last query [s], or None before the first."""
        return self._t_s

    def _normal(self) -> float:
        if not self._normals:
            self._normals = self._rng.standard_normal(_BLOCK).tolist()
            self._normals.reverse()
        return self._normals.pop()

    def velocity_W(self, t_s: float) -> np.ndarray:
        """Wind velocity at time t_s [s] (mean plus gusts) [m/s; map ENU], shape (3,)."""
        return np.array(self.velocity_tuple_W(t_s))

    def velocity_tuple_W(self, t_s: float) -> tuple[float, float, float]:
        """``velocity_W`` as a tuple of floats (cheaper in a 1 kHz loop)."""
        t_s = float(t_s)
        if not math.isfinite(t_s):
            raise ValueError(f't_s: must be finite, got {t_s!r}')
        std = self._std
        gust = self._gust
        if self._t_s is None:
            if self._gusty:
                for i in range(3):
                    gust[i] = std[i] * self._normal()
        elif t_s < self._t_s:
            raise ValueError(f't_s: {t_s!r} is earlier than the previous query {self._t_s!r}; '
                             'the wind only advances forward in time')
        elif t_s > self._t_s and self._gusty:
            h = t_s - self._t_s
            if h != self._cached_h:
                self._cached_h = h
                self._decay = math.exp(-h / self.config.gust_tau_s)
                self._spread = math.sqrt(max(0.0, 1.0 - self._decay * self._decay))
            decay, spread = self._decay, self._spread
            for i in range(3):
                gust[i] = gust[i] * decay + std[i] * spread * self._normal()
        self._t_s = t_s
        mean = self._mean
        return mean[0] + gust[0], mean[1] + gust[1], mean[2] + gust[2]
