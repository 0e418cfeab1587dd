"""The optimisation loop every inverse problem shares: scipy's L-BFGS-B over bounded parameters, a
tqdm progress bar with the loss, Ctrl-C keeping the best parameters, and the result object."""

from __future__ import annotations

import time
import numpy as np


class InverseResult:
    """What an optimiser of :mod:`warpvol.inverse` returns.

    Parameters
    ----------
    tf : TransferFunction or None
        The fitted transfer function (``fit_transfer_function``).
    volume : Volume or None
        The reconstructed volume (``reconstruct_volume``).
    camera : Camera or None
        The found camera, where that is what is fitted.
    loss_history : list of float
        The loss at every evaluation, in order.
    seconds : float
        Wall time of the optimisation.
    iterations : int
        Optimiser iterations completed.
    interrupted : bool
        Whether Ctrl-C stopped it (the result is then the best evaluation so far).
    loss : float
        The loss of the returned parameters.
    """

    def __init__(self, tf=None, volume=None, camera=None, loss_history=(), seconds=0.0, iterations=0,
                 interrupted=False, loss=float("nan")):
        self.tf, self.volume, self.camera = tf, volume, camera
        self.loss_history = list(loss_history)
        self.seconds, self.iterations, self.interrupted, self.loss = seconds, iterations, interrupted, loss

    def __repr__(self):
        what = "tf" if self.tf is not None else "volume" if self.volume is not None else "camera"
        return (f"InverseResult({what}, loss={self.loss:.3e}, iterations={self.iterations}, "
                f"seconds={self.seconds:.2f}, interrupted={self.interrupted})")


def minimize(fun, x0, bounds, *, max_iterations, tolerance, progress, desc, callback=None, gtol=1e-5):
    """Minimise ``fun(x) -> (loss, gradient)`` with L-BFGS-B from ``x0`` within ``bounds``.

    Parameters
    ----------
    fun : callable
        ``fun(x) -> (float, ndarray like x)``.
    x0 : ndarray
        The start.
    bounds : sequence of (low, high)
        One pair per parameter.
    max_iterations : int
        At most this many L-BFGS-B iterations.
    tolerance : float
        scipy's ``ftol`` (relative reduction of the loss per iteration at which it stops).
    progress : bool
        Show a tqdm progress bar with the loss.
    desc : str
        The bar's label.
    callback : callable, optional
        Called with the current ``x`` after every iteration.
    gtol : float
        scipy's ``gtol``: stop when the largest projected gradient component is below it (default
        scipy's 1e-5; 0 where the loss's scale makes every gradient component small).

    Returns
    -------
    tuple
        ``(best x, best loss, loss history, iterations, interrupted, seconds)``.
    """
    from scipy import optimize
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    history = []
    best = {"x": np.array(x0, dtype=np.float64), "loss": np.inf}
    iterations = [0]
    bar = tqdm(total=max_iterations, desc=desc, unit="it", disable=not progress, leave=False)

    def wrapped(x):
        loss, grad = fun(x)
        history.append(float(loss))
        if loss < best["loss"]:
            best["x"], best["loss"] = np.array(x, dtype=np.float64), float(loss)
        bar.set_postfix(loss=f"{loss:.3e}", refresh=False)
        return float(loss), np.asarray(grad, dtype=np.float64)

    def step(_x):
        iterations[0] += 1
        bar.update(1)
        if callback is not None:
            callback(_x)

    interrupted = False
    try:
        optimize.minimize(wrapped, np.asarray(x0, dtype=np.float64), jac=True, method="L-BFGS-B", bounds=bounds,
                          callback=step, options={"maxiter": int(max_iterations), "ftol": float(tolerance),
                                   "gtol": float(gtol)})
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
    return best["x"], best["loss"], history, iterations[0], interrupted, time.perf_counter() - t0
