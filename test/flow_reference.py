"""Float64 pieces of the Horn-Schunck references the flow tests compare against."""

import numpy as np

# Neighbour-average kernel of eq. 3.7: 1/6 at the edges, 1/12 at the corners.
AVERAGE = np.array([[1 / 12, 1 / 6, 1 / 12],
                    [1 / 6, 0.0, 1 / 6],
                    [1 / 12, 1 / 6, 1 / 12]])


def cube_derivatives(e1: np.ndarray,
                     e2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return the derivatives of eq. 3.6 the straightforward way, float64.

    Parameters
    ----------
    e1, e2 : numpy.ndarray
        The two frames.

    Returns
    -------
    tuple of numpy.ndarray
        ``Ix, Iy, It``: first differences averaged over the 2x2x2 cube,
        borders replicated.

    """
    a = np.pad(e1.astype(np.float64), ((0, 1), (0, 1)), mode='edge')
    b = np.pad(e2.astype(np.float64), ((0, 1), (0, 1)), mode='edge')
    ix = 0.25 * (a[:-1, 1:] - a[:-1, :-1] + a[1:, 1:] - a[1:, :-1]
                 + b[:-1, 1:] - b[:-1, :-1] + b[1:, 1:] - b[1:, :-1])
    iy = 0.25 * (a[1:, :-1] - a[:-1, :-1] + a[1:, 1:] - a[:-1, 1:]
                 + b[1:, :-1] - b[:-1, :-1] + b[1:, 1:] - b[:-1, 1:])
    it = 0.25 * (b[:-1, :-1] - a[:-1, :-1] + b[:-1, 1:] - a[:-1, 1:]
                 + b[1:, :-1] - a[1:, :-1] + b[1:, 1:] - a[1:, 1:])
    return ix, iy, it


def uniform(shape: tuple[int, int], shift: tuple[float, float]) -> np.ndarray:
    """
    Return a constant flow field.

    Parameters
    ----------
    shape : tuple of int
        ``(H, W)``.
    shift : tuple of float
        ``(u, v)`` in px/frame.

    Returns
    -------
    numpy.ndarray
        ``(H, W, 2)`` float32 flow.

    """
    truth = np.zeros(shape + (2,), np.float32)
    truth[..., 0], truth[..., 1] = shift
    return truth
