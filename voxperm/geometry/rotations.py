"""Unit quaternions ``(w, x, y, z)`` and rotation matrices.

One convention throughout voxperm: a quaternion turns body coordinates into
world (space) coordinates, and column ``k`` of its rotation matrix is body
axis ``k`` in the world frame.
"""
from __future__ import annotations

import numpy as np

__all__ = ["quat_to_matrix", "matrix_to_quat", "quat_multiply"]


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrices of unit quaternions.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Unit quaternions ``(w, x, y, z)``, body to world.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Rotation matrices; column ``k`` is body axis ``k`` in the world frame.

    Examples
    --------
    >>> import numpy as np
    >>> R = quat_to_matrix([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    >>> np.round(R @ [1.0, 0.0, 0.0], 12)      # a quarter turn about z
    array([0., 1., 0.])
    """
    q = np.asarray(q, float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_to_quat(R) -> np.ndarray:
    """Unit quaternion of a rotation matrix (Shepperd's method).

    Parameters
    ----------
    R : array_like, shape (3, 3)
        A proper rotation matrix (orthonormal, determinant +1).

    Returns
    -------
    ndarray, shape (4,)
        ``(w, x, y, z)`` with unit norm; ``quat_to_matrix`` of it gives ``R``.

    Examples
    --------
    >>> import numpy as np
    >>> q = matrix_to_quat(np.eye(3))
    >>> np.allclose(q, [1, 0, 0, 0])
    True
    """
    R = np.asarray(R, float)
    t = np.trace(R)
    if t > 0:
        s = 2.0 * np.sqrt(1.0 + t)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s,
                      (R[1, 0] - R[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = np.empty(4)
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    return q / np.linalg.norm(q)


def quat_multiply(p, q) -> np.ndarray:
    """Hamilton product ``p * q``: the rotation ``q`` first, then ``p``.

    Parameters
    ----------
    p, q : array_like, shape (..., 4)
        Quaternions ``(w, x, y, z)``; they broadcast against each other.

    Returns
    -------
    ndarray, shape (..., 4)
        The product (unit when both factors are unit quaternions).

    Examples
    --------
    >>> import numpy as np
    >>> half = [np.cos(np.pi / 8), 0, 0, np.sin(np.pi / 8)]
    >>> np.allclose(quat_multiply(half, half), [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    True
    """
    p = np.asarray(p, float)
    q = np.asarray(q, float)
    w1, x1, y1, z1 = np.moveaxis(p, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(q, -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)
