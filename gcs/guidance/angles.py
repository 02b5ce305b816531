"""Angle helpers in the paper's notation (ENU plane, ψ counter-clockwise from East, radians)."""
import numpy as np

TWO_PI = 2.0 * np.pi


def wrap_2pi(angle):
    """[·]₀^{2π} of the paper: wrap to [0, 2π) (np.mod alone can round a tiny negative up to 2π)."""
    wrapped = np.mod(angle, TWO_PI)
    return np.where(wrapped >= TWO_PI, 0.0, wrapped)


def wrap_pi(angle):
    """[·]_{−π}^{π} of the paper: wrap to [−π, π)."""
    return np.mod(angle + np.pi, TWO_PI) - np.pi


def bearing(origin, point):
    """[atan2(y_p − y_o, x_p − x_o)]₀^{2π}; origin and point (..., 2) → (...)."""
    d = point - origin
    return wrap_2pi(np.arctan2(d[..., 1], d[..., 0]))


def norm(vectors):
    """Euclidean length of (..., 2) → (...)."""
    return np.hypot(vectors[..., 0], vectors[..., 1])


def unit(vectors):
    """Unit vectors along (..., 2); zero vectors stay zero."""
    length = norm(vectors)[..., None]
    return np.divide(vectors, length, out=np.zeros_like(vectors), where=length > 0.0)
