"""A rigid load's data, as ABB's RAPID `loaddata` holds it: mass, centre of mass in tool0 and
the inertia about the centre of mass in tool0 axes (SI units), with the test that a real body
could have them (no ROS, no Pinocchio).

A body is physically consistent when its mass is positive and its pseudo-inertia matrix
J = [[Sigma, m c], [m c^T, m]], Sigma = tr(I_o)/2 * 1 - I_o (second moment of the mass
distribution, I_o about the frame's origin) is positive definite (Wensing, Kim and Slotine,
2017): for the inertia about the COM that is positive principal moments satisfying the
triangle inequality (each at most the sum of the other two).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

INERTIA_KEYS = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")  # geometry_msgs/Inertia's order
COM_KEYS = ("com_x", "com_y", "com_z")
LOAD_KEYS = ("mass", *COM_KEYS, *INERTIA_KEYS)  # the load data by name (statuses, reports)


class LoadError(ValueError):
    """Load data that no rigid body could have."""


@dataclass(frozen=True)
class Load:
    mass: float  # kg
    com: np.ndarray  # (3,) m, in tool0
    inertia: np.ndarray  # (3, 3) kg m^2 about the COM, tool0 axes

    @classmethod
    def from_values(cls, mass: float, com, inertia6) -> Load:
        """From six inertia values in geometry_msgs/Inertia's order (ixx, iyy, izz, ixy, ixz, iyz)."""
        ixx, iyy, izz, ixy, ixz, iyz = (float(v) for v in inertia6)
        I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        return cls(float(mass), np.array(com, dtype=float).reshape(3), I)

    @classmethod
    def from_named(cls, values: dict) -> Load:
        """From a mapping that holds LOAD_KEYS (KeyError if one is missing)."""
        return cls.from_values(values["mass"], [values[k] for k in COM_KEYS], [values[k] for k in INERTIA_KEYS])

    def named(self) -> dict[str, float]:
        """LOAD_KEYS -> value."""
        return dict(zip(LOAD_KEYS, self.vector().tolist(), strict=True))

    def vector(self) -> np.ndarray:
        """The values of LOAD_KEYS, in that order."""
        return np.array([self.mass, *self.com, *self.inertia_values()])

    def inertia_values(self) -> list[float]:
        """ixx, iyy, izz, ixy, ixz, iyz."""
        I = self.inertia
        return [float(I[0, 0]), float(I[1, 1]), float(I[2, 2]), float(I[0, 1]), float(I[0, 2]), float(I[1, 2])]

    def principal_moments(self) -> np.ndarray:
        """The inertia's eigenvalues, ascending."""
        return np.linalg.eigvalsh(0.5 * (self.inertia + self.inertia.T))

    def checked(self) -> Load:
        """This load, or LoadError naming what no rigid body could have."""
        error = consistency_error(self.mass, self.com, self.inertia)
        if error:
            raise LoadError(error)
        return self


def consistency_error(mass: float, com, inertia) -> str | None:
    """Why (mass, COM, inertia about the COM) is not a rigid body's, or None if it is."""
    com = np.asarray(com, dtype=float)
    inertia = np.asarray(inertia, dtype=float)
    if com.shape != (3,) or inertia.shape != (3, 3):
        return "a load needs a mass, three COM coordinates and a 3 x 3 inertia"
    if not (np.isfinite(mass) and np.isfinite(com).all() and np.isfinite(inertia).all()):
        return "load data must be finite numbers"
    if mass <= 0.0:
        return f"load mass must be positive, got {mass} kg"
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-12):
        return "the inertia matrix must be symmetric"
    moments = np.linalg.eigvalsh(inertia)
    if moments[0] <= 0.0:
        return f"the inertia must be positive definite (principal moments {np.round(moments, 9).tolist()} kg m^2)"
    a, b, c = moments
    # a body on the bound (a plate, a rod, a point) meets it only to the rounding of how its
    # moments about the COM were found: a parallel-axis shift subtracts m |c|^2-sized terms
    if c - (a + b) > 1e-12 * (c + mass * float(com @ com)):
        return (f"the principal moments {np.round(moments, 9).tolist()} kg m^2 break the triangle inequality "
                f"({c:.6g} > {a:.6g} + {b:.6g}): no rigid body has them")
    return None


def pseudo_inertia(theta: np.ndarray) -> np.ndarray:
    """J (4 x 4) from the dynamic parameters theta = [m, m c (3), Ixx, Ixy, Iyy, Ixz, Iyz, Izz]
    about the frame's origin (Pinocchio's regressor order)."""
    m, h = theta[0], theta[1:4]
    Ixx, Ixy, Iyy, Ixz, Iyz, Izz = theta[4:10]
    I_o = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])
    J = np.empty((4, 4))
    J[:3, :3] = 0.5 * np.trace(I_o) * np.eye(3) - I_o
    J[:3, 3] = J[3, :3] = h
    J[3, 3] = m
    return J


def theta_of(J: np.ndarray) -> np.ndarray:
    """The dynamic parameters of a pseudo-inertia J (the inverse of `pseudo_inertia`)."""
    Sigma = J[:3, :3]
    I_o = np.trace(Sigma) * np.eye(3) - Sigma
    return np.array([J[3, 3], J[0, 3], J[1, 3], J[2, 3],
                     I_o[0, 0], I_o[0, 1], I_o[1, 1], I_o[0, 2], I_o[1, 2], I_o[2, 2]])
